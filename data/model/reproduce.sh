#!/usr/bin/env bash
# Reproduces the shipped model in data/model: the big set of data/bigset/run.sh as it was
# before neighbours (320 full IK attempts per pose, none warm-started: six YCB scans and 240
# procedural shapes, all rest poses, 8 camera views each; 112,255 certified grasps),
# then `train --variant shared-cloud` on it (64,000 steps of 64 grasps, 16 per cloud, KL weight
# 0.0003, cosine learning rate from 0.0005). The shipped model was trained on the set as built
# before stop 47's closing check of the approach; a set built now holds about 0.1 % fewer grasps
# (2,779 against 2,782 on shard 0/40). Run from anywhere with ../shared/assets beside the
# repository (or set DEXGRASP_ASSETS).
# Measured on the 2-core dev machine: 29-35 min for the set (one process; 1 h 12 min when the
# set was first built), 65 min for training (1,008 grasps/s, mostly alone on the machine).
#   WORK=DIR   where the set and the training run go (default target/model-build)
#   SHARDS=N   shard processes for the set, one after another (default 1; their merge is the
#              same bytes as one process, and each peaks lower)
#   BIGSET=F   an existing big set to train on instead of building it
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="${WORK:-$root/target/model-build}"
mkdir -p "$work"
cargo build --release --locked --quiet --bin gen_dataset --bin train --manifest-path "$root/Cargo.toml"
set_file="${BIGSET:-$work/big.mcap}"
if [ ! -f "$set_file" ]; then
    BIGSET_MAX_IK=320 BIGSET_NEIGHBOURS=0 GEN_DATASET="$root/target/release/gen_dataset" \
        "$root/data/bigset/run.sh" "$set_file" "${SHARDS:-1}"
fi
"$root/target/release/train" --dataset "$set_file" --out "$work/model" --steps 64000 \
    --variant shared-cloud --lr 0.0005 --kl-weight 0.0003 --lr-schedule cosine --batch 64 \
    --grasps-per-cloud 16 --val-every 1000 --checkpoint-every 1000 --seed 0
cp "$work/model/weights.bpk" "$work/model/config.json" "$work/model/loss.csv" \
    "$work/model/loss.png" "$root/data/model/"
echo "data/model updated from $work/model"
