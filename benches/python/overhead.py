"""Binding overhead of the Python package, measured side by side with the same work timed
inside the extension in Rust (one process, one build):

1. a small call: 6-DOF RNEA on the M-16iB, per call from Python vs in a Rust loop, and the
   batched call per state;
2. a 10 s closed-loop scenario (Fig. 6 settings): ``kvs.sim.run`` from Python (run, metrics and
   the log converted to numpy) vs the same run and metrics in Rust. Target: ratio <= 1.2.

    python benches/python/overhead.py [--repeats 7]

Prints medians and worst cases; the machine is shared, so compare the ratios.
"""

import argparse
import statistics
import time

import numpy as np

import kvs
from kvs import _kvs


def per_call(f, calls, batches):
    out = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(calls):
            f()
        out.append((time.perf_counter() - t0) / calls)
    return out


def show(name, xs, unit=1e-9, label="ns"):
    xs = sorted(xs)
    print(f"{name:<34} median {statistics.median(xs) / unit:10.1f} {label}   worst {xs[-1] / unit:10.1f} {label}")
    return statistics.median(xs)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    a = p.parse_args()
    m = kvs.Model.m16ib()
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
    qs = np.tile(q, (10_000, 1))
    print("== rnea, 6 DOF")
    rust = show("Rust loop (per call)", _kvs.rust_timing("rnea", 20_000, 50))
    py = show("Python m.rnea(q, q, q) (per call)", per_call(lambda: m.rnea(q, q, q), 2000, 50))
    batch = show("Python batch of 10000 (per state)", [x / 10_000 for x in per_call(lambda: m.rnea(qs, qs, qs), 1, 30)])
    print(f"per-call overhead: {(py - rust) * 1e9:.0f} ns ({py / rust:.1f}x the Rust call); "
          f"batched: {batch / rust:.2f}x")
    try:  # context: the same call through Pinocchio's own Python bindings
        import pinocchio as pin

        pm = pin.buildModelFromUrdf(str(__import__("pathlib").Path(__file__).resolve().parents[2]
                                         / "crates" / "kvs-core" / "models" / "m16ib.urdf"))
        pd = pm.createData()
        show("Python pin.rnea (per call)", per_call(lambda: pin.rnea(pm, pd, q, q, q), 2000, 50))
    except ImportError:
        pass
    print("== 10 s scenario (Fig. 6 settings, flexible plant)")
    rs, ps = [], []
    cfg = kvs.ControllerConfig.fig6()
    for _ in range(a.repeats):  # interleaved, so load changes hit both alike
        rs += _kvs.rust_timing("scenario", 10, 1)
        t0 = time.perf_counter()
        kvs.sim.run("m16ib_swinging", cfg, duration=10.0)
        ps.append(time.perf_counter() - t0)
    r = show("Rust run + metrics", rs, 1e-3, "ms")
    s = show("Python kvs.sim.run (+ numpy log)", ps, 1e-3, "ms")
    ratios = sorted(p_ / r_ for p_, r_ in zip(ps, rs))
    print(f"Python / Rust: median of paired ratios {statistics.median(ratios):.3f} (worst {ratios[-1]:.3f}); "
          f"ratio of medians {s / r:.3f}; target <= 1.2")


if __name__ == "__main__":
    main()
