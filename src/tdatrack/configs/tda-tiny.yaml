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
optim:
  epochs: 8
  iters_per_epoch: 75
seed: 123456
out: runs/tda-tiny
