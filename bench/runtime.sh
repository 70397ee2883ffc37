#!/bin/sh
# The robot runtime's figures in docs/benchmarks.md and docs/results.md (issue "A robot runtime"):
#  1. `tandem run --robot sim` in real time with steered inference on its own thread: tick
#     lateness, deadline misses, measured inference latency;
#  2. the separation limit's effect on Mini-Chair: 10 episodes each with and without it
#     (training profile train-1 and held-out-1, T_a 8, speed 1);
#  3. the same loop in simulated time against an older tandem's Rollout, side by side, when
#     OLD_TANDEM names that binary (e.g. one built from commit 862f17e).
# Records 100 demos and trains dit-small (preset steps) unless WORK has them. ~25 min on 2 cores.
# Usage: bench/runtime.sh [build dir] [work dir]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/runtime}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
"$(dirname "$0")/dit_small.sh" "$TANDEM" "$WORK"
P="$WORK/dit-small"

echo "== 1. real time, steered M = 16 + pull, T_a 8, speed 1.5, 60 s"
"$TANDEM" run --robot sim --policy "$P" --steer --pull --basins "$WORK/basins.json" \
  --t-exec 8 --speed 1.5 --duration 60 --profile train-1 --seed 5000 \
  --out "$WORK/run-steered.h5" --overwrite | tee "$WORK/run-steered.txt"

echo "== 2. separation limit on / off (one rollout process each, in parallel)"
for profile in train-1 held-out-1; do
  for sep in on off; do
    flag=""
    [ "$sep" = off ] && flag="--no-separation"
    "$TANDEM" rollout --policy "$P" --task mini-chair --profile $profile --episodes 10 --t-exec 8 \
      --seed 5000 $flag > "$WORK/separation-$profile-$sep.txt" &
  done
  wait
done
tail -n 4 "$WORK"/separation-*.txt

if [ -n "${OLD_TANDEM:-}" ]; then
  echo "== 3. simulated time: this Controller vs $OLD_TANDEM's Rollout (5 episodes, same seeds)"
  for bin in "$OLD_TANDEM" "$TANDEM"; do
    /usr/bin/time -f "%e s wall, %M KB" "$bin" rollout --policy "$P" --task mini-chair \
      --profile train-1 --episodes 5 --t-exec 8 --seed 5000 --threads 1 2>&1 | tail -n 4
  done
fi
