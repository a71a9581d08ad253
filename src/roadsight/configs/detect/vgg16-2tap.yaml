# Table 3.2: VGG16 {conv5_3, conv4_3}: stride 16 and stride 8 maps, anchors shared by scale.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: vgg16, taps: [conv5_3, conv4_3], weights: imagenet}
