# The shipped `tda-tiny` model: cpu-tiny, day synth as the labelled source, the night
# renderings of the same training scenes, mined by `tdatrack mine`, as the target.
# Reproduce with benchmarks/make_tiny_models.sh.
base: cpu-tiny
data:
  source:
    - {kind: frames, root: data/synth-train/day}
  target:
    - {kind: crop_cache, root: data/mined/crop511}
da:
  enabled: true
  align: both
  # at 0.1 / Adam 0.005 the discriminator separated the domains perfectly within 50 steps
  # (accuracy 1.0, adversarial loss at its maximum) and the tracker's alignment signal was
  # a tenth of its tracking loss: the tracker learns nothing from it
  adv_weight: 1.0
  d_lr: 0.001
optim:
  epochs: 8
  iters_per_epoch: 75
seed: 123456
out: runs/tda-tiny
