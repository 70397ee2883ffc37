#!/bin/sh
# Generalising to new people (issue "Generalise to new people"): dit-small trained on 100
# Mini-Chair demos of three fixed demonstrators (train-1..3) and on 100 demos of 100 people drawn
# from the `demonstrators` population, each evaluated closed loop on the same new people (paired
# seeds) inside the training range (`new-inside`) and outside it (`new-outside`). The two chains
# run side by side, one core each. 17 min on 2 cores with EPISODES=10 (2026-12-18).
# Usage: bench/people_quality.sh [build dir] [work dir]   (EPISODES=N, STEPS=N to change sizes)
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/people-quality}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
EPISODES=${EPISODES:-10}
STEPS=${STEPS:-12000}
export OMP_NUM_THREADS=1
mkdir -p "$WORK"

chain() {
  name=$1
  shift
  [ -f "$WORK/$name.h5" ] || "$TANDEM" record --task mini-chair --episodes 100 --seed 0 "$@" \
    --out "$WORK/$name.h5"
  [ -f "$WORK/$name/latest" ] || "$TANDEM" train --config configs/dit-small.yaml \
    --dataset "$WORK/$name.h5" --out "$WORK/$name" --steps "$STEPS" --threads 1
  "$TANDEM" evaluate --policy "$WORK/$name" --dataset "$WORK/$name.h5" --max-windows 1000 \
    > "$WORK/$name.evaluate.log"
  for people in new-inside new-outside; do
    "$TANDEM" rollout --policy "$WORK/$name" --task mini-chair --population "$people" \
      --episodes "$EPISODES" --t-exec 8 --seed 7000 --report "$WORK/$name-$people" \
      > "$WORK/$name-$people.log"
  done
}

chain three --profiles train > "$WORK/three.chain.log" 2>&1 &
chain population --population demonstrators > "$WORK/population.chain.log" 2>&1 &
wait
for name in three population; do
  echo "== dit-small trained on $name: open loop"
  tail -n 3 "$WORK/$name.evaluate.log"
  for people in new-inside new-outside; do
    echo "== dit-small trained on $name, with $people"
    grep -E "episodes completed|inside the range" "$WORK/$name-$people.log"
  done
done
