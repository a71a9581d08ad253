# SqueezeNet V1 (SqueezeDet trunk, fire11 tap) from scratch on the synthetic world at full KITTI
# resolution (1248x384), sized for ~2 hours on 2 CPU cores. Data: `roadsight data synth object
# --frames 1000` (1242x375, 700 train / 300 val frames with the default 70/30 split).
# The recipe is synth-cpu-10m.yaml's (AdamW, cosine, positive_iou 0.5, k-means anchors,
# BatchNorm trunk; see that file for why each departs from the document's) at twice the
# resolution, 2000 steps of batch 8 (16000 images, ~23 passes over the 700 training frames,
# as many as the 10-minute recipe makes over its 210), trained in bfloat16 autocast with
# NHWC weights (loop.amp, loop.channels_last): on this machine's AMX cores that takes a step
# from ~7 s to ~2.1 s on one thread, so the run fits on one core in about 75 minutes.
# Measured (seed 0, `roadsight detect train --config synth-cpu-2h --data DIR --seed 0` with
# OMP_NUM_THREADS=1, the other core busy with another job): 78 min of training, then
# `roadsight detect val` on the 300 val frames, AP|R40 (AP|R11) Easy / Moderate / Hard:
#   Car         77.69 / 67.74 / 59.37   (75.92 / 68.26 / 61.54)
#   Pedestrian  11.07 /  5.40 /  4.25   (15.84 / 11.64 / 10.42)
#   Cyclist     12.06 /  6.38 /  6.13   (14.82 / 12.24 / 10.58)
# The same recipe in float32 with NCHW weights reached only Car Moderate 0.80 by step 400 of
# 700 (most likely because its cosine had not yet annealed), at ~4.4 s a step on 2 cores.
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: null, batch_norm: true}
  input_size: [1248, 384]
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
  warmup_steps: 100
loop:
  amp: true
  channels_last: true
  grad_clip: 10.0
  steps: 2000
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
