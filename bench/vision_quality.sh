#!/bin/sh
# Policies from pixels on 100 simulated Mini-Chair demos (the vision issue; docs/results.md
# "Policies from pixels"): record both cameras at 84 px, train dit-vision (and flow-vision with
# MODELS="dit-vision flow-vision"), open-loop error on the validation windows against the
# mean-action baseline, and 10 closed-loop episodes each with a training and a held-out profile at
# T_a 8 (the two profiles run in parallel). Recording takes ~90 min and 10 000 training steps
# ~2.8 h per model on one core; STEPS=5000 halves the training.
# Usage: bench/vision_quality.sh [build dir] [work dir]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/vision-quality}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
STEPS=${STEPS:-10000}
MODELS=${MODELS:-dit-vision}
mkdir -p "$WORK"
[ -f "$WORK/demos.h5" ] || "$TANDEM" record --task mini-chair --episodes 100 --seed 0 \
  --cameras scene,wrist --image-size 84 --out "$WORK/demos.h5"
for model in $MODELS; do
  # frames in memory (3.3 GB for these 100 demos) train ~1.5x faster than through the cache
  [ -f "$WORK/$model/latest" ] || "$TANDEM" train --config configs/$model.yaml \
    --dataset "$WORK/demos.h5" --out "$WORK/$model" --steps "$STEPS" --set train.image_cache_mb=0
  echo "== $model: open loop"
  "$TANDEM" evaluate --policy "$WORK/$model" --dataset "$WORK/demos.h5" --max-windows 1000
  echo "== $model: closed loop, train-1 (seed 5000) and held-out-1 (seed 6000), T_a 8"
  "$TANDEM" rollout --policy "$WORK/$model" --task mini-chair --profile train-1 --episodes 10 \
    --t-exec 8 --seed 5000 --out "$WORK/$model-train-1.h5" > "$WORK/$model-train-1.log" 2>&1 &
  "$TANDEM" rollout --policy "$WORK/$model" --task mini-chair --profile held-out-1 --episodes 10 \
    --t-exec 8 --seed 6000 --out "$WORK/$model-held-out-1.h5" > "$WORK/$model-held-out-1.log" 2>&1
  wait
  cat "$WORK/$model-train-1.log" "$WORK/$model-held-out-1.log"
done
