#!/usr/bin/env python3
"""Measures how long this machine stalls a busy process: spins for --seconds reading the
monotonic clock and histograms the gaps between consecutive reads (a gap is time the process
did not run). The ride-through of stale joint data (`modes.stale_tolerance`) is sized by it.

    python3 scripts/host_stalls.py --seconds 60
"""

import argparse
import json
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    edges_ms = [0.1, 0.5, 1, 2, 5, 10, 20, 50, 100]
    counts = [0] * len(edges_ms)
    worst = 0.0
    end = time.monotonic_ns() + int(args.seconds * 1e9)
    last = time.monotonic_ns()
    reads = 0
    while last < end:
        now = time.monotonic_ns()
        gap_ms = (now - last) * 1e-6
        reads += 1
        if gap_ms >= edges_ms[0]:
            worst = max(worst, gap_ms)
            for i, e in enumerate(edges_ms):
                if gap_ms >= e:
                    counts[i] += 1
        last = now
    print(json.dumps({
        "seconds": args.seconds,
        "reads": reads,
        "gaps_at_least_ms": dict(zip([str(e) for e in edges_ms], counts)),
        "worst_ms": round(worst, 3),
    }))


if __name__ == "__main__":
    main()
