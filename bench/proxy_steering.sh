#!/bin/sh
# How much of FK steering's effect best-of-N keeps (issue "Serving for real deployments", item 4):
# the false-commitment study's idle trials at T_a 12 and 16 (speed 1.5, train-1) with dit-small
#  - in process: unsteered ("speed") and FK-steered with M = 16 and the pull ("speed+steer+pull");
#  - behind `tandem serve` (unsteered), the study a client over the websocket;
#  - behind `tandem proxy --pull --samples N` in front of that server, N = 4, 8, 16.
# Records 100 demos and trains dit-small (preset steps) unless WORK has them (~10 min on 2
# cores), then ~15 min for the studies at the defaults below.
# Usage: bench/proxy_steering.sh [build dir] [work dir] [trials per cell] [seconds per trial]
set -eu
BUILD=${1:-build/default}
WORK=${2:-bench-results/proxy}
TRIALS=${3:-8}
DURATION=${4:-60}
TANDEM=${TANDEM:-$BUILD/tools/tandem/tandem}
SERVE_PORT=${SERVE_PORT:-8610}
PROXY_PORT=${PROXY_PORT:-8611}
"$(dirname "$0")/dit_small.sh" "$TANDEM" "$WORK"
P="$WORK/dit-small"
STUDY="study false-commitments --t-exec 12,16 --trials $TRIALS --duration $DURATION --speed 1.5"

wait_for() {  # a server's /healthz
  for _ in $(seq 1 100); do
    /usr/bin/python3 -c "import urllib.request,sys; urllib.request.urlopen(sys.argv[1], timeout=1)" \
      "http://127.0.0.1:$1/healthz" 2>/dev/null && return 0
    sleep 0.2
  done
  echo "no server on port $1" >&2
  exit 1
}

timed() {  # NAME COMMAND...: runs it, appends its wall time to timings.txt
  name=$1
  shift
  start=$(date +%s)
  "$@"
  echo "$name $(($(date +%s) - start)) s" | tee -a "$WORK/timings.txt"
}

: > "$WORK/timings.txt"
echo "== in process: unsteered and FK-steered (M = 16) + pull"
timed in-process "$TANDEM" $STUDY --policy "$P" --basins "$WORK/basins.json" \
  --conditions speed,speed+steer+pull --jobs 1 --out "$WORK/in-process"

"$TANDEM" serve --policy "$P" --port "$SERVE_PORT" --max-batch 1 > "$WORK/serve.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
wait_for "$SERVE_PORT"
echo "== behind tandem serve, unsteered"
timed served "$TANDEM" $STUDY --policy "ws://127.0.0.1:$SERVE_PORT" --conditions speed --jobs 1 \
  --out "$WORK/served"

for n in 4 8 16; do
  echo "== behind tandem proxy --pull --samples $n"
  "$TANDEM" proxy --upstream "ws://127.0.0.1:$SERVE_PORT" --basins "$WORK/basins.json" \
    --samples "$n" --pull --port "$PROXY_PORT" > "$WORK/proxy-$n.log" 2>&1 &
  PROXY=$!
  wait_for "$PROXY_PORT"
  timed "proxy-$n" "$TANDEM" $STUDY --policy "ws://127.0.0.1:$PROXY_PORT" --conditions speed \
    --jobs 1 --out "$WORK/proxy-$n"
  kill -INT $PROXY
  wait $PROXY || true
done
