# Chapter 4, variant F: the slot LSTM reads the visual features (global + RoI).
model:
  variant: F
