#!/usr/bin/env bash
# Wake-up latency of a 1 kHz thread on this machine (kvs-jitter, cyclictest-like), the normal
# scheduler against `[realtime]`'s SCHED_FIFO + mlockall, idle and beside two CPU-bound busy
# loops; RUNS runs of SECONDS each per condition. Prints one JSON line per run.
# Usage: scripts/jitter.sh [RUNS] [SECONDS]     (the figures in docs/realtime.md: 6 runs of 10 s)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-6}
SECONDS_EACH=${2:-10}
cargo build --release --quiet -p kvs-ipc --bin kvs-jitter
J=target/release/kvs-jitter
busy() { while :; do :; done; }
for load in idle busy; do
  if [ "$load" = busy ]; then busy & B1=$!; busy & B2=$!; trap 'kill $B1 $B2 2>/dev/null || true' EXIT; fi
  for mode in normal fifo; do
    args=(--seconds "$SECONDS_EACH")
    [ "$mode" = fifo ] && args+=(--priority 80 --lock-memory)
    for r in $(seq "$RUNS"); do
      "$J" "${args[@]}" | python3 -c "import json,sys; d=json.load(sys.stdin); l=d['latency_us']; print(json.dumps({'load':'$load','mode':'$mode','run':$r,**l,'missed':d['missed_by_more_than_a_period'],'refused':d['realtime']['refused']}))"
    done
  done
  if [ "$load" = busy ]; then kill $B1 $B2 2>/dev/null || true; trap - EXIT; fi
done
