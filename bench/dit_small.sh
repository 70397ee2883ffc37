#!/bin/sh
# The policy several benches run: 100 Mini-Chair demos (seed 0), dit-small trained on them with
# the preset's steps, and their basins, each made in WORK unless it is there (~10-25 min on 2
# cores). Usage: bench/dit_small.sh TANDEM WORK
set -eu
TANDEM=$1
WORK=$2
mkdir -p "$WORK"
[ -f "$WORK/demos.h5" ] || "$TANDEM" record --task mini-chair --episodes 100 --seed 0 \
  --out "$WORK/demos.h5"
[ -f "$WORK/dit-small/latest" ] || "$TANDEM" train --config configs/dit-small.yaml \
  --dataset "$WORK/demos.h5" --out "$WORK/dit-small"
[ -f "$WORK/basins.json" ] || "$TANDEM" basins --dataset "$WORK/demos.h5" --out "$WORK/basins.json"
