#!/bin/sh
# The chunk-transition benchmark (docs/transitions.md): every strategy, with and without FK
# steering and pull, on the same idle trials and Mini-Chair episodes (paired seeds, people drawn
# from the `demonstrators` population) at 0 / 100 / 300 ms of simulated inference latency.
# Uses the dit-small policy of bench/people_quality.sh trained 20 000 steps on 100 population
# demos, its basins, and a weak policy for BID (the same data, 1000 steps).
# Usage: bench/transitions.sh [build dir] [work dir]   (IDLE=N, TASK=N, DURATION=S to resize)
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/transitions}
PEOPLE=${PEOPLE_WORK:-bench-results/people-quality}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
IDLE=${IDLE:-6}
TASK=${TASK:-4}
DURATION=${DURATION:-120}
export OMP_NUM_THREADS=1
mkdir -p "$WORK"
POLICY="$PEOPLE/population-20k"
[ -f "$POLICY/latest" ] || { echo "run STEPS=20000 bench/people_quality.sh first ($POLICY)"; exit 1; }
[ -f "$PEOPLE/population-basins.json" ] || "$TANDEM" basins --dataset "$PEOPLE/population.h5" \
  --out "$PEOPLE/population-basins.json"
[ -f "$WORK/weak/latest" ] || "$TANDEM" train --config configs/dit-small.yaml \
  --dataset "$PEOPLE/population.h5" --out "$WORK/weak" --steps 1000 --threads 1
/usr/bin/time -f "transitions study: %e s wall" "$TANDEM" study transitions --policy "$POLICY" \
  --weak-policy "$WORK/weak" --basins "$PEOPLE/population-basins.json" \
  --population demonstrators --latency-ms 0,100,300 --idle-trials "$IDLE" --duration "$DURATION" \
  --task-trials "$TASK" --t-exec 8 --speed 1.5 --jobs 2 --out "$WORK/study"
# steering made visible: an unsteered and a steered idle trial at T_a 16 side by side (WebM)
"$TANDEM" study steering-video --policy "$POLICY" --basins "$PEOPLE/population-basins.json" \
  --population demonstrators --duration 30 --width 400 --height 300 --out "$WORK/steering-video"
# finding (iii): executed-command jerk per T_a under each strategy and latency (idle trials)
for T in 4 8 16; do
  "$TANDEM" study transitions --policy "$POLICY" --weak-policy "$WORK/weak" \
    --population demonstrators --strategies align,plain,rtc,bid,roll-forward \
    --latency-ms 0,100,300 --idle-trials 4 --duration 60 --task-trials 0 --t-exec "$T" \
    --speed 1.5 --jobs 2 --out "$WORK/t-exec-$T"
done
