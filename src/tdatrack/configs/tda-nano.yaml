# TDA-Nano (arch: tdanano): NanoTrack v2's pretrained backbone and head with TDA-Track's
# temporal parts on top (temporal calibration of backbone blocks 6 and 7, a recurrent memory),
# zero-initialised so that training starts from NanoTrack's own function. The temporal parts
# and backbone blocks 6 and 7 (at 0.1x the lr) train; the rest of NanoTrack stays fixed
# (chosen on validation over the temporal parts alone: weights/README.md). They train on
# labelled day clips (the source) and are aligned against the
# temporal-consistent discriminator on unlabelled night clips (the target: mined night video,
# its boxes only from `tdatrack mine`; and the day clips made dark by `tdatrack data darken`,
# mined the same way). The day baseline (baseline-nano) is this recipe with
# the adaptation off: the same start, data, budget and seed.
# pretrained: the NanoTrack checkpoint of benchmarks/convert_nanotrack.py (its ONNX files are
# an argument there). Reproduce with benchmarks/make_nano_models.sh.
arch: tdanano
pretrained: runs/nanotrack.safetensors
nano:
  model: {frames: 4}
  train_base: true  # with optim.train_only: only the blocks it names
data:
  source:
    - {kind: frames, root: data/synth-train/day}
  target:  # unlabelled: night renderings, and day renderings through the physical low-light camera
    - {kind: crop_cache, root: data/mined/crop511}
    - {kind: crop_cache, root: data/mined-dark/crop511}
  num_prev: 3
  frame_range: 30
  template: {shift: 4, scale: 0.05, blur: 0.0, color: 1.0}
  search: {shift: 64, scale: 0.18, blur: 0.2, color: 1.0}
  lowlight: 0.0  # day images only: the night is the adaptation's to close
  workers: 2
optim:
  optimizer: adam
  epochs: 3
  iters_per_epoch: 80
  batch_size: 8
  base_lr: 0.0005
  weight_decay: 0.0
  freeze_epochs: 0
  warmup_epochs: 0
  lr_end: 0.1
  grad_clip: 10.0
  train_only: [backbone.blocks.6, backbone.blocks.7, calibration, memory]
da:
  enabled: true
  align: both
  discriminator: {kind: tc, dim: 64, depth: 2, heads: 4, upsample: 32, patch: 4}
  adv_weight: 0.1  # the paper's weight; chosen on validation over 1.0 across four seeds (weights/README.md)
  d_lr: 0.001
seed: 123456
out: runs/tda-nano
