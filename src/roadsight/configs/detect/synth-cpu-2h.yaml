# The 2-hour CPU recipe: synth-cpu-10m's model (SqueezeNet V1 trunk with BatchNorm, taps fire11
# + fire5 fused top-down by FPN, focal loss, densified thin anchors, best_k 4, class weights,
# per-class top-k; see that file for why each departs from the document's) trained 5x longer
# on 3.3x the frames, at the demo's half KITTI resolution (624x192).
# Data: `roadsight data synth object --out DIR --frames 1000 --width 624 --height 188 --seed 0`
# (700 train / 300 val frames with the default 70/30 split; ~1.7 min to render on one core).
# Measured on 2026-12-22 on an AMD EPYC host without AVX-512/AMX (fp32, NHWC weights), on
# frames rendered before 2026-12-24's label fix (synth-cpu-10m.yaml says what it changed):
# `roadsight detect train --config synth-cpu-2h --data DIR --seed 0` with OMP_NUM_THREADS=1,
# the other core busy with another job: 92.5 min for 3000 steps of batch 8 (~1.85 s a step),
# then `roadsight detect val --split val` on the 300 val frames, AP|R40 (AP|R11) E / M / H,
# objects per cell in brackets:
#   Car         95.63 / 92.91 / 84.81   (95.29 / 87.39 / 80.81)   [121 / 284 / 331]
#   Pedestrian  80.18 / 81.06 / 74.91   (78.13 / 79.75 / 73.73)   [ 53 / 111 / 132]
#   Cyclist     50.09 / 74.69 / 73.42   (51.82 / 73.78 / 72.46)   [ 26 /  42 /  46]
#   (Cyclist Easy holds 26 objects: AP|R40 is capped at 62.5 there.) One seed only.
# Its predecessor (one stride-16 tap fire11, SSD hard-negative mining, 2000 steps at 1248x384
# on 1242x375 frames in bfloat16 on an AMX host, git f86b6e1) reached Car / Pedestrian /
# Cyclist Moderate 67.74 / 5.40 / 6.38 in 78 min on one core. The frames differ as well as the
# model: at 624x188 a Moderate object (>= 25 px tall) is twice as large relative to the frame
# as at 1242x375, so the two rows are not the same task; without bf16 (no AMX here) the
# full-resolution run of the new model would need well over 2 hours and was not made.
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
  warmup_steps: 100
loop:
  channels_last: true
  grad_clip: 10.0
  steps: 3000
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
