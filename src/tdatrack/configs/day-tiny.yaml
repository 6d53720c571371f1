# The day pre-training the shipped tiny models start from, as TDA-Track starts from a
# TCTrack trained on day data: cpu-tiny on the day renderings of 96 synth scenes (labelled),
# no target domain, and no low-light augmentation (cpu-tiny's lowlight 0.5 is off): like the
# paper's baseline it never sees a night image, so the night gap is left to the adaptation.
# baseline-tiny and tda-tiny fine-tune it with the same budget (pretrained=runs/day-tiny/model.pt).
# Reproduce with benchmarks/make_tiny_models.sh.
base: cpu-tiny
data:
  source:
    - {kind: frames, root: data/synth-train/day}
    - {kind: frames, root: data/synth-train2/day}
  target: []
  lowlight: 0.0
da:
  enabled: false
optim:
  epochs: 20
  iters_per_epoch: 100
seed: 123456
out: runs/day-tiny
