# SqueezeNet V1 from scratch on the synthetic world at full KITTI resolution (1248x384), the
# budget of ~2 hours on 2 CPU cores. BatchNorm in the trunk (no ImageNet weights offline),
# k-means anchors on the training labels. positive_iou 0.5 and a warm-up for the same reasons
# as synth-cpu-15m.yaml.
model:
  backbone: {name: squeezenet_v1, taps: [fire11], weights: null, batch_norm: true}
  anchors: null
  anchors_k: 9
  matcher: {positive_iou: 0.5, negative_iou: 0.4}
  coder_weights: [10.0, 10.0, 5.0, 5.0]
data:
  augment: {scale: [0.9, 1.1], translate: 0.05}
optim:
  lr: 0.02
  batch_size: 8
  warmup_steps: 100
  lr_step: 1000
  lr_gamma: 0.5
loop:
  grad_clip: 5.0
  steps: 3000
  log_every: 20
  checkpoint_every: 250
  eval_every: 1000
