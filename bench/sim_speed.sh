#!/usr/bin/env bash
# Simulator speed on one core: simulated seconds per wall second for low-dimensional Mini-Chair
# episodes and with two 96x96 cameras, and the wall time to record 100 demonstrations.
# Usage: bench/sim_speed.sh BUILD_DIR
set -euo pipefail
build=${1:-build/default}
tandem="$build/tools/tandem/tandem"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

measure() {  # label, then record arguments
  local label=$1
  shift
  local start end
  start=$(date +%s.%N)
  "$tandem" record "$@" --overwrite --out "$work/d.h5" 2>/dev/null > "$work/out.txt"
  end=$(date +%s.%N)
  local minutes
  minutes=$(sed -n 's/.*successful, \([0-9.]*\) simulated minutes.*/\1/p' "$work/out.txt")
  /usr/bin/python3 -c "import sys; w=$end-$start; s=$minutes*60; print(f'{sys.argv[1]:<40}{s:>10.1f}{w:>10.1f}{s/w:>12.1f}')" "$label"
  rm -f "$work/d.h5"
}

printf '%-40s%10s%10s%12s\n' case "sim (s)" "wall (s)" "sim/wall"
measure "100 demos, low-dimensional" --episodes 100 --profiles train --seed 0
measure "5 demos, scene + wrist cameras 96x96" --episodes 5 --profiles train --seed 0 --cameras scene,wrist --image-size 96
