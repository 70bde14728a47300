"""The optimal law's QP solved by kvs and by two peer solvers, side by side in one run.

The problems are the QP bench's (``cargo bench --bench qp --features qp``): J1..J3, N steps of
1 ms, 300 consecutive vision periods of a target swinging in joint space with an offset step at
period 100, the state following kvs's plan, the torque limits binding in about a third of the
periods. Each period is built through the bindings (``kvs.OptimalKvs.problem`` exports the same
QP in dense condensed form) and solved

- by kvs (``OptimalKvs.solve``: the exact unconstrained path, else the warm start from the last
  period's active bounds, else Clarabel (a coarse screen, then the full problem) and the
  polish),
- by kvs with Clarabel on every period (``unconstrained_path=False, active_set_tolerance=0``:
  the planner as it was before the unconstrained path, for the before/after ratio),
- by DAQP (dense active set, ``pip install daqp``), called cold each period, and **hot**: one
  ``daqp.Model`` kept across the periods, its data updated each period (``Model.update``), so
  its working set carries over from the last period's solution as kvs's warm start does,
- by PIQP (dense interior point, ``pip install piqp``), set up and solved each period.

Times are wall times around each call from Python (kvs's include building its result arrays),
and, where the solver reports one, its own time inside. Agreement is the largest difference of
the block accelerations from DAQP's, over all periods, relative to the largest acceleration.

    python benches/python/qp_peers.py [--n 33] [--block 1] [--periods 300] [--soft]

``--soft`` adds the Rust bench's four soft rows (``cargo bench --bench qp``, "with 4 soft
rows"): bounds on the positions at the last two block ends, the field of view's and the approach
cone's kind, tight on part of the swing, at an exact penalty. kvs solves them as multipliers
bounded by the penalty; the peers get the same problem in its explicit slack form, one slack
``s ≥ 0`` per row (``soft_A u − s ≤ soft_upper``, cost ``soft_weight · s``), with ``ε s²`` added
for DAQP, whose dual method needs a strictly convex cost (``ε`` 1e-9 of the Hessian's largest
diagonal entry; the agreement column shows what it changes). Clarabel on every period is left
out then: that path plans without the soft rows.

Besides median, p90 and worst of each, the kvs-against-hot-DAQP ratios per period kind (kvs's
path: ``unconstrained``, ``warm`` start, ``clarabel`` with the polish, ...).

The last line reads ``qp-peers N=33 block=1: kvs median <µs> daqp median <µs> ratio <kvs/daqp>``
(wall times). The machine is shared: compare the ratios.
"""

import argparse
import statistics
import sys
import time

import numpy as np

import kvs

try:
    import daqp
except ImportError:  # pragma: no cover - reported below
    daqp = None
try:
    import piqp
except ImportError:  # pragma: no cover
    piqp = None

DT = 1e-3
MASS = np.array([[20.0, 2.0, 1.0], [2.0, 15.0, 3.0], [1.0, 3.0, 8.0]])
COR = np.array([[0.5, -0.2, 0.1], [0.3, 0.4, -0.1], [0.0, 0.2, 0.3]])
GRAV = np.array([0.0, 150.0, 60.0])
V_MAX = np.full(3, 2.5)
TAU_MAX = np.array([240.0, 320.0, 120.0])


def target(t, k):
    off = 0.15 if k >= 100 else 0.0
    q = np.array([0.3 + 0.2 * np.sin(3 * t) + off, 0.5 + 0.05 * np.cos(1.5 * t), -0.4])
    qd = np.array([0.6 * np.cos(3 * t), -0.075 * np.sin(1.5 * t), 0.0])
    return q, qd


def soft_rows(blocks):
    """The Rust bench's four soft rows (``benches/qp.rs``): J1 + 0.3 J2 ≤ 0.62 rad and
    J2 − J3 ≥ 0.85 rad at the last two block ends, penalty 1e3, one ``[end, g, h, penalty]`` each."""
    last, before = blocks, max(blocks, 2) - 1
    return np.array(
        [
            [last, 1.0, 0.3, 0.0, 0.62, 1e3],
            [before, 1.0, 0.3, 0.0, 0.62, 1e3],
            [last, 0.0, -1.0, 1.0, -0.85, 1e3],
            [before, 0.0, -1.0, 1.0, -0.85, 1e3],
        ]
    )


def slack_form(qp, eps, bounds_as_rows=False):
    """The exact-penalty problem as a QP over ``x = [s; u]``: ``min ½ uᵀHu + fᵀu + wᵀs + ε‖s‖²/2``
    s.t. the hard rows, ``soft_A u − s ≤ soft_upper`` and ``s ≥ 0``. Returns ``H, f, A, lower,
    upper``; the slacks' bounds lead the bound vectors as DAQP's simple bounds on the first
    variables (``A`` has no rows for them), or, ``bounds_as_rows``, as rows of ``A``."""
    k, n = qp["soft_A"].shape
    H = np.zeros((k + n, k + n))
    H[:k, :k] = eps * np.eye(k)
    H[k:, k:] = qp["H"]
    f = np.concatenate([qp["soft_weight"], qp["f"]])
    hard = np.hstack([np.zeros((qp["A"].shape[0], k)), qp["A"]])
    soft = np.hstack([-np.eye(k), qp["soft_A"]])
    A = np.vstack([hard, soft])
    lower = np.concatenate([qp["lower"], np.full(k, -np.inf)])
    upper = np.concatenate([qp["upper"], qp["soft_upper"]])
    s_lo, s_up = np.zeros(k), np.full(k, np.inf)
    if bounds_as_rows:
        A = np.vstack([np.hstack([np.eye(k), np.zeros((k, n))]), A])
    return H, f, A, np.concatenate([s_lo, lower]), np.concatenate([s_up, upper])


def stats(xs):
    s = sorted(xs)
    return statistics.median(s), s[int(len(s) * 0.9)], s[-1]


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=33, help="horizon N (steps)")
    p.add_argument("--block", type=int, default=1, help="move blocking (divides N)")
    p.add_argument("--periods", type=int, default=300)
    p.add_argument("--soft", action="store_true", help="add the Rust bench's four soft position rows")
    a = p.parse_args()
    n, block = a.n, a.block
    if n % block:
        sys.exit(f"--block {block} must divide --n {n}")
    shipped = kvs.OptimalKvs(3, kvs.QpConfig(horizon=n, block=block))
    clarabel = kvs.OptimalKvs(
        3, kvs.QpConfig(horizon=n, block=block, unconstrained_path=False, active_set_tolerance=0.0)
    )
    q, qd = np.array([0.3, 0.5, -0.4]), np.zeros(3)
    times = {k: [] for k in ("kvs", "kvs, Clarabel every period", "daqp", "daqp hot", "piqp")}
    hot = daqp.Model() if daqp is not None else None
    kinds = []
    inside = {k: [] for k in times}
    diff = {k: 0.0 for k in times}
    scale = 1e-300
    paths = {}
    broken = 0
    hot_iters = []
    hot_solve = []
    changed = {"H": 0, "A": 0}
    last = None
    if a.soft:
        del times["kvs, Clarabel every period"]
    nsoft = 4 if a.soft else 0
    for k in range(a.periods):
        t0 = k * n * DT
        tg = [target(t0 + i * DT, k) for i in range(1, n + 1)]
        args = (DT, q, qd, np.array([x[0] for x in tg]), np.array([x[1] for x in tg]), MASS, COR, GRAV, V_MAX, TAU_MAX)
        kw = {"soft": soft_rows(n // block)} if a.soft else {}
        qp = shipped.problem(*args, **kw)
        s = time.perf_counter()
        plan = shipped.solve(*args, **kw)
        el = time.perf_counter() - s
        u = {"kvs": plan["acc"][::block].reshape(-1)}
        if not a.soft:
            s = time.perf_counter()
            plan_c = clarabel.solve(*args)
            el_c = time.perf_counter() - s
            u["kvs, Clarabel every period"] = plan_c["acc"][::block].reshape(-1)
        H, f, A, lo, up = slack_form(qp, eps=1e-9 * float(np.diag(qp["H"]).max())) if a.soft else (
            qp["H"], qp["f"], qp["A"], qp["lower"], qp["upper"])
        if daqp is not None:
            # The slacks are the first variables, bounded below by 0 as DAQP's simple bounds.
            # DAQP's infinity is 1e30.
            sense = np.zeros(len(up), dtype=np.intc)
            lo, up = np.maximum(lo, -1e30), np.minimum(up, 1e30)
            s = time.perf_counter()
            x, _, flag, info = daqp.solve(H, f, A, up, lo, sense)
            el_d = time.perf_counter() - s
            if flag < 1:
                sys.exit(f"period {k}: DAQP exit flag {flag}")
            u["daqp"] = np.asarray(x)[nsoft:]
            # Hot: only what changed is passed to the update (H and A are often the same as
            # the last period's: then DAQP keeps its factor of H and its A R⁻¹). The update
            # is DAQP's own work (its LDP transform: R⁻¹, A R⁻¹, the bounds' shift), done in C
            # with the GIL released, so it is counted in DAQP's time beside the solve's.
            s = time.perf_counter()
            if k == 0:
                hot.setup(H, f, A, up, lo, sense)
            else:
                same_h, same_a = np.array_equal(H, last[0]), np.array_equal(A, last[1])
                u_s = time.perf_counter()
                hot.update(H=None if same_h else H, f=f, A=None if same_a else A, bupper=up, blower=lo)
                el_u = time.perf_counter() - u_s
                changed["H"] += int(not same_h)
                changed["A"] += int(not same_a)
            last = (H, A)
            xh, _, flag_h, info_h = hot.solve()
            el_h = time.perf_counter() - s
            if flag_h < 1:
                sys.exit(f"period {k}: hot DAQP exit flag {flag_h}")
            u["daqp hot"] = np.asarray(xh)[nsoft:]
            if k > 0:
                hot_iters.append(info_h["iterations"])
        if piqp is not None:
            s = time.perf_counter()
            solver = piqp.DenseSolver()
            solver.settings.eps_abs = 1e-10
            solver.settings.eps_rel = 1e-10
            solver.settings.compute_timings = True
            if a.soft:
                # PIQP takes the semidefinite slack form as it is (no ε), the slacks' bounds as rows.
                Hp, fp, Ap, lp, upp = slack_form(qp, eps=0.0, bounds_as_rows=True)
                solver.setup(Hp, fp, None, None, Ap, lp, upp)
            else:
                solver.setup(qp["H"], qp["f"], None, None, qp["A"], qp["lower"], qp["upper"])
            status = solver.solve()
            el_p = time.perf_counter() - s
            if status != piqp.PIQP_SOLVED:
                sys.exit(f"period {k}: PIQP {status}")
            u["piqp"] = np.asarray(solver.result.x)[nsoft:]
        if k == 0:
            continue  # the first period builds the solvers
        paths[plan["path"]] = paths.get(plan["path"], 0) + 1
        kinds.append(plan["path"])
        times["kvs"].append(el)
        inside["kvs"].append(plan["solve_time"])
        if not a.soft:
            times["kvs, Clarabel every period"].append(el_c)
            inside["kvs, Clarabel every period"].append(plan_c["solve_time"])
        broken += int(plan["soft_excess"] > 1e-9)
        if daqp is not None:
            times["daqp"].append(el_d)
            inside["daqp"].append(info["solve_time"] + info["setup_time"])
            times["daqp hot"].append(el_h)
            inside["daqp hot"].append(el_u + info_h["solve_time"] + info_h["setup_time"])
            hot_solve.append(info_h["solve_time"] + info_h["setup_time"])
        if piqp is not None:
            times["piqp"].append(el_p)
            inside["piqp"].append(solver.result.info.run_time)
        ref = u.get("daqp", u["kvs"])
        scale = max(scale, float(np.abs(ref).max()))
        for name, x in u.items():
            diff[name] = max(diff[name], float(np.abs(x - ref).max()))
        q, qd = plan["q"][n], plan["qd"][n]

    m = len(times["kvs"])
    print(f"QP per vision period, J1..J3, N = {n}, move blocking {block}, {m} periods after the first")
    print(f"kvs paths: {paths}")
    if a.soft:
        print(f"soft rows: {nsoft} per period; periods whose kvs plan breaks one (at its price): {broken} of {m}")
    print(f"{'solver':<30} {'wall median':>12} {'p90':>8} {'worst':>8}   {'inside median':>13} {'p90':>8} {'worst':>8}   agreement")
    for name in times:
        if not times[name]:
            print(f"{name:<30} (not installed: pip install {name})")
            continue
        w, i = stats(times[name]), stats(inside[name])
        agree = "reference" if name == "daqp" else f"{diff[name]:.1e} rad/s² ({diff[name] / scale:.1e} rel.)"
        print(
            f"{name:<30} {w[0] * 1e6:10.1f}µs {w[1] * 1e6:7.1f}µs {w[2] * 1e6:7.1f}µs   "
            f"{i[0] * 1e6:11.1f}µs {i[1] * 1e6:7.1f}µs {i[2] * 1e6:7.1f}µs   {agree}"
        )
    kw = stats(times["kvs"])
    if not a.soft:
        cw = stats(times["kvs, Clarabel every period"])
        print(
            f"kvs / kvs with Clarabel every period (wall): median {kw[0] / cw[0]:.3f}, p90 {kw[1] / cw[1]:.3f}, "
            f"worst {kw[2] / cw[2]:.3f}"
        )
    if times["piqp"]:
        pw = stats(times["piqp"])
        print(f"kvs / piqp (wall): median {kw[0] / pw[0]:.3f}, p90 {kw[1] / pw[1]:.3f}, worst {kw[2] / pw[2]:.3f}")
    if times["daqp hot"]:
        hw = stats(times["daqp hot"])
        print(f"kvs / hot daqp (wall): median {kw[0] / hw[0]:.3f}, p90 {kw[1] / hw[1]:.3f}, worst {kw[2] / hw[2]:.3f}")
        # The solvers' own times ("inside"): kvs's solve_time (its condensing, factor and
        # steps), hot DAQP's update (timed around the call: its C work, the arrays passed by
        # pointer) and its solve's setup_time + solve_time.
        ki, hi = stats(inside["kvs"]), stats(inside["daqp hot"])
        print(f"kvs / hot daqp (inside): median {ki[0] / hi[0]:.3f}, p90 {ki[1] / hi[1]:.3f}, worst {ki[2] / hi[2]:.3f}")
        hs = stats(hot_solve)
        print(
            f"hot daqp's solve alone (without its update): median {hs[0] * 1e6:.1f} µs, worst {hs[2] * 1e6:.1f} µs"
        )
        print(
            f"hot daqp: iterations median {statistics.median(hot_iters)}, worst {max(hot_iters)}; "
            f"periods whose H / A changed (updated): {changed['H']} / {changed['A']} of {m}"
        )
        for kind in sorted(set(kinds)):
            ks = [t for t, c in zip(inside["kvs"], kinds) if c == kind]
            hs = [t for t, c in zip(inside["daqp hot"], kinds) if c == kind]
            sk, sh = stats(ks), stats(hs)
            print(
                f"  {kind:<14} {len(ks):4d} periods, inside: kvs {sk[0] * 1e6:7.1f} / {sk[2] * 1e6:7.1f} µs, "
                f"hot daqp {sh[0] * 1e6:7.1f} / {sh[2] * 1e6:7.1f} µs (median / worst)"
            )
        print(
            f"qp-peers-hot N={n} block={block}{' soft=4' if a.soft else ''} (inside): kvs median {ki[0] * 1e6:.1f} worst {ki[2] * 1e6:.1f} "
            f"hot daqp median {hi[0] * 1e6:.1f} worst {hi[2] * 1e6:.1f}"
        )
    if times["daqp"]:
        dw = stats(times["daqp"])
        print(f"kvs / daqp (wall): median {kw[0] / dw[0]:.3f}, p90 {kw[1] / dw[1]:.3f}, worst {kw[2] / dw[2]:.3f}")
        print(
            f"qp-peers N={n} block={block}: kvs median {kw[0] * 1e6:.1f} daqp median {dw[0] * 1e6:.1f} "
            f"ratio {kw[0] / dw[0]:.3f}"
        )
    else:
        print("qp-peers: DAQP is not installed (pip install daqp)")


if __name__ == "__main__":
    main()
