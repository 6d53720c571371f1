# The shipped `baseline-tiny` model: the same start (`day-tiny`), data and fine-tuning
# budget as tda-tiny, day data only (no domain adaptation).
base: tda-tiny
da:
  enabled: false
out: runs/baseline-tiny
