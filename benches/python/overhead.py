"""Binding overhead of the Python package, side by side in one process:

1. single-state calls against Pinocchio's own Python calls on the same model (UR10 from
   example-robot-data, and the M-16iB preset): ``rnea``, ``mass_matrix`` (``pin.crba``),
   ``gravity`` (``pin.computeGeneralizedGravity``), ``forward_dynamics`` (``pin.aba``).
   Target: kvs <= Pinocchio per call. The calls are interleaved batch by batch, so the
   machine's load hits both alike;
2. one controller tick from Python (``Controller.tick``) against the same tick in Rust on the
   same input stream (``_kvs.rust_timing("controller")``). Target: <= 2x;
3. a 10 s closed-loop scenario: ``kvs.sim.run`` vs the same run in Rust. Target: <= 1.2x.

    python benches/python/overhead.py [--repeats 7] [--batches 40]

Prints medians and worst batches (ns per call); compare the ratios, the machine is shared.
"""

import argparse
import pathlib
import statistics
import time

import numpy as np

import kvs
from kvs import _kvs

ROOT = pathlib.Path(__file__).resolve().parents[2]


def per_call(f, calls):
    t0 = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t0) / calls


def side_by_side(fs, calls, batches):
    """Per-call times of each of ``fs``, batch by batch in turn."""
    out = [[] for _ in fs]
    for _ in range(batches):
        for i, f in enumerate(fs):
            out[i].append(per_call(f, calls))
    return out


def fmt(xs):
    return f"{statistics.median(xs) * 1e9:8.0f} ns (worst {max(xs) * 1e9:7.0f})"


def models():
    import pinocchio as pin

    erd = pathlib.Path(pin.__file__).resolve().parents[4] / "share" / "example-robot-data" / "robots"
    yield "UR10", erd / "ur_description" / "urdf" / "ur10_robot.urdf"
    yield "M-16iB", ROOT / "crates" / "kvs-core" / "models" / "m16ib.urdf"


def calls_vs_pinocchio(batches):
    import pinocchio as pin

    worst_ratio = 0.0
    for name, urdf in models():
        m = kvs.Model.from_urdf(str(urdf), tool="tool0")
        pm = pin.buildModelFromUrdf(str(urdf))
        pd = pm.createData()
        q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
        print(f"== {name}: one state per call (kvs | Pinocchio | ratio)")
        for what, k, p in [
            ("rnea", lambda: m.rnea(q, q, q), lambda: pin.rnea(pm, pd, q, q, q)),
            ("mass_matrix", lambda: m.mass_matrix(q), lambda: pin.crba(pm, pd, q)),
            ("gravity", lambda: m.gravity(q), lambda: pin.computeGeneralizedGravity(pm, pd, q)),
            ("forward_dynamics", lambda: m.forward_dynamics(q, q, q), lambda: pin.aba(pm, pd, q, q, q)),
        ]:
            kt, pt = side_by_side([k, p], 2000, batches)
            r = statistics.median(kt) / statistics.median(pt)
            worst_ratio = max(worst_ratio, r)
            print(f"{what:<17} kvs {fmt(kt)} | pin {fmt(pt)} | {r:.2f}")
    print(f"worst kvs/Pinocchio ratio of medians: {worst_ratio:.2f} (target <= 1)")


def controller_tick(batches):
    print("== one controller tick (Fig. 6 preset, engaged; the same input stream)")
    m = kvs.Model.m16ib()
    ctl = kvs.Controller(m, "fig6", camera=np.eye(4))
    ctl.engage()
    q = np.array([0.0, 0.3, -0.2, 0.0, -1.0, 0.0])  # bench.rs Q0: the same input stream
    qd = np.zeros(6)
    pos = np.array([0.0, 0.02, 0.3])
    state = {"k": 0}

    def tick():
        k = state["k"]
        t = k * 1e-3
        v = kvs.Observation(k // 33, t - 0.033, pos) if k % 33 == 0 and k > 0 else None
        ctl.tick(t, q, qd, v)
        state["k"] = k + 1

    py, rust = [], []
    for _ in range(batches):
        py.append(per_call(tick, 3300))
        rust += _kvs.rust_timing("controller", 3300, 1)
    r = statistics.median(py) / statistics.median(rust)
    print(f"Python Controller.tick {fmt(py)} | Rust {fmt(rust)} | {r:.2f} (target <= 2)")
    full = [per_call(lambda: ctl.update(0.0, q, qd), 2000) for _ in range(max(3, batches // 4))]
    print(f"Python Controller.update (full dict) {fmt(full)}")


def scenario(repeats):
    print("== 10 s scenario (Fig. 6 settings, flexible plant)")
    rs, ps = [], []
    cfg = kvs.ControllerConfig.fig6()
    for _ in range(repeats):  # interleaved, so load changes hit both alike
        rs += _kvs.rust_timing("scenario", 10, 1)
        t0 = time.perf_counter()
        kvs.sim.run("m16ib_swinging", cfg, duration=10.0)
        ps.append(time.perf_counter() - t0)
    ratios = sorted(p_ / r_ for p_, r_ in zip(ps, rs))
    print(f"Rust {statistics.median(rs) * 1e3:.1f} ms, Python {statistics.median(ps) * 1e3:.1f} ms: "
          f"median of paired ratios {statistics.median(ratios):.3f} (worst {ratios[-1]:.3f}); target <= 1.2")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--batches", type=int, default=40)
    a = p.parse_args()
    calls_vs_pinocchio(a.batches)
    controller_tick(a.batches)
    scenario(a.repeats)


if __name__ == "__main__":
    main()
