# CarRacing-v3 demonstrations (roadsight drive carracing collect): 96x96 chase view. The
# bottom 12 rows (12/96 = 0.125) draw the dashboard: the steering indicator would show the
# model its own label, so the bar is blanked except the speedometer (bar_window; a single
# frame shows no speed otherwise, and the model never braked). One camera: no side-camera
# offsets; a mirror flip is a valid augmentation of the top-down view (steering negated).
seed: 0
test: 0.1
val: 0.0
loss: mse
sequences:
  sequences: 4
  frames: 10
  frame_size: [96, 96]
  augment:
    side_cameras: 0.0
    flip: 0.5
    source_width: 96
model:
  arch: l2fbskip
  feedback: gt
  hidden: 32
  backbone:
    name: sim
    crop_top: 0.0
    crop_bottom: 0.125
    # 64x64 and the speedometer: at 32x32 with the whole bar cropped the model could not see
    # its speed, never braked (throttle MAE 0.34, speed up to 100) and left the road in
    # curves; at 64x64 with the speedometer it learns the throttle (MAE 0.15).
    input_size: [64, 64]
    # Bar columns (fractions of the width) holding only the speedometer: the score digits are
    # left of it, the ABS, steering and gyro indicators right of it.
    bar_window: [0.115, 0.167]
optim:
  name: adam
  lr: 0.001
loop:
  steps: 4000
  log_every: 50
  checkpoint_every: 500
