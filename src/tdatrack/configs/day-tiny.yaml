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
  # block1 and block2 stay at their random initialisation, as every shipped model was trained
  # (cpu-tiny trains them): trained, the baseline scored level (val night 0.322 vs 0.326, day
  # 0.418 vs 0.426) and TDA lower (0.331 vs 0.392, one seed; benchmarks/ablation.md)
  train_layers: [block3, temporalconv1, b_f1, temporalconv2, b_f2]
seed: 123456
out: runs/day-tiny
