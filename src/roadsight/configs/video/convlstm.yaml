# LSTM-SSD-style Bottleneck ConvLSTM on the detector's feature map (modern comparison).
model:
  variant: convlstm
