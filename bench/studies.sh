#!/bin/sh
# The full-size studies behind docs/results.md: record demonstrations, train the policies, build
# basins, then run false-commitments, jerk, models-speed and user-study with their defaults.
# Takes about 2 h on 2 cores (training 4-10 min per policy, the false-commitment study ~25 min).
# Usage: bench/studies.sh [build dir] [work dir]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/studies}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
mkdir -p "$WORK"
for task in mini-chair abstract-assembly; do
  [ -f "$WORK/$task.h5" ] || "$TANDEM" record --task $task --episodes 100 --profiles train \
    --seed 0 --out "$WORK/$task.h5"
  for model in dit-small flow-small; do
    [ -f "$WORK/$model-$task/latest" ] || "$TANDEM" train --config configs/$model.yaml \
      --dataset "$WORK/$task.h5" --out "$WORK/$model-$task" --steps 12000 --set train.log_every=1000
  done
done
[ -f "$WORK/basins.json" ] || "$TANDEM" basins --dataset "$WORK/mini-chair.h5" --out "$WORK/basins.json"
MC="$WORK/dit-small-mini-chair"
"$TANDEM" study false-commitments --policy "$MC" --basins "$WORK/basins.json" \
  --out "$WORK/false-commitments"
"$TANDEM" study jerk --policy "$MC" --out "$WORK/jerk"
"$TANDEM" study models-speed --out "$WORK/models-speed" --policy \
  "$WORK/dit-small-abstract-assembly,$WORK/flow-small-abstract-assembly,$MC,$WORK/flow-small-mini-chair"
"$TANDEM" study user-study --policy "$MC" --basins "$WORK/basins.json" --out "$WORK/user-study"
# data budget: flow policies on the first 20..100 of 100 Radio demos
[ -f "$WORK/radio.h5" ] || "$TANDEM" record --task radio --episodes 100 --profiles train --seed 0 \
  --out "$WORK/radio.h5"
RUNS=""
for n in 20 40 60 80 100; do
  [ -f "$WORK/flow-radio-$n/latest" ] || "$TANDEM" train --config configs/flow-small.yaml \
    --dataset "$WORK/radio.h5" --max-demos $n --out "$WORK/flow-radio-$n" --set train.log_every=1000
  RUNS="$RUNS${RUNS:+,}$WORK/flow-radio-$n"
done
"$TANDEM" study data-budget --policy "$RUNS" --out "$WORK/data-budget"
