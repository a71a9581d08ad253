# A detector for real KITTI-like frames from a few labelled real frames, no GPU, no download:
#   roadsight detect train --config kitti-fewshot-cpu --data ROOT [--data ROOT2]
# One command does everything: it renders 300 domain-randomised synthetic frames (level 3)
# into the cache (~1 min), pretrains SqueezeNet V1 (BatchNorm trunk, from scratch) on them
# alone for 200 steps (cached: a second run on other real roots reuses it), then fine-tunes
# the whole detector for 60 steps on batches that are half synthetic and half the --data
# roots' frames, with real object crops pasted into both (copy-paste) and real-frame
# augmentation (scale jitter and random crops with KITTI's aspect, flips, colour jitter).
# The recipe is synth-cpu-10m.yaml's (AdamW, cosine, positive_iou 0.5, k-means anchors) at
# 512x160 (see that file for why each departs from the document's).
# Measured (README, "Real frames"): 2-fold over the 40 shared real frames, pooled out of fold.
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
              pretrain_steps: 200}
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
  warmup_steps: 10
loop:
  grad_clip: 10.0
  steps: 60
  log_every: 10
  checkpoint_every: 20
  eval_every: 0
