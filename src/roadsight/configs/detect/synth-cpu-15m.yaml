# SqueezeNet V1 (SqueezeDet trunk) from scratch on the synthetic world, sized for ~15 minutes
# on 2 shared CPU cores: half KITTI resolution (624x192, frames from
# `roadsight data synth object` with a 624x188 camera), BatchNorm in the trunk (no ImageNet
# weights offline), anchors by k-means on the training labels (anchors: null).
# Departures from the document's recipe, and why:
# - positive_iou 0.5 (SSD's) instead of 0.7: at a 39x12 grid, 0.7 leaves most objects a single
#   positive anchor, too few for a few hundred steps;
# - lr 0.02 after a 50-step warm-up, gradients clipped at norm 5, batch 8, no dropout: from
#   scratch the early steps spike (without clipping the loss blew up at step 60);
# - SSD's offset scaling (coder_weights 10, 10, 5, 5: eq. 3.1 with the offsets scaled) gives
#   the box regression larger gradients. Measured on 300 synthetic frames, 200 steps each:
#   Car Moderate AP|R40 0.80 with it (lr 0.02) vs 0.24 with [1, 1, 1, 1] (lr 0.01).
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: null, batch_norm: true}
  input_size: [624, 192]
  anchors: null
  anchors_k: 9
  matcher: {positive_iou: 0.5, negative_iou: 0.4}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
data:
  augment: {scale: [0.9, 1.1], translate: 0.05}
optim:
  lr: 0.02
  batch_size: 8
  warmup_steps: 50
  lr_step: 100000
loop:
  grad_clip: 5.0
  steps: 200
  log_every: 10
  checkpoint_every: 50
  eval_every: 0
