# Table 3.2: VGG16 {conv6, conv5_3, conv4_3}: conv6 and conv5_3 share stride 16 and are
# concatenated into one prediction conv; conv4_3 (stride 8) has its own, with the small anchors.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: vgg16, taps: [conv6, conv5_3, conv4_3], weights: imagenet}
