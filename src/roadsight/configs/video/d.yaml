# Chapter 4, variant D: the slot LSTM reads the detections (boxes, scores).
model:
  variant: D
