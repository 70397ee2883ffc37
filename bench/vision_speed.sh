#!/bin/sh
# The camera encoders' training step and per-chunk encoding, tandem vs the same network in
# python3-torch, one thread each, side by side in one run (docs/benchmarks.md "Policies from
# pixels"). Usage: bench/vision_speed.sh [build dir]
set -eu
BUILD=${1:-build/default}
/usr/bin/python3 bench/vision_reference.py
"$BUILD/bench/tandem_policy_bench" --benchmark_filter='BM_Vision' --benchmark_min_time=1
