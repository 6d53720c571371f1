#!/usr/bin/env bash
# Reproduces the shipped models tda-tiny and baseline-tiny, and their night scores.
#   bash benchmarks/make_tiny_models.sh [WORKDIR]
# Everything runs on the CPU; times on 2 cores are in benchmarks/ablation.md.
set -euo pipefail
W="${1:-.}"
cd "$W"
# training scenes (day = labelled source, night = unlabelled target) and unseen test scenes
tdatrack synth data/synth-train --sequences 24 --frames 150 --domain both --size 640x360 --seed 100
tdatrack synth data/synth-test --sequences 8 --frames 150 --domain both --size 640x360 --seed 9000
# pseudo-labels for the night target: prompt-driven mining with the offline detector
tdatrack mine --videos data/synth-train/night/data_seq --prompt "car. person. bicycle" --detector yolox \
    --weights "${YOLOX_ONNX:-../shared/models/yolox-nano/yolox_nano.onnx}" --out data/mined
tdatrack train --config tda-tiny
tdatrack train --config baseline-tiny
for m in tda-tiny baseline-tiny; do
  tdatrack test --checkpoint runs/$m/model.pt --name $m --root data/synth-test/night --out results/night
  tdatrack test --checkpoint runs/$m/model.pt --name $m --root data/synth-test/day --out results/day
done
for p in csrt kcf; do
  tdatrack test --tracker $p --root data/synth-test/night --out results/night
  tdatrack test --tracker $p --root data/synth-test/day --out results/day
done
tdatrack eval --root data/synth-test/night --results results/night
tdatrack eval --root data/synth-test/day --results results/day
