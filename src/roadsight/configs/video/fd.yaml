# Chapter 4, variant FD: the slot LSTM reads detections and visual features.
model:
  variant: FD
