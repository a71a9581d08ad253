# Table 3.1: SqueezeNet V1 = squeezenet1_1 + fire10, fire11 (SqueezeDet), map {fire11} at stride 16
# (78x24 grid), dropout 0.5 before the prediction conv as in SqueezeDet.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: imagenet}
  head_dropout: 0.5
