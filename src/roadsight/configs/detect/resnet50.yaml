# Table 3.1: ResNet50, one prediction map {layer3} (conv4_x, stride 16, like SqueezeDet's grid).
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: resnet50, taps: [layer3], weights: imagenet}
