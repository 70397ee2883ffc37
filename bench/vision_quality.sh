#!/bin/sh
# Policies from pixels on 100 simulated Mini-Chair demos (the vision issue; docs/results.md
# "Policies from pixels"): record both cameras at 64 px in two processes at once (seeds 0 and 1,
# 50 demos each, ~12 min) and merge them, train dit-vision on 2 ranks (30 000 steps, ~1 h here;
# an interrupted run resumes from its last checkpoint), open-loop error on the validation windows
# against the mean-action baseline, 10 closed-loop episodes each with a training and a held-out
# profile at T_a 8, and the false-commitment study from pixels (findings i and ii) with the state
# study's basins: fitted, as bench/studies.sh fits them, on 100 state demos of seed 0.
# MODELS="dit-vision flow-vision" trains both; STEPS changes the length; SEEDS="0 1 2 3" records
# 50 demos per seed (200 here; a work dir per demo count, e.g. bench-results/vision64-200).
# A variant of the preset: SET is one --set override and TAG names its outputs, e.g.
# SET="policy.model.vision.blocks=[2,2,2]" TAG=-b3 writes dit-vision-b3, dit-vision-b3-train-1.h5...
# RECORD adds options to the recordings, e.g. RECORD="--takeback-misses 0.3" (recovery demos) or
# RECORD="--perturb-position 0.015 --perturb-reclose 0.5" (perturbed demos, DART); the merge
# keeps the completed demos only (every plain demo completes).
# Usage: bench/vision_quality.sh [build dir] [work dir]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/vision64}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
STEPS=${STEPS:-30000}
MODELS=${MODELS:-dit-vision}
SEEDS=${SEEDS:-0 1}
SET=${SET:-}
TAG=${TAG:-}
RECORD=${RECORD:-}
mkdir -p "$WORK"
if [ ! -f "$WORK/demos.h5" ]; then
  # two recordings at a time, one per core
  for seed in $SEEDS; do
    [ -f "$WORK/demos-$seed.h5" ] || echo "$seed"
  done | xargs -r -P 2 -I SEED sh -c "\"$TANDEM\" record --task mini-chair --episodes 50 \
    --seed SEED --cameras scene,wrist --image-size 64 --out \"$WORK/demos-SEED.h5\" \
    --overwrite $RECORD > \"$WORK/record-SEED.log\" 2>&1"
  parts=""
  for seed in $SEEDS; do parts="$parts $WORK/demos-$seed.h5"; done
  # shellcheck disable=SC2086 # one argument per recording
  "$TANDEM" dataset merge $parts --out "$WORK/demos.h5" --successful-only
fi
if [ ! -f "$WORK/basins.json" ]; then
  [ -f "$WORK/state-demos.h5" ] || "$TANDEM" record --task mini-chair --episodes 100 \
    --profiles train --seed 0 --out "$WORK/state-demos.h5" --overwrite
  "$TANDEM" basins --dataset "$WORK/state-demos.h5" --out "$WORK/basins.json"
fi
# what the policy sees around the person's first readiness signals
/usr/bin/python3 bench/vision_frames.py "$WORK/demos.h5" demo_0 "$WORK/signals-64px.png"
for preset in $MODELS; do
  model=$preset$TAG
  resume=""
  [ -f "$WORK/$model/latest" ] && resume=--resume
  set --  # the variant's override, if any, as one quoted argument
  [ -n "$SET" ] && set -- --set "$SET"
  # frames in memory (~2 GB per rank at 64 px) train faster than through the cache
  "$TANDEM" train --config "configs/$preset.yaml" --dataset "$WORK/demos.h5" --out "$WORK/$model" \
    --steps "$STEPS" --nproc 2 $resume --set train.image_cache_mb=0 "$@"
  echo "== $model: open loop"
  "$TANDEM" evaluate --policy "$WORK/$model" --dataset "$WORK/demos.h5" --max-windows 1000
  echo "== $model: closed loop, train-1 (seed 5000) and held-out-1 (seed 6000), T_a 8"
  "$TANDEM" rollout --policy "$WORK/$model" --task mini-chair --profile train-1 --episodes 10 \
    --t-exec 8 --seed 5000 --out "$WORK/$model-train-1.h5" > "$WORK/$model-train-1.log" 2>&1 &
  "$TANDEM" rollout --policy "$WORK/$model" --task mini-chair --profile held-out-1 --episodes 10 \
    --t-exec 8 --seed 6000 --out "$WORK/$model-held-out-1.h5" > "$WORK/$model-held-out-1.log" 2>&1
  wait
  cat "$WORK/$model-train-1.log" "$WORK/$model-held-out-1.log"
  echo "== $model: false commitments from pixels (T_a 4 / 8 / 12 / 16, 4 idle trials of 300 s)"
  "$TANDEM" study false-commitments --policy "$WORK/$model" --basins "$WORK/basins.json" \
    --conditions speed,speed+steer+pull --trials 4 --out "$WORK/$model-false-commitments"
done
