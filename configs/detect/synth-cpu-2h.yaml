# SqueezeNet V1 (SqueezeDet trunk, fire11 tap) from scratch on the synthetic world at full KITTI
# resolution (1248x384), sized for ~2 hours on 2 CPU cores. Data: `roadsight data synth object
# --frames 1000` (1242x375, 700 train / 300 val frames with the default 70/30 split).
# The recipe is synth-cpu-10m.yaml's (AdamW, cosine, positive_iou 0.5, k-means anchors,
# BatchNorm trunk; see that file for why each departs from the document's) at twice the
# resolution: 700 steps of batch 8 (5600 images, 8 passes over the training frames). A step
# takes ~4.4 s on 2 idle cores (measured over 400 steps), so the run takes under an hour; the
# 2-hour budget leaves room for a loaded machine and the final evaluation.
# Not yet validated: stopped at step 400 it scored only Car Moderate AP|R40 0.80 (the 624x192
# recipe had 31 by step 200), so check its anchors and learning rate before a full run.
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
  warmup_steps: 50
loop:
  grad_clip: 10.0
  steps: 700
  log_every: 10
  checkpoint_every: 100
  eval_every: 0
