#!/bin/sh
# More data and more steps for a policy of new people (issue "Generalise to new people"):
# dit-small trained for STEPS (60 000) steps on 300 and on 1000 Mini-Chair demos, a new person per
# demo from the `demonstrators` population, both evaluated by `tandem study people` on the same 20
# new people inside the training range and 20 outside it (paired, `--seed 9000` as in
# docs/results.md), then the false-commitment study at T_a 12 and 16 with new people for the
# 300-demo policy. The two chains run side by side, one core each. Reuses
# bench-results/people-quality/population300.h5 when bench/people_quality.sh's 300-demo run left it.
# Usage: bench/people_scale.sh [build dir] [work dir]   (STEPS=N, EPISODES=N to change sizes)
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/people-scale}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
STEPS=${STEPS:-60000}
EPISODES=${EPISODES:-20}
export OMP_NUM_THREADS=1
mkdir -p "$WORK"

chain() {
  demos=$1
  name=population$demos-$((STEPS / 1000))k
  data="$WORK/population$demos.h5"
  [ -f "$data" ] || "$TANDEM" record --task mini-chair --population demonstrators \
    --episodes "$demos" --seed 0 --out "$data"
  [ -f "$WORK/$name/latest" ] || "$TANDEM" train --config configs/dit-small.yaml \
    --dataset "$data" --out "$WORK/$name" --steps "$STEPS" --threads 1
  "$TANDEM" evaluate --policy "$WORK/$name" --dataset "$data" --max-windows 1000 \
    > "$WORK/$name.evaluate.log"
}

[ -f "$WORK/population300.h5" ] || [ ! -f bench-results/people-quality/population300.h5 ] ||
  cp bench-results/people-quality/population300.h5 "$WORK/population300.h5"
chain 300 > "$WORK/chain300.log" 2>&1 &
chain 1000 > "$WORK/chain1000.log" 2>&1 &
wait
# the 300-demo, 20 000-step policy of bench/people_quality.sh's run, when there, for the pairs
k=$((STEPS / 1000))
policies="$WORK/population300-${k}k,$WORK/population1000-${k}k"
labels="300-demos-${k}k,1000-demos-${k}k"
if [ -f bench-results/people-quality/population300/latest ]; then
  policies="bench-results/people-quality/population300,$policies"
  labels="300-demos-20k,$labels"
fi
for people in new-inside new-outside; do
  "$TANDEM" study people --policy "$policies" --labels "$labels" --population "$people" \
    --episodes "$EPISODES" --seed 9000 --jobs 2 --out "$WORK/study-$people" \
    > "$WORK/study-$people.log" 2>&1
  tail -n 12 "$WORK/study-$people.log"
done
# finding (ii) with new people for the 300-demo policy, T_a 12 and 16, with the basins of the first
# 100 of its demos (bench/people_quality.sh's population.h5: the same seed draws the same people;
# MeanShift seeded from every waiting point of all 300 took over 15 min and was stopped)
BASINS=bench-results/people-quality/population-basins.json
[ -f "$BASINS" ] || "$TANDEM" basins --dataset bench-results/people-quality/population.h5 \
  --out "$BASINS"
"$TANDEM" study false-commitments --policy "$WORK/population300-${k}k" --basins "$BASINS" \
  --t-exec 12,16 --population new-inside --trials 4 --out "$WORK/false-commitments" \
  > "$WORK/false-commitments.log" 2>&1
tail -n 20 "$WORK/false-commitments.log"
