#!/bin/sh
# tandem's DiT / flow chunk latency and training step vs the same DiT in python3-torch, one run.
# Usage: bench/policy_speed.sh [build dir]
set -eu
BUILD=${1:-build/default}
/usr/bin/python3 bench/dit_reference.py
"$BUILD/bench/tandem_policy_bench" --benchmark_min_time=1
