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
# The model is synth-cpu-10m's new one (stride-16 + stride-8 taps fused by FPN, focal loss,
# densified thin anchors, best_k 4, class weights, per-class top-k; see that file).
# Measured with `roadsight detect cv --config kitti-fewshot-cpu --data shared/data/kitti_object
# --data shared/data/kitti_object_val --out OUT` (each root held out once, both roots'
# out-of-fold result files in ONE KITTI evaluation). The README ("Real frames") gives the
# result over seeds next to the real frames alone; docs/kitti-fewshot.md has every run, and
# every variant measured and left out (each judged by a rule fixed before its runs: adopt only
# if the 95 % t-interval of its per-seed difference to this file excludes 0).
# Why lr 0.001 and warm-up 100: at lr 0.002 the pretraining was a lottery over seeds (with a
# 20-step warm-up seed 3 blew up, mean loss 34 over steps 51-100); its Car Moderate on its own
# synthetic val frames spread over 9-42 across seeds, at lr 0.001 over 37-59.
# Why ten views (five scales, each mirrored, merged by NMS and box voting at IoU 0.5): the
# error is localisation, not recall (out of fold nearly every Moderate car has a box at IoU
# 0.5, only about half of those at the 0.7 Car is scored at), and voting over views averages
# that scatter: +5.6 Car Moderate over the flip and voting alone (seeds 0-3). They cost ten
# passes of the network per frame; `model.postprocess.test_time_scales=[1.0]` and
# `test_time_flip=false` give the single pass back. Two more scales (1.375, 1.5) were +1.25
# over twelve seeds, not clearly (interval [-0.07, +2.57]), so ten.
# Why half-synthetic fine-tuning batches (share 0.5): on seeds 0-1, shares 0.25 and 0.75 scored
# 28.03 / 27.36 and 22.31 / 30.72 against 32.85 / 37.59; share 0 scored 29.28 on seed 0.
# Why 300 synthetic frames: 1200 (same 600 pretraining steps) scored 32.22 / 32.73 on seeds 0-1.
# Each of these stopped after two seeds; docs/kitti-fewshot.md says by which rule.
# Why plain cars and silhouette labels: the detailed car look (data.synthetic.car_look) lifts
# zero-shot to ~4.5 but fine-tunes worse (23.25 against 31.28, seeds 0-2), and labelling the
# synthetic cars by their projected 3D box as KITTI does fine-tuned worse on seeds 0-1.
# Time on 2 shared cores: rendering 0.4 min, the pretraining 14.2 min (cached for later runs),
# each fine-tuning 6.6-7.2 min.
model:
  backbone: {name: squeezenet_v1, taps: [fire11, fire5], weights: null, batch_norm: true}
  fpn_channels: 128
  input_size: [512, 160]
  anchors: null
  anchors_k: 9
  anchor_densify: 2
  matcher: {positive_iou: 0.5, negative_iou: 0.4, best_k: 4}
  loss: {background: focal, class_weights: [1.0, 1.7, 3.3]}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
  postprocess: {pre_nms_top_k: 256, max_detections: 100, top_k_per_class: true,
                box_voting: 0.5, test_time_flip: true,
                test_time_scales: [0.8125, 0.90625, 1.0, 1.125, 1.25]}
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
  lr: 0.001
  weight_decay: 0.01
  batch_size: 8
  warmup_steps: 100
loop:
  channels_last: true
  grad_clip: 10.0
  steps: 300
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
