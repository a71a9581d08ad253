# Udacity real-road data (interpolated.csv, Table 5.2): frozen ImageNet VGG16 fc1 (4096-d),
# only the LSTMs train (section 5.3); real-road augmentation (section 5.4.2): HSV brightness,
# flips, horizontal shifts with a steering offset, vertical shifts. No side cameras (one camera
# per log). Steering is the wheel angle in radians; there is no throttle (its loss is masked).
# Needs --weights imagenet (online or in the torch cache) or --weights PATH.
seed: 0
test: 0.1
val: 0.0
loss: mse
sequences:
  sequences: 4
  frames: 10
  frame_size: [240, 320]
  cache: false
  augment:
    side_cameras: 0.0
    flip: 0.5
    brightness: [0.6, 1.3]
    shift_x_px: 60.0
    steer_per_px: 0.0005
    shift_y_px: 20.0
    source_width: 640
model:
  arch: l2fbskip
  feedback: gt
  hidden: 64
  backbone:
    name: vgg16
    crop_top: 0.3
    crop_bottom: 0.1
    weights: imagenet
optim:
  name: adam
  lr: 0.0003
loop:
  steps: 20000
  log_every: 50
  checkpoint_every: 1000
