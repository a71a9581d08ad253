# SqueezeNet V1 (SqueezeDet trunk, fire11 tap) from scratch on the synthetic world, sized for
# `make demo`'s 10-minute detector stage on 2 CPU cores: half KITTI resolution (624x192; the
# frames come from `roadsight data synth object --frames 300 --width 624 --height 188`),
# BatchNorm in the trunk (no ImageNet weights offline), anchors by k-means on the training
# labels (anchors: null).
# Measured on that data (seed 0: 210 train / 90 val frames), 2 shared cores, AP|R40:
#   this preset (600 steps): Car Easy/Moderate/Hard 66.7 / 61.0 / 55.3; Pedestrian 0.1 /
#   0.1 / 0.1 (164 false positives, 42 of 44 missed); Cyclist never detected (36 training
#   boxes). A step takes ~0.75 s on an otherwise idle machine (7.5 min of training); the
#   demo's stage took 635 s while another training shared the cores for its first 3 minutes.
#   The run is far from converged and its result varies a lot: after the renderer's speed-up
#   (same labels, pixels within 0.23 grey levels on average) seed 0 gave Car Moderate 41.2
#   (510 s on idle cores), and seed 1 on that data 27.4.
#   Same recipe, 200 steps: Car Moderate 31.1. Before (synth-cpu-15m: SGD, anchors off
#   their cells' receptive fields, 200 steps): 0.80.
# Departures from the document's recipe, and why:
# - 600 steps of batch 8 (4800 images, ~23 passes over the 210 training frames) instead of
#   50k of batch 20: what fits 10 minutes.
# - AdamW (lr 0.002, 30-step warm-up, cosine to 0; weight decay 0.01 on conv weights only)
#   instead of SGD with a step schedule: from scratch, SGD at lr 0.01-0.02 needed gradient
#   clipping to survive its first steps, and a step schedule never lowers the lr within a few
#   hundred steps; the cosine ends on a small lr, which the boxes' precision needs.
# - positive_iou 0.5 (SSD's) instead of 0.7: at a 39x12 grid, 0.7 leaves most objects a
#   single positive anchor, too few for a few hundred steps.
# - SSD's offset scaling (coder_weights 10, 10, 5, 5) gives the box regression larger targets.
# - pre_nms_top_k 256 / max_detections 100 instead of SqueezeDet's 64: AP|R40 needs the
#   low-score tail, and a young model's Car duplicates otherwise crowd the other classes out.
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: null, batch_norm: true}
  input_size: [624, 192]
  anchors: null
  anchors_k: 9
  matcher: {positive_iou: 0.5, negative_iou: 0.4}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
  postprocess: {pre_nms_top_k: 256, max_detections: 100}
data:
  augment: {scale: [0.9, 1.1], translate: 0.05}
optim:
  name: adamw
  schedule: cosine
  lr: 0.002
  weight_decay: 0.01
  batch_size: 8
  warmup_steps: 30
loop:
  grad_clip: 10.0
  steps: 600
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
