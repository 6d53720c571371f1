# The shipped `tda-tiny` model. As TDA-Track fine-tunes a TCTrack trained by day, it starts
# from `day-tiny` (run that first) and adapts it for 300 steps: day synth as the labelled
# source, the night renderings of 24 of those scenes, mined by `tdatrack mine`, as the
# unlabelled target. Reproduce with benchmarks/make_tiny_models.sh.
base: cpu-tiny
pretrained: runs/day-tiny/model.pt
data:
  source:
    - {kind: frames, root: data/synth-train/day}
    - {kind: frames, root: data/synth-train2/day}
  target:
    - {kind: crop_cache, root: data/mined/crop511}
  # day images only, as in the paper: with cpu-tiny's low-light augmentation (0.5) the
  # baseline already sees synthetic night and TDA's gain at night was within the seed noise
  # (benchmarks/ablation.md); without it, the gap is the adaptation's to close
  lowlight: 0.0
da:
  enabled: true
  align: both
  # at 0.1 / Adam 0.005 the discriminator separated the domains perfectly within 50 steps
  # (accuracy 1.0, adversarial loss at its maximum) and the tracker's alignment signal was
  # a tenth of its tracking loss: the tracker learns nothing from it
  adv_weight: 1.0
  d_lr: 0.001
optim:
  epochs: 4
  iters_per_epoch: 75
  # a fine-tune: no warm-up, a fifth of the pre-training peak, decaying to a quarter of that
  base_lr: 0.001
  encoder_lr: 0.001
  warmup_epochs: 0
  lr_end: 0.25
  # as the paper fine-tunes: block1 and block2 (trained by day-tiny) stay fixed
  train_layers: [block3, temporalconv1, b_f1, temporalconv2, b_f2]
seed: 123456
out: runs/tda-tiny
