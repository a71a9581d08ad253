# Table 3.2: SqueezeNet V2 {fire9, fire6}: stride 16 and stride 8 maps, anchors shared by scale.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: squeezenet_v2, taps: [fire9, fire6], weights: imagenet}
  head_dropout: 0.5
