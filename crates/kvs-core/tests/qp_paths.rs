//! The planner's paths (`QpPath`) against Clarabel alone and against its own dense export.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use kvs_core::qp::{QpConfig, QpData, QpPath, QpPlanner};

mod common;
mod qp_case;
use qp_case::{acc_diff, case, N, T, V3};

/// Seeded random periods, from far inside the limits to far outside them, with and without move
/// blocking, the sliding gain and target accelerations: the planner with its unconstrained path and its polish
/// gives Clarabel's plan (Clarabel at the tight tolerance on every period) to the interior-point
/// tolerance, never a plan that breaks a bound, and the dual active-set method solves the
/// constrained periods.
#[test]
fn unconstrained_path_gives_clarabels_plan_on_random_periods() {
    let mut rng = common::Rng(0x2545_f491_4f6c_dd1d);
    let (mut fast, mut polished, mut warm, mut total) = (0, 0, 0, 0);
    // Exact plans that end on a terminal position bound.
    let mut bounded = 0;
    // Move blocking, the sliding gain's cross term (`QpConfig::sliding_gain`) and the rate
    // term on the accelerations' changes from a random applied one (`QpConfig::rate_weight`).
    for (block, sliding_gain, rate_weight) in [
        (1usize, 0.0, 0.0),
        (3, 0.0, 0.0),
        (11, 0.0, 0.0),
        (3, 6.0, 0.0),
        (11, 6.0, 0.0),
        (1, 0.0, 1e-7),
        (11, 0.0, 1e-6),
    ] {
        let cfg = QpConfig {
            block,
            sliding_gain,
            rate_weight,
            ..QpConfig::default()
        };
        let (mut with, mut without) = planners(cfg);
        for _ in 0..40 {
            let mut r = |a: f64, b: f64| rng.uniform(a, b);
            let limits = 10f64.powf(r(-0.35, 1.5));
            let mut c = case(limits);
            c.q0 = V3::new(r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0));
            c.qd0 = V3::new(r(-0.5, 0.5), r(-0.5, 0.5), r(-0.5, 0.5));
            let off = V3::new(r(-0.05, 0.05), r(-0.05, 0.05), r(-0.05, 0.05));
            let (w, amp) = (r(1.0, 4.0), r(0.0, 0.3));
            c.q_tgt = (1..=N)
                .map(|i| c.q0 + off + V3::repeat(amp * (w * i as f64 * T).sin()))
                .collect();
            c.qd_tgt = (1..=N)
                .map(|i| V3::repeat(amp * w * (w * i as f64 * T).cos()))
                .collect();
            let qdd: Vec<V3> = (0..N)
                .map(|i| V3::repeat(-amp * w * w * (w * i as f64 * T).sin()))
                .collect();
            let qdd_prev =
                (rate_weight > 0.0).then(|| V3::new(r(-5.0, 5.0), r(-5.0, 5.0), r(-5.0, 5.0)));
            // Terminal position bounds on some joints, some of them closer than the target:
            // never past the zero-input response (q₀ + N T q̇₀, which meets every other row
            // here), so the period stays feasible.
            for j in 0..3 {
                let zq = c.q0[j] + N as f64 * T * c.qd0[j];
                if r(0.0, 1.0) < 0.3 {
                    c.q_upper[j] = zq.max(c.q0[j]) + r(0.001, 0.04);
                }
                if r(0.0, 1.0) < 0.3 {
                    c.q_lower[j] = zq.min(c.q0[j]) - r(0.001, 0.04);
                }
            }
            let data = QpData {
                qdd_tgt: Some(&qdd),
                qdd_prev,
                ..c.data()
            };
            let a = with.solve(&data).unwrap().clone();
            let b = without.solve(&data).unwrap().clone();
            assert!(
                a.is_solved() && b.is_solved(),
                "{:?} {:?}",
                a.status,
                b.status
            );
            total += 1;
            fast += usize::from(a.path == QpPath::Unconstrained);
            polished += usize::from(a.path == QpPath::Polished);
            warm += usize::from(a.path == QpPath::WarmStart);
            assert_eq!(b.path, QpPath::InteriorPoint);
            let (d, scale) = acc_diff(&a.acc, &b.acc, 1.0);
            // Where the cost is flat along a bound (the rate term makes it flatter), Clarabel's
            // 1e-10 leaves up to ~2e-4 in the accelerations; the exact paths must then cost
            // no more than Clarabel's plan (to rounding).
            let (ca, cb) = (cost(&a, &data, &cfg), cost(&b, &data, &cfg));
            let exact = a.path != QpPath::InteriorPoint;
            assert!(
                d < 1e-4 * scale || (exact && d < 1e-2 * scale && ca <= cb * (1.0 + 1e-9)),
                "block {block}, Λ {sliding_gain}, ρ {rate_weight}, limits ×{limits:.2}, {:?}: \
                 {d} of {scale}, cost {ca} vs Clarabel's {cb}",
                a.path
            );
            if a.path != QpPath::InteriorPoint {
                let tol = 1.0 + 1e-9;
                for i in (0..N).filter(|i| i % block == 0 || i % block == block - 1) {
                    for j in 0..3 {
                        assert!(a.torque[i][j].abs() <= c.tau_max[j] * tol, "τ {i} {j}");
                    }
                }
                assert!(a
                    .qd
                    .iter()
                    .all(|v| (0..3).all(|j| v[j].abs() <= c.v_max[j] * tol)));
                for j in 0..3 {
                    let q = a.q[N][j];
                    assert!(
                        q <= c.q_upper[j] + 1e-9 && q >= c.q_lower[j] - 1e-9,
                        "terminal q {j}: {q} outside [{}, {}]",
                        c.q_lower[j],
                        c.q_upper[j]
                    );
                }
                bounded += usize::from((0..3).any(|j| {
                    let q = a.q[N][j];
                    (q - c.q_upper[j]).abs() < 1e-7 || (q - c.q_lower[j]).abs() < 1e-7
                }));
            }
        }
    }
    println!(
        "{total} periods: {fast} on the unconstrained path, {warm} warm-started, {polished} \
         polished after Clarabel; {bounded} exact plans end on a position bound"
    );
    assert!(bounded >= 10, "the position rows were exercised: {bounded}");
    assert!(
        fast > total / 5 && fast < total * 4 / 5,
        "{fast} of {total}"
    );
    // Unrelated random periods: the warm start is a stranger's active set, and the dual
    // active-set method corrects it to the exact optimum on nearly every period (Clarabel,
    // then the polish, takes the rest).
    assert!(
        warm * 20 >= (total - fast) * 19,
        "{warm} warm-started, {polished} polished, of {}",
        total - fast
    );
}

/// The dense condensed export is the planner's problem: Clarabel on it (dense Hessian, no
/// states, the rows two-sided) finds the planner's plan, polished or not, and the plan meets
/// its rows; with a terminal position bound (J1's, closer than its target) too.
#[test]
fn dense_export_is_the_planners_problem() {
    for (block, limits, bound) in [
        (1, 0.5, false),
        (3, 0.5, false),
        (11, 0.6, false),
        (1, 1e3, false),
        (1, 1e3, true),
        (3, 0.5, true),
    ] {
        let cfg = QpConfig {
            block,
            ..QpConfig::default()
        };
        let mut c = case(limits);
        if bound {
            let zq = c.q0[0] + N as f64 * T * c.qd0[0];
            c.q_upper[0] = zq + 0.005;
            c.q_lower[0] = zq - 1.0;
        }
        let mut planner = QpPlanner::<3>::new(cfg).unwrap();
        let dense = planner.dense_problem(&c.data()).unwrap();
        let plan = planner.solve(&c.data()).unwrap().clone();
        let n = dense.vars;
        let rows = dense.lower.len();
        assert_eq!(n, 3 * N / block);
        assert_eq!(
            rows,
            3 * N / block * if block > 1 { 3 } else { 2 } + usize::from(bound)
        );
        if bound {
            assert!(
                (plan.q[N][0] - c.q_upper[0]).abs() < 1e-9,
                "J1 ends on its bound: {} vs {}",
                plan.q[N][0],
                c.q_upper[0]
            );
        }
        let u: Vec<f64> = (0..N / block)
            .flat_map(|k| (0..3).map(move |j| (k, j)))
            .map(|(k, j)| plan.acc[k * block][j])
            .collect();
        for r in 0..rows {
            let v: f64 = (0..n).map(|c| dense.a[r * n + c] * u[c]).sum();
            assert!(
                v <= dense.upper[r] + 1e-6 && v >= dense.lower[r] - 1e-6,
                "row {r}: {} ≤ {v} ≤ {}",
                dense.lower[r],
                dense.upper[r]
            );
        }
        let p = CscMatrix::from(
            &(0..n)
                .map(|r| {
                    (0..n)
                        .map(|c| if c >= r { dense.h[r * n + c] } else { 0.0 })
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>(),
        );
        let a = CscMatrix::from(
            &(0..2 * rows)
                .map(|r| {
                    let (row, sign) = (r % rows, if r < rows { 1.0 } else { -1.0 });
                    (0..n)
                        .map(|c| sign * dense.a[row * n + c])
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>(),
        );
        let b: Vec<f64> = dense
            .upper
            .iter()
            .copied()
            .chain(dense.lower.iter().map(|l| -l))
            .collect();
        let settings = qp_case::tight_settings();
        let cones = [SupportedConeT::NonnegativeConeT(2 * rows)];
        let mut solver = DefaultSolver::new(&p, &dense.f, &a, &b, &cones, settings).unwrap();
        solver.solve();
        let x = &solver.solution.x;
        let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let d = x
            .iter()
            .zip(&u)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let obj = |v: &[f64]| -> f64 {
            let mut o = 0.0;
            for r in 0..n {
                o += dense.f[r] * v[r];
                for c2 in 0..n {
                    o += 0.5 * v[r] * dense.h[r * n + c2] * v[c2];
                }
            }
            o
        };
        let status = solver.solution.status;
        println!(
            "block {block}, limits ×{limits}, bound {bound}: {:?}, max |Δu| {d:.2e} of \
             {scale:.1}; objective {:.9e}, the dense problem's Clarabel {:.9e} ({status:?})",
            plan.path,
            obj(&u),
            obj(x)
        );
        // Where Clarabel stops short of its 1e-12 on the dense form (the position row makes it
        // harder to scale), the planner's plan must be no worse than Clarabel's (it met every
        // row above).
        let solved = matches!(status, clarabel::solver::SolverStatus::Solved);
        assert!(
            d < 1e-5 * scale || (!solved && obj(&u) <= obj(x) + 1e-9 * obj(x).abs()),
            "block {block}: {d} of {scale}"
        );
    }
}

/// Consecutive periods of a receding horizon (the state following each plan, a swinging
/// target, torque limits binding on part of the swing): the warm start — the last period's
/// active bounds and the ones the unconstrained plan breaks — gives most constrained periods
/// their plan without Clarabel, and every plan is within the bounds at no higher a cost than
/// Clarabel's at the tight tolerance.
#[test]
fn warm_start_reuses_the_last_periods_active_set() {
    for block in [1usize, 11] {
        let cfg = QpConfig {
            block,
            ..QpConfig::default()
        };
        let (mut with, mut without) = planners(cfg);
        // Torque-limited (the velocity limits out of reach: where a velocity bound holds over
        // a stretch, the torque rows there are dependent on it and the warm start's guess —
        // every bound the unconstrained plan breaks — falls back to Clarabel, which the
        // random periods above cover).
        let mut c = case(0.35);
        c.v_max = [5.0; 3];
        let (mut constrained, mut warm) = (0, 0);
        for k in 0..90 {
            let t0 = k as f64 * N as f64 * T;
            let at = |t: f64| {
                (
                    V3::new(0.3, 0.5, -0.4) + V3::new(0.4, -0.3, 0.5) * (2.0 * t).sin(),
                    V3::new(0.4, -0.3, 0.5) * 2.0 * (2.0 * t).cos(),
                )
            };
            c.q_tgt = (1..=N).map(|i| at(t0 + i as f64 * T).0).collect();
            c.qd_tgt = (1..=N).map(|i| at(t0 + i as f64 * T).1).collect();
            let a = with.solve(&c.data()).unwrap().clone();
            let b = without.solve(&c.data()).unwrap().clone();
            assert!(a.is_solved() && b.is_solved());
            // Optimal: within every bound, at no higher a cost than Clarabel's (which meets
            // its bounds to 1e-10). Not the accelerations: where a bound binds over a stretch
            // the cost is nearly flat along some directions, and Clarabel at 1e-10 is up to
            // 1e-3 of them off where the cost agrees to ten digits.
            let (ca, cb) = (cost(&a, &c.data(), &cfg), cost(&b, &c.data(), &cfg));
            assert!(
                ca <= cb * (1.0 + 1e-8),
                "block {block} period {k} {:?}: {ca} vs {cb}",
                a.path
            );
            let tol = 1.0 + 1e-9;
            for i in (0..N).filter(|i| i % block == 0 || i % block == block - 1) {
                for j in 0..3 {
                    assert!(a.torque[i][j].abs() <= c.tau_max[j] * tol, "τ {i} {j}");
                    assert!(a.qd[i + 1][j].abs() <= c.v_max[j] * tol, "v {i} {j}");
                }
            }
            if a.path != QpPath::Unconstrained {
                constrained += 1;
                warm += usize::from(a.path == QpPath::WarmStart);
            }
            c.q0 = a.q[N];
            c.qd0 = a.qd[N];
        }
        println!("block {block}: {warm} of {constrained} constrained periods warm-started");
        assert_eq!(with.warm_started_solves() as usize, warm);
        assert!(constrained >= 20, "{constrained}");
        assert!(warm * 4 >= constrained * 3, "{warm} of {constrained}");
    }
}

/// The QP's cost of `plan` for `d` (block-end samples weighted `B`, the terminal one `B + λ`;
/// the regularisation toward `d`'s target accelerations; the rate term from `d`'s applied
/// acceleration, else its first target acceleration, else zero).
fn cost(plan: &kvs_core::qp::QpPlan<3>, d: &QpData<'_, 3>, cfg: &QpConfig) -> f64 {
    let b = cfg.block as f64;
    let mut j = 0.0;
    for i in (1..=N).filter(|i| i % cfg.block == 0) {
        let w = if i == N { b + cfg.lambda } else { b };
        let e = plan.q[i] - d.q_tgt[i - 1];
        let s = plan.qd[i] - d.qd_tgt[i - 1] + e * cfg.sliding_gain;
        j += w * (e.norm_squared() + cfg.mu * s.norm_squared());
    }
    let tgt = |i: usize| d.qdd_tgt.map_or(V3::zeros(), |a| a[i]);
    let mut prev = d.qdd_prev.unwrap_or(tgt(0));
    for (i, a) in plan.acc.iter().enumerate() {
        j += cfg.regularization * (a - tgt(i)).norm_squared();
        j += cfg.rate_weight * (a - prev).norm_squared();
        prev = *a;
    }
    j
}

/// The planner as shipped, and the same planner with Clarabel on every period.
fn planners(cfg: QpConfig) -> (QpPlanner<3>, QpPlanner<3>) {
    let without = QpConfig {
        unconstrained_path: false,
        active_set_tolerance: 0.0,
        ..cfg
    };
    (
        QpPlanner::<3>::new(cfg).unwrap(),
        QpPlanner::<3>::new(without).unwrap(),
    )
}
