# A narrow network that trains on 2 CPU cores in well under an hour on `tdatrack synth`
# data: day as the labelled source, mined night as the target.
model:
  # the paper's 127-px template (6 x 6 template features; 103 px gave 3 x 3, where the eight
  # context cells outweigh the target) with a smaller search crop: 255 px, a 9 x 9 score grid
  # (the paper: 287 px, 11 x 11). Night success, tda-tiny at 103 / 199 -> 127 / 255: 72 unseen
  # scenes 0.378 -> 0.417, 24 unseen scenes 0.379 -> 0.377 (benchmarks/ablation.md)
  exemplar_size: 127
  instance_size: 255
  channels: [32, 64, 96, 96, 64]
  d_model: 64
  nhead: 4
  dim_feedforward: 128
  tif_hidden: 16
  head_convs: 2
  dropout: 0.0
data:
  source:
    - {kind: frames, root: data/synth/day}
  target:
    - {kind: crop_cache, root: data/mined/crop511}
  num_prev: 3
  frame_range: 30
  search:
    shift: 49  # 40 at a 103-px template, scaled with it
    scale: 0.18
    blur: 0.2
    color: 1.0
  lowlight: 0.5  # half the labelled clips darkened: a net trained from scratch in minutes has no robust features
  workers: 2
optim:
  epochs: 12
  iters_per_epoch: 100
  batch_size: 16
  base_lr: 0.005
  encoder_lr: 0.005
  backbone_lr_mult: 1.0
  freeze_epochs: 0
  # trained from scratch, so every backbone layer trains (the paper's list leaves out block1 and
  # block2, which it loads pre-trained: here they would stay at their random initialisation)
  train_layers: [block1, block2, block3, temporalconv1, b_f1, temporalconv2, b_f2]
  warmup_epochs: 1
  lr_end: 0.05
da:
  enabled: true
  align: both
  discriminator: {kind: tc, dim: 64, depth: 2, heads: 4, upsample: 32, patch: 4}
pretrained: ""
out: runs/tda-tiny
