# The TDA-Track recipe (spec §4): 25 epochs, SGD with warm-up then log decay, backbone and
# encoder frozen for 10 epochs, temporal contexts aligned against the temporal-consistent
# discriminator. Set the data roots, e.g. data.source.0.root=... or a YAML with `base: paper`.
model: {}
data:
  source:
    - {kind: crop_cache, root: train_dataset/vid/crop511, num_use: -1}
    - {kind: crop_cache, root: train_dataset/got10k/crop511, num_use: -1}
  target:
    - {kind: crop_cache, root: train_dataset/nat/crop511, num_use: 30000}
  workers: 8
optim:
  epochs: 25
  iters_per_epoch: 714
  batch_size: 28
da:
  enabled: true
  align: memory
  discriminator: {kind: tc, dim: 192, depth: 2, heads: 4, upsample: 128, patch: 4}
pretrained: experiments/TDA-Track/tctrack.pth
out: runs/tda-paper
