"""The suite's cases with the detector in the loop (`kvs.vision.suite_run`), judged by the
suite's criteria: `python3 benches/python/vision_loop.py [--seeds 1001..1012] [--cases nominal,...]`.
Prints per case and law the passed seeds with their Wilson interval, median / worst steady RMS,
the frames detected and flagged ambiguous."""

import argparse
import json
import math
import time

import numpy as np

from kvs import vision


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, c - h), min(1.0, c + h))


def seeds(text):
    a, b = text.split("..")
    return range(int(a), int(b) + 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1001..1012")
    ap.add_argument("--cases", default="nominal")
    ap.add_argument("--laws", default="tailored,optimal")
    ap.add_argument("--json")
    a = ap.parse_args()
    recs = []
    t0 = time.perf_counter()
    print("| case | law | ok | RMS (mm) | RMS (°) | detected | ambiguous | failed |")
    print("|---|---|---|---|---|---|---|---|")
    for case in a.cases.split(","):
        for law in a.laws.split(","):
            rs = [vision.suite_run(case, law, s) for s in seeds(a.seeds)]
            recs += rs
            ok = sum(r["ok"] for r in rs)
            lo, hi = wilson(ok, len(rs))
            mm = np.array([r["steady_rms_mm"] or np.nan for r in rs], dtype=float)
            dg = np.array([r["steady_rms_deg"] or np.nan for r in rs], dtype=float)
            det = sum(r["detected"] for r in rs) / max(1, sum(r["frames"] for r in rs))
            amb = sum(r["ambiguous"] for r in rs) / max(1, sum(r["detected"] for r in rs))
            failed = sorted({f for r in rs for f in r["failed"]})
            bad = [r["seed"] for r in rs if not r["ok"]]
            print(f"| {case} | {law} | {ok}/{len(rs)} [{lo:.2f}, {hi:.2f}] | {np.nanmedian(mm):.2f} / {np.nanmax(mm):.2f} | "
                  f"{np.nanmedian(dg):.2f} / {np.nanmax(dg):.2f} | {100 * det:.1f} % | {100 * amb:.1f} % | {','.join(failed)} {bad if bad else ''} |")
    print(f"\n{len(recs)} runs in {time.perf_counter() - t0:.0f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(recs, f, default=float)


if __name__ == "__main__":
    main()
