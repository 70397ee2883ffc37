#!/bin/sh
# Policy quality on 100 simulated Mini-Chair demos (issue "LibTorch policies"): open-loop action
# error of dit-small and flow-small on the validation demos against the mean-action baseline, and
# 10 closed-loop episodes each with a demonstration profile at T_a = 8. Takes ~30 min on 2 cores.
# Usage: bench/policy_quality.sh [build dir] [work dir]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/policy-quality}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
mkdir -p "$WORK"
[ -f "$WORK/demos.h5" ] || "$TANDEM" record --task mini-chair --episodes 100 --seed 0 --out "$WORK/demos.h5"
for model in dit-small flow-small; do
  [ -f "$WORK/$model/latest" ] || "$TANDEM" train --config configs/$model.yaml --dataset "$WORK/demos.h5" --out "$WORK/$model"
  echo "== $model: open loop"
  "$TANDEM" evaluate --policy "$WORK/$model" --dataset "$WORK/demos.h5" --max-windows 1000
  echo "== $model: closed loop, train-1, T_a 8"
  "$TANDEM" rollout --policy "$WORK/$model" --task mini-chair --profile train-1 --episodes 10 \
    --t-exec 8 --seed 5000 --out "$WORK/$model-rollouts.h5"
done
