# SqueezeNet V1 (SqueezeDet trunk) from scratch on the synthetic world, sized for `make demo`'s
# 10-minute detector stage on 2 CPU cores: half KITTI resolution (624x192; the frames come from
# `roadsight data synth object --frames 300 --width 624 --height 188`), BatchNorm in the trunk
# (no ImageNet weights offline), anchors by k-means on the training labels (anchors: null).
# Measured on that data (210 train / 90 val frames; val objects per cell E/M/H: Car 34/85/104,
# Pedestrian 15/44/54, Cyclist 8/15/15), `roadsight detect train --config synth-cpu-10m
# --data DIR --seed S` then `roadsight detect val --split val`, AP|R40 Moderate, one thread
# per run (2 runs sharing the 2 cores), on 2026-12-21, on frames rendered before 2026-12-24's
# label fix (renderer r1: at 624x188 every object under 20 px was DontCare, i.e. under 40 px of
# KITTI's; now the threshold is 20 px of KITTI's, so the same command labels more, smaller,
# objects and these numbers are not re-measured):
#   the old recipe (fire11 only, SSD hard-negative mining, 1 positive anchor per thin object):
#   seed 0 Car 46.0, Pedestrian 0.03 (1 of 44 found), Cyclist never detected. On training
#   frames it gave a pedestrian's best anchor P(Pedestrian) 0.05 and P(background) 0.93, the
#   same for pedestrians 50 px and taller (0.04): not a resolution problem, the class never
#   got learned (per 100 training frames 1525 positive Car anchors, 97 Pedestrian, 26 Cyclist).
#   Each change of this preset, added in turn (seed 0; the ablation is in issue 14's note):
#     + anchor_densify 2, best_k 4, class weights 1/1.7/3.3, per-class top-k: Car 38.8, Ped 0.0
#     + stride-8 tap fire5 beside fire11:   Car 74.3, Ped  6.2, Cyc 7.1 (the tap alone: 75.0,
#                                           7.8, 2.0)
#     + focal background (gamma 2):         Car 66.2, Ped 25.4, Cyc 6.2
#     + FPN fusion of the taps, 128 ch:     Car 64.1, Ped 39.8, Cyc 7.7
#   channels_last: the same values, ~18% faster steps on this CPU.
#     + weight averaging (loop.ema_decay 0.99; training unchanged, the averaged weights are
#       evaluated and saved), seeds 0 / 1 / 2 (Moderate), without -> with:
#       Car        75.5 / 52.4 / 57.4 -> 74.6 / 54.7 / 56.3  (mean 61.8 -> 61.8)
#       Pedestrian 46.6 / 18.5 / 32.0 -> 45.2 / 20.0 / 35.9  (mean 32.4 -> 33.7)
#       Cyclist     6.4 /  3.7 /  5.1 ->  6.1 /  3.7 /  5.3  (mean 5.1 -> 5.0)
#   so with it every seed has Car >= 35, Pedestrian >= 20 (seed 1 by 0.03) and a cyclist
#   found (a fourth seed, run as a check after the choice: Car 67.4 -> 65.9, Pedestrian
#   19.8 -> 20.8, Cyclist 6.2 -> 5.2); Car Moderate ranges 54.7-74.6 over seeds 0-2
#   (range 19.9; 23.1 without; the old recipe's ranged 27-61). On top of focal without FPN it gave no clear gain (seed 0: Car 68.4,
#   Ped 24.5, Cyc 4.9 against 66.2 / 25.4 / 6.2). One thread per run took 1.6-2.0 s a
#   step with two runs sharing the cores (~17-20 min for 600 steps); the demo gives it both
#   cores: 12:16 for the 600 steps in a fresh-clone `make demo` on 2026-12-22, 10:30 with
#   weight averaging (a quieter machine; the averaging's own cost is small).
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
# - Two taps (stride 16 and 8) fused top-down, focal loss instead of hard-negative mining,
#   densified thin anchors and several positives per object: the pedestrian measurements above.
model:
  backbone: {name: squeezenet_v1, taps: [fire11, fire5], weights: null, batch_norm: true}
  fpn_channels: 128
  input_size: [624, 192]
  anchors: null
  anchors_k: 9
  anchor_densify: 2
  matcher: {positive_iou: 0.5, negative_iou: 0.4, best_k: 4}
  loss: {background: focal, class_weights: [1.0, 1.7, 3.3]}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
  postprocess: {pre_nms_top_k: 256, max_detections: 100, top_k_per_class: true}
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
  channels_last: true
  ema_decay: 0.99
  grad_clip: 10.0
  steps: 600
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
