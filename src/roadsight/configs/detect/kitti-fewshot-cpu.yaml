# A detector for real KITTI-like frames from a few labelled real frames, no GPU, no download:
#   roadsight detect train --config kitti-fewshot-cpu --data ROOT [--data ROOT2]
# One command does everything: it renders 300 domain-randomised synthetic frames (level 3)
# into the cache (~1 min), pretrains SqueezeNet V1 (BatchNorm trunk, from scratch) on them
# alone for 600 steps (cached: a second run on other real roots reuses it), then fine-tunes
# the whole detector for 300 steps on batches that are half synthetic and half the --data
# roots' frames, with real object crops pasted into both (copy-paste) and real-frame
# augmentation (scale jitter and random crops with KITTI's aspect, flips, colour jitter).
# The recipe is synth-cpu-10m.yaml's (AdamW, cosine, positive_iou 0.5, k-means anchors) at
# 512x160 (see that file for why each departs from the document's).
# Measured (README, "Real frames"): only much smaller runs fitted the shared, overloaded machine
# (416x128, 200 + 60 steps of batch 4; 400 + 60 of batch 8). Scored 2-fold over the 40 shared
# real frames, pooled out of fold, they reached Car Moderate AP|R40 0.03 and less: they are
# far from trained (the pretraining's synthetic val: Car Moderate 0.01-0.13). This full size
# is NOT measured yet; ~900 steps at synth-cpu-10m's ~0.75 s a step on 2 idle cores make an
# estimated 11-12 min plus ~1 min of rendering, within the 25 minutes it is meant for.
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: null, batch_norm: true}
  input_size: [512, 160]
  anchors: null
  anchors_k: 9
  matcher: {positive_iou: 0.5, negative_iou: 0.4}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
  postprocess: {pre_nms_top_k: 256, max_detections: 100}
data:
  synthetic: {frames: 300, seed: 0, randomize: 3, width: 624, height: 188, share: 0.5,
              pretrain_steps: 600}
  augment:
    scale: [0.85, 1.5]
    crop: true
    translate: 0.05
    brightness: 0.3
    contrast: 0.3
    saturation: 0.3
    hue: 0.03
    copy_paste: {prob: 0.5, max_objects: 3}
optim:
  name: adamw
  schedule: cosine
  lr: 0.002
  weight_decay: 0.01
  batch_size: 8
  warmup_steps: 20
loop:
  grad_clip: 10.0
  steps: 300
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
