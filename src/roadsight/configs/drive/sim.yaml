# Udacity simulator recordings (Table 5.1): the document's simulator CNN (Fig. 5.10),
# side cameras +-0.25 and horizontal flips (section 5.4.1), N=4 x M=10 windows (section 5.3).
# Cropping sky and bonnet before the 16x32 resize is our choice (the document resizes whole
# frames); set model.backbone.crop_top/crop_bottom to 0 for the literal reading.
seed: 0
test: 0.2
val: 0.0
loss: mse
sequences:
  sequences: 4
  frames: 10
  frame_size: [40, 80]
  augment:
    side_cameras: 0.5
    side_offset: 0.25
    flip: 0.5
    brightness: [1.0, 1.0]
    shift_x_px: 0.0
    shift_y_px: 0.0
model:
  arch: l2fbskip
  feedback: gt
  hidden: 32
  backbone:
    name: sim
    crop_top: 0.35
    crop_bottom: 0.15
    input_size: [16, 32]
optim:
  name: adam
  lr: 0.001
loop:
  steps: 3000
  log_every: 50
  checkpoint_every: 500
