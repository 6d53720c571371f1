#!/usr/bin/env bash
# Reproduces the shipped NanoTrack v2 family -- nanotrack (the base), baseline-nano (its day
# baseline) and tda-nano (TDA-Track's adaptation, the default model) -- and their scores:
#   bash benchmarks/make_nano_models.sh NANOTRACK_ONNX_DIR [WORKDIR]
# NANOTRACK_ONNX_DIR holds nanotrack_backbone_sim.onnx and nanotrack_head_sim.onnx (OpenCV's
# model zoo, Apache-2.0; $TDATRACK_SHARED/models/nanotrack-v2 here).
# Everything runs on the CPU; on 2 cores each training run takes 5 to 15 minutes, the
# validation scores about 15 minutes and the test scores about 40.
# The only labelled data is the day renderings of `tdatrack synth` seed 100. The night target
# is the night renderings of the same scenes, unlabelled: `tdatrack mine` finds the objects
# in them (the simulated night detector: the ground truth through a failure model, since no
# open-vocabulary detector's weights exist offline; with one, --detector grounding-dino).
# Validation (every choice): synth seed 9300 and the second generator (data/nightsim) seed 5100.
# Test, run once at the end: benchmarks/nano_scores.py --split test (other seeds, the real
# clips of the shared data made dark and as they are).
set -euo pipefail
ONNX="$(cd "${1:?usage: make_nano_models.sh NANOTRACK_ONNX_DIR [WORKDIR]}" && pwd)"
W="${2:-.}"
HERE="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$W/runs" && cd "$W"
python "$HERE/convert_nanotrack.py" --backbone "$ONNX/nanotrack_backbone_sim.onnx" \
    --head "$ONNX/nanotrack_head_sim.onnx" --out runs/nanotrack.safetensors
tdatrack synth data/synth-train --sequences 32 --frames 150 --domain both --size 640x360 --seed 100
# the unlabelled night target: the offline miner's trusted frames (detected, or tracked with
# both directions agreeing)
tdatrack mine --videos data/synth-train/night/data_seq --prompt object --detector simulated \
    --gt data/synth-train/night --out data/mined --association offline
# and the same day clips through the physical low-light camera (photon and read noise, gain,
# black level, blur, colour cast), mined the same way
tdatrack data darken --root data/synth-train/day --out data/dark-train --seed 100 --quiet
tdatrack mine --videos data/dark-train/data_seq --prompt object --detector simulated \
    --gt data/dark-train --out data/mined-dark --association offline
# the TDA model and its day baseline: the same start (NanoTrack with zero-initialised temporal
# parts), day data, budget and seed; only the adaptation differs
tdatrack train --config tda-nano out=runs/tda-nano
tdatrack train --config baseline-nano out=runs/baseline-nano
# the candidates validation turned down (weights/README.md), all at the adversarial weight 1.0
# of their time: adv1, the recipe shipped before (the target and the parts of tda-nano); r1,
# the base frozen, only the temporal parts trained; r2, the night renderings alone as the target
tdatrack train --config tda-nano out=runs/tda-adv1 da.adv_weight=1.0
tdatrack train --config tda-nano out=runs/tda-r1 nano.train_base=false 'optim.train_only=[]' da.adv_weight=1.0
tdatrack train --config baseline-nano out=runs/baseline-r1 nano.train_base=false 'optim.train_only=[]'
tdatrack train --config tda-nano out=runs/tda-r2 'data.target=[{kind: crop_cache, root: data/mined/crop511}]' \
    da.adv_weight=1.0
# the shipped files: safetensors, the training run and NanoTrack's licence and notice inside
for m in tda-nano baseline-nano; do
  python -c "import sys; from tdatrack.models.tdanano import load_tdanano, save_tdanano; \
net, cfg, meta = load_tdanano(sys.argv[1]); save_tdanano(sys.argv[2], net, cfg, meta)" \
      runs/$m/model.pt runs/$m.safetensors
done
python "$HERE/nano_scores.py" --split val --work . --model nanotrack=runs/nanotrack.safetensors \
    --model baseline-nano=runs/baseline-nano.safetensors --model tda-nano=runs/tda-nano.safetensors \
    --model tda-adv1=runs/tda-adv1/model.pt --model base-r1=runs/baseline-r1/model.pt --model tda-r1=runs/tda-r1/model.pt \
    --model tda-r2=runs/tda-r2/model.pt --json nano_scores_val.json
python "$HERE/nano_scores.py" --split test --work . --model nanotrack=runs/nanotrack.safetensors \
    --model baseline-nano=runs/baseline-nano.safetensors --model tda-nano=runs/tda-nano.safetensors \
    --model tda-adv1=runs/tda-adv1/model.pt --model tda-r2=runs/tda-r2/model.pt --model tda-tiny=tda-tiny \
    --json nano_scores_test.json
python "$HERE/nano_speed.py" --model nanotrack=runs/nanotrack.safetensors \
    --model tda-nano=runs/tda-nano.safetensors --json nano_speed.json
# the seed-to-seed spread on validation: each recipe with several seeds (seed 123456 of the
# recipes: the runs above, put in place; the other seeds trained there)
mkdir -p runs/seeds/baseline-s123456 runs/seeds/tda01-s123456 runs/seeds/tda10-s123456
cp runs/baseline-nano/model.pt runs/seeds/baseline-s123456/
cp runs/tda-nano/model.pt runs/seeds/tda01-s123456/
cp runs/tda-adv1/model.pt runs/seeds/tda10-s123456/
python "$HERE/nano_seeds.py" --work . --recipe baseline=baseline-nano \
    --recipe tda01=tda-nano --recipe tda10=tda-nano,da.adv_weight=1.0 --seeds 123456,1,2,3,4,5 --json nano_seeds.json
