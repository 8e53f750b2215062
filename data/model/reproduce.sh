#!/usr/bin/env bash
# Reproduces the shipped model in data/model from the six real YCB scans:
# gen_dataset (certified grasps, 3 rest poses per object) then train (shared-cloud CVAE).
# Run from the repository root with ../shared/assets beside it (or set YCB_DIR).
# Measured on the 2-core dev machine: about 6 min for the dataset, 12 min for training.
set -euo pipefail
YCB_DIR="${YCB_DIR:-../shared/assets/ycb/meshes}"
WORK="${WORK:-target/model-build}"
mkdir -p "$WORK"
cargo build --release --locked --bin gen_dataset --bin train
target/release/gen_dataset --objects all --ycb-dir "$YCB_DIR" --rest-poses 3 \
    --max-ik-per-pose 600 --max-grasps-per-pose 300 --unit-attempts 16 --seed 0 \
    --out "$WORK/ycb.mcap"
target/release/train --dataset "$WORK/ycb.mcap" --out "$WORK/model" --steps 2500 \
    --variant shared-cloud --val-every 250 --checkpoint-every 500 --seed 0
cp "$WORK/model/weights.bpk" "$WORK/model/config.json" data/model/
cp "$WORK/model/loss.csv" "$WORK/model/loss.png" data/model/
echo "data/model updated from $WORK/model"
