# The day baseline of tda-nano: the same start (NanoTrack v2 with zero-initialised temporal
# parts), day data, budget and seed, no domain adaptation.
base: tda-nano
da:
  enabled: false
out: runs/baseline-nano
