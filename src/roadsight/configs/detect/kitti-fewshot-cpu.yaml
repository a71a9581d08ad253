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
# --data shared/data/kitti_object_val --out OUT`: each root held out once, the fold trained on
# the other's 20 frames predicts it, both roots' out-of-fold result files scored in ONE KITTI
# evaluation (objects per cell Car 31/62/72); one thread per run, two runs sharing 2 cores.
# This file's recipe (2026-12-24: peak lr 0.001, warm-up 100 steps, renderer r2's frames), four
# seeds (each its own pretraining and k-means anchors), each seed's fold checkpoints scored
# three ways, Car AP|R40 Moderate, next to the same recipe on renderer r1's frames (whose labels
# made every car under 40 px of KITTI's DontCare at 624x188), to the recipe before (lr 0.002,
# warm-up 100, r1) and to the real frames alone from scratch (data.synthetic=null, lr 0.001),
# all ten views:
#                NMS only   + flip + voting 0.5   + five scales (this file)   r1     lr 0.002   real only
#   seed 0        13.57          27.75                  32.85                33.71    34.82      18.06
#   seed 1        19.95          26.92                  37.59                35.68    17.26      14.70
#   seed 2        12.36          21.27                  23.40                26.82    21.94      14.95
#   seed 3        14.88          19.28                  23.81                23.98    24.74      12.72
#   mean          15.19          23.81                  29.41                30.05    24.69      15.11
# r2 against r1: -0.64 on the mean (-3.42 to +1.91 per seed), inside the seeds' spread (23-38).
# Seeds 4-7 (this file unchanged): 27.67 / 29.58 / 28.08 / 22.95, so over seeds 0-7 Car
# Moderate is 28.24 (sd 5.10; E / H 21.31 / 25.38), real only 15.34 (sd 3.08). Judged over the
# same eight seeds by a rule fixed before their runs (adopt only if the 95 % t-interval of the
# per-seed difference excludes 0), and left out: copy_paste.prob=0 (27.53, difference -0.71
# [-4.47, +3.05]) and two more test-time scales, 1.375 and 1.5 (29.34, +1.10 [-0.78, +2.98],
# ~1.8x the pixels). A Distance-IoU term in the fine-tuning only (model.loss.iou_weight=2.0 with
# the cached pretrainings kept, through a change to detect.pretrain.pretrain_config that was not
# kept: on main the override enters the pretraining too) gave 28.73 / 33.38 / 24.52 / 23.03 on
# seeds 0-3 (-1.99 [-6.17, +2.18]) and was stopped there: as many cars' top box reached IoU 0.7
# as without it.
# Four fresh seeds run after every choice (8-11, each its own pretraining, this file unchanged):
# 18.68 / 17.90 / 30.72 / 22.90 (mean 22.55), so over seeds 0-11 Car Moderate is 26.34 (sd 5.81);
# real only on them 13.32 / 11.94 / 14.99 / 16.16 (14.93 over seeds 0-11); fourteen views on
# them +1.55 [-1.55, +4.65] (t(3)), still not adopted.
# Why lr 0.001 and warm-up 100: the fine-tuned real result follows how well the synthetic
# pretraining learnt its own world, and at lr 0.002 that was a lottery over seeds (with a
# 20-step warm-up seed 3 blew up, mean loss 34 over steps 51-100). The pretraining's Car
# Moderate on the synthetic val frames (no real label), seeds 0-3: 30.53 / 22.78 / 8.95 / 9.34
# with lr 0.002 and warm-up 20 (real result, seeds 0-2, 26.11 / 22.73 / 9.89, mean 19.58),
# 41.65 / 14.17 / 14.08 / 24.61 with warm-up 100, 56.40 / 58.52 / 50.43 / 45.52 with lr 0.001
# (r1's frames; r2's val frames hold the small cars too: 44.53 / 55.07 / 46.96 / 46.82).
# The views help because the error is localisation, not recall: out of fold nearly every
# Moderate car has a box at IoU 0.5, only about a third at the 0.7 that Car is scored at, and
# voting over ten views (five scales, each mirrored) averages that scatter. They cost ten passes
# of the network per frame (~10x the time of one); `model.postprocess.test_time_scales=[1.0]`
# and `test_time_flip=false` give the single pass back. Seeds matter more than any recipe step
# measured at lr 0.002 (with warm-up 20 seed 2 stayed near 10 however it was scored), and
# they act through the pretraining. Nor are the anchors the cause: the same
# seeds with one best-of-10 k-means anchor set (seed 1's own set is within 2 px of it in every
# shape) gave 27.70 / 8.59 / 14.26, seed 1 falling from 22.73 to 8.59; over all six runs Car
# Moderate is 18.2 +- 8.4 (mean +- sd), all with warm-up 20. The pretraining's own Car
# Moderate on the synthetic val frames predicts the run (Spearman 0.94 over those six).
# Measured with warm-up 20 and left out:
# loop.ema_decay=0.99 (27.93 / 18.66 / 8.76, mean 18.45) and data.synthetic.pretrain_candidates=2
# (no change: it chose each seed's own pretraining on seeds 0-2; seed 3's scored as low as 2's).
# Pedestrian (10 Moderate objects) and
# Cyclist (2) stay ~0. Zero-shot (the pretraining alone, ten views, all 40 frames) Car
# Moderate 0.19 / 0.68 / 2.00 / 0.24 / 0.34 / 0.00 / 0.00 / 0.02 for seeds 0-7, mean 0.43
# (r1's frames: 0.08 / 1.77 for seeds 0 / 1;
# lr 0.002, warm-up 100: 0.13 / 0.12 / 0.18 / 0.21).
# Measured on r2 and left out, ten views: the detailed car look (data.synthetic.car_look=
# detailed) lifts zero-shot to 2.93 / 5.45 / 5.14 (seeds 0-2) but fine-tuned it gives 25.01 /
# 22.52 / 22.22 (this file: 32.85 / 37.59 / 23.40). Labelling synthetic boxes as KITTI does,
# the image box of the projected 3D box (the 40 real frames' car boxes are that to within 1 %;
# the synthetic silhouette boxes are 0.95 x 0.90 of it), fixed the zero-shot boxes' height
# (median ratio to the real box 0.86 -> 1.03) but gave 20.36 / 28.44 fine-tuned on seeds
# 0 / 1 and zero-shot 0.17 / 1.09, so the labels stay silhouettes.
# Ablation, seed 0, on the recipe before 2026-12-22's k-means fix (its anchors differ) and
# with warm-up 20, Car E / M / H, NMS only -> + flip + voting:
#   this recipe                           22.18 / 20.71 / 18.53 -> 27.12 / 28.49 / 24.96
#   without copy-paste                    15.66 / 15.44 / 13.24 -> 17.33 / 20.30 / 18.00
#   pretrained, fine-tuned on real only   10.59 / 14.42 / 13.36 -> 14.13 / 18.88 / 17.13
#   real frames only, from scratch        13.10 / 12.31 / 10.24 -> 11.27 / 13.26 / 11.66
#   its synthetic pretraining, zero-shot   0.02 /  0.09 /  0.06 ->  0.01 /  0.12 /  0.10
# Time: rendering 0.4 min, the pretraining 14.2 min (cached for later runs), each fine-tuning
# 6.6-7.2 min.
# The older, smaller runs (416x128, 200 + 60 steps) reached Car Moderate 0.03 and less.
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
