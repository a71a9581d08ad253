# Table 3.1: MobileNet (V1, built from Conv2dNormActivation), one map {conv11} at stride 16.
# torchvision publishes no MobileNet V1 ImageNet weights: this preset trains from scratch
# (weights: null); --weights PATH loads a state dict of this trunk, --weights imagenet fails.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: mobilenet_v1, taps: [conv11], weights: null}
