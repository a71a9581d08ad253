# Tables 3.1 / 3.2: SqueezeNet V2 = squeezenet1_0 + fire10, fire11 (SqueezeDet+ layout), one map {fire9}.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: squeezenet_v2, taps: [fire9], weights: imagenet}
  head_dropout: 0.5
