#!/usr/bin/env bash
# The big training set (issue 12): the six YCB scans in all their rest poses and 240 seeded
# procedural shapes in all theirs, 8 camera views per pose, at most 32 full IK attempts per
# pose (each screened from 4), and a flood of up to 16 neighbours from each certified attempt,
# each warm-started from the grasp it was reached from: a small flood spends the hour on more
# planned attempts, so more distinct regions of each pose, rather than on deeper floods.
# Well over 100,000 certified grasps; the seed makes the same bytes again, for any thread
# count and any number of shards.
#
#   data/bigset/run.sh OUT.mcap [N]    # the whole set here: N shard processes one after
#                                      # another (default 1), then merged into OUT.mcap
#   data/bigset/run.sh --shard K/N OUT_K.mcap   # one shard, e.g. a Slurm array task; then
#                                      # gen_dataset merge --out OUT.mcap OUT_0.mcap ...
#
# A killed run resumes: rerun the same command (each shard keeps its journal beside its file).
# Environment: DEXGRASP_ASSETS (default ../shared/assets beside the repository) for the YCB
# scans; GEN_DATASET, the gen_dataset binary (default: built here with cargo, release);
# BIGSET_MAX_IK and BIGSET_NEIGHBOURS (default 32 and 16), the IK budget: 320 and 0 make the
# set the shipped model was trained on (data/model/reproduce.sh), made before neighbours.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
assets="${DEXGRASP_ASSETS:-$root/../shared/assets}"
ycb="$assets/ycb/meshes"
if [ ! -d "$ycb" ]; then
    echo "run.sh: no YCB scans in $ycb; set DEXGRASP_ASSETS to the folder holding ycb/meshes" >&2
    exit 2
fi
if [ -z "${GEN_DATASET:-}" ]; then
    cargo build --release --locked --quiet --bin gen_dataset --manifest-path "$root/Cargo.toml"
    GEN_DATASET="$root/target/release/gen_dataset"
fi
recipe=(
    --objects 003_cracker_box,004_sugar_box,005_tomato_soup_can,006_mustard_bottle,009_gelatin_box,010_potted_meat_can,procedural:240
    --ycb-dir "$ycb"
    --all-rest-poses
    --max-ik-per-pose "${BIGSET_MAX_IK:-32}"
    --neighbours "${BIGSET_NEIGHBOURS:-16}"
    --screen 4
    --unit-attempts 8
    --views 8
    --seed 0
)
# No per-pose grasp cap: a cap makes a single process skip units that a shard cannot skip,
# and the attempt cap already bounds each pose.
recipe+=(--max-grasps-per-pose 1000000)

if [ "${1:-}" = "--shard" ]; then
    [ $# -eq 3 ] || { echo "usage: run.sh --shard K/N OUT_K.mcap" >&2; exit 2; }
    exec "$GEN_DATASET" "${recipe[@]}" --shard "$2" --out "$3"
fi
[ $# -ge 1 ] && [ $# -le 2 ] || { echo "usage: run.sh OUT.mcap [N] | run.sh --shard K/N OUT_K.mcap" >&2; exit 2; }
out="$1"
n="${2:-1}"
if [ "$n" -eq 1 ]; then
    exec "$GEN_DATASET" "${recipe[@]}" --out "$out"
fi
shards=()
for ((k = 0; k < n; k++)); do
    shard="${out%.mcap}.shard-$k-of-$n.mcap"
    [ -f "$shard" ] || "$GEN_DATASET" "${recipe[@]}" --shard "$k/$n" --out "$shard"
    shards+=("$shard")
done
"$GEN_DATASET" merge --out "$out" "${shards[@]}"
