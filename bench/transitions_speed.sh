#!/bin/sh
# Policy time per executed second for every chunk-transition strategy, side by side in one run
# on one core: the same 60 s idle trial (seed 0, train-1, speed 1.5, T_a 8) per strategy and
# latency, `tandem rollout`'s "wall time: policy" divided by the simulated seconds.
# Usage: bench/transitions_speed.sh [build dir] [work dir]   (STRATEGIES="a b ..." for a subset)
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/transitions}
PEOPLE=${PEOPLE_WORK:-bench-results/people-quality}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
export OMP_NUM_THREADS=1
P="$PEOPLE/population-20k"
B="$PEOPLE/population-basins.json"
STRATEGIES=${STRATEGIES:-align align+steer+pull plain ensemble aggregate rtc rtc+steer+pull bid \
  bid+steer+pull roll-forward}
echo "strategy latency_ms policy_s_per_s"
for L in 0 300; do
  for S in $STRATEGIES; do
    base=${S%%+*}
    extra=""
    case "$S" in *+steer+pull) extra="--steer --pull --basins $B" ;; esac
    weak=""
    [ "$base" = bid ] && weak="--weak-policy $WORK/weak"
    # shellcheck disable=SC2086
    s=$("$TANDEM" rollout --policy "$P" --task mini-chair --idle --time-limit 60 --episodes 1 \
      --speed 1.5 --t-exec 8 --latency-ms "$L" --transition "$base" $extra $weak --threads 1 2>/dev/null |
      sed -n 's/^wall time: policy \([0-9.]*\) s.*/\1/p')
    awk -v s="$s" -v n="$S" -v l="$L" 'BEGIN { printf "%s %s %.4f\n", n, l, s / 60 }'
  done
done
