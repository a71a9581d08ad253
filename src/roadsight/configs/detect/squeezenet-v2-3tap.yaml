# Table 3.2: SqueezeNet V2 {fire11, fire9, fire6}: fire11 and fire9 share stride 16 (concatenated
# into one prediction conv), fire6 at stride 8 takes the small anchors.
# Everything not set here is the document's recipe (roadsight.detect.config defaults):
# 1248x384 input, SqueezeDet's 9 anchors, SGD lr 0.01 halved every 10k steps, batch 20, 50k steps.
model:
  backbone: {name: squeezenet_v2, taps: [fire11, fire9, fire6], weights: imagenet}
  head_dropout: 0.5
