//! The QP planner against independent references: the closed-form least-squares plan when no
//! constraint is active, and a tight-tolerance solve of the *condensed* formulation (accelerations
//! only, states eliminated — a different problem matrix) when the torque limits bind.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use kvs_core::nalgebra::{DMatrix, DVector, Matrix3};
use kvs_core::qp::{QpConfig, QpData, QpError, QpPath, QpPlanner};

mod qp_case;
use qp_case::{acc_diff, case, Case, N, T, V3};

/// Condensed matrices: q(i) = q₀ + iTq̇₀ + Σ_k Γq[i,k] u_k, q̇(i) = q̇₀ + Σ_k Γv[i,k] u_k (per joint).
fn gammas() -> (DMatrix<f64>, DMatrix<f64>) {
    let mut gq = DMatrix::zeros(N, N);
    let mut gv = DMatrix::zeros(N, N);
    for i in 1..=N {
        for k in 0..i {
            gq[(i - 1, k)] = ((i - k - 1) as f64 + 0.5) * T * T;
            gv[(i - 1, k)] = T;
        }
    }
    (gq, gv)
}

/// The acceleration applied before the test periods (for the rate term).
const PREV: [f64; 3] = [3.0, -2.0, 1.5];

/// `Σ_k (u_k − u_{k−1})²` with `u_{−1}` given: `DᵀD` over the steps.
fn rate_matrix() -> DMatrix<f64> {
    DMatrix::from_fn(N, N, |k, l| match (k, l) {
        _ if k == l && k + 1 < N => 2.0,
        _ if k == l => 1.0,
        _ if k.abs_diff(l) == 1 => -1.0,
        _ => 0.0,
    })
}

#[test]
fn unconstrained_plan_is_the_least_squares_solution() {
    // The paper's weight S = diag(I, μI), with the sliding gain's cross term, and with the
    // rate term on the accelerations' changes.
    for (gain, rate) in [(0.0, 0.0), (8.0, 0.0), (0.0, 1e-6), (8.0, 1e-7)] {
        unconstrained_plan_with(QpConfig {
            sliding_gain: gain,
            rate_weight: rate,
            ..QpConfig::default()
        });
    }
}

fn unconstrained_plan_with(cfg: QpConfig) {
    let c = case(1e4);
    let data = QpData {
        qdd_prev: Some(V3::from(PREV)),
        ..c.data()
    };
    let mut planner = QpPlanner::<3>::new(cfg).unwrap();
    let plan = planner.solve(&data).unwrap().clone();
    assert!(plan.is_solved(), "{:?}", plan.status);
    assert_eq!(plan.path, QpPath::Unconstrained);
    assert_eq!(planner.unconstrained_solves(), 1);
    // And Clarabel on the whole problem, for comparison.
    let clarabel = QpPlanner::<3>::new(QpConfig {
        unconstrained_path: false,
        active_set_tolerance: 0.0,
        ..cfg
    })
    .unwrap()
    .solve(&data)
    .unwrap()
    .clone();
    assert_eq!(clarabel.path, QpPath::InteriorPoint);
    let (gq, gv) = gammas();
    let w = DVector::from_fn(N, |i, _| if i == N - 1 { 1.0 + cfg.lambda } else { 1.0 });
    let wm = DMatrix::from_diagonal(&w);
    // The velocity term on the sliding variable ė + Λe: its Γ is Γv + ΛΓq.
    let gs = &gv + &gq * cfg.sliding_gain;
    let h = gq.transpose() * &wm * &gq
        + gs.transpose() * &wm * &gs * cfg.mu
        + DMatrix::identity(N, N) * cfg.regularization
        + rate_matrix() * cfg.rate_weight;
    let (mut worst, mut worst_clarabel, mut scale) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..3 {
        let rq = DVector::from_fn(N, |i, _| {
            c.q_tgt[i][j] - c.q0[j] - (i + 1) as f64 * T * c.qd0[j]
        });
        let rv = DVector::from_fn(N, |i, _| c.qd_tgt[i][j] - c.qd0[j]);
        let rs = &rv + &rq * cfg.sliding_gain;
        let mut g = gq.transpose() * &wm * &rq + gs.transpose() * &wm * rs * cfg.mu;
        g[0] += cfg.rate_weight * PREV[j];
        let u = h.clone().cholesky().unwrap().solve(&g);
        for i in 0..N {
            worst = worst.max((plan.acc[i][j] - u[i]).abs());
            worst_clarabel = worst_clarabel.max((clarabel.acc[i][j] - u[i]).abs());
            scale = scale.max(u[i].abs());
        }
    }
    println!(
        "max |Δu| = {worst:e} rad/s² (unconstrained path), {worst_clarabel:e} (Clarabel) on \
         accelerations up to {scale:.1} rad/s²"
    );
    // The unconstrained path solves the normal equations directly: to rounding.
    assert!(worst < 1e-9 * scale, "{worst} vs {scale}");
    assert!(worst_clarabel < 1e-5 * scale, "{worst_clarabel} vs {scale}");
    // The states are the integrals of the accelerations.
    for i in 0..N {
        let q = plan.q[i] + plan.qd[i] * T + plan.acc[i] * (0.5 * T * T);
        assert!((q - plan.q[i + 1]).norm() < 1e-9);
        assert!((plan.qd[i] + plan.acc[i] * T - plan.qd[i + 1]).norm() < 1e-9);
    }
}

/// The same problem condensed (accelerations only) and solved at a tight tolerance.
fn condensed_reference(c: &Case, cfg: &QpConfig) -> Vec<V3> {
    let (gq, gv) = gammas();
    let nv = 3 * N;
    let idx = |i: usize, j: usize| i * 3 + j;
    let mut p = DMatrix::<f64>::zeros(nv, nv);
    let mut q = DVector::<f64>::zeros(nv);
    for j in 0..3 {
        for i in 1..=N {
            let w = if i == N { 1.0 + cfg.lambda } else { 1.0 };
            let rq = c.q_tgt[i - 1][j] - c.q0[j] - i as f64 * T * c.qd0[j];
            let rv = c.qd_tgt[i - 1][j] - c.qd0[j];
            // The velocity term on the sliding variable ė + Λe.
            let lam = cfg.sliding_gain;
            let gs = |k: usize| gv[(i - 1, k)] + lam * gq[(i - 1, k)];
            let rs = rv + lam * rq;
            for k in 0..i {
                q[idx(k, j)] -= 2.0 * w * (gq[(i - 1, k)] * rq + cfg.mu * gs(k) * rs);
                for l in 0..i {
                    p[(idx(k, j), idx(l, j))] +=
                        2.0 * w * (gq[(i - 1, k)] * gq[(i - 1, l)] + cfg.mu * gs(k) * gs(l));
                }
            }
        }
    }
    for k in 0..nv {
        p[(k, k)] += 2.0 * cfg.regularization;
    }
    let dd = rate_matrix();
    for j in 0..3 {
        for k in 0..N {
            for l in 0..N {
                p[(idx(k, j), idx(l, j))] += 2.0 * cfg.rate_weight * dd[(k, l)];
            }
        }
        q[idx(0, j)] -= 2.0 * cfg.rate_weight * PREV[j];
    }
    // Rows: velocity ±, torque ±.
    let mut rows: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    for i in 1..=N {
        for j in 0..3 {
            let coeffs: Vec<(usize, f64)> = (0..i).map(|k| (idx(k, j), T)).collect();
            rows.push((coeffs.clone(), c.v_max[j] - c.qd0[j]));
            rows.push((
                coeffs.iter().map(|&(k, v)| (k, -v)).collect(),
                c.v_max[j] + c.qd0[j],
            ));
        }
    }
    for i in 0..N {
        for j in 0..3 {
            let bias = c.gravity[j] + (c.coriolis * c.qd0)[j];
            let mut coeffs = Vec::new();
            for k in 0..3 {
                coeffs.push((idx(i, k), c.mass[(j, k)]));
                for l in 0..i {
                    coeffs.push((idx(l, k), c.coriolis[(j, k)] * T));
                }
            }
            rows.push((coeffs.clone(), c.tau_max[j] - bias));
            rows.push((
                coeffs.iter().map(|&(k, v)| (k, -v)).collect(),
                c.tau_max[j] + bias,
            ));
        }
    }
    let m = rows.len();
    let mut a = DMatrix::<f64>::zeros(m, nv);
    let mut b = vec![0.0; m];
    for (r, (coeffs, rhs)) in rows.iter().enumerate() {
        for &(k, v) in coeffs {
            a[(r, k)] += v;
        }
        b[r] = *rhs;
    }
    let csc = |mat: &DMatrix<f64>, upper: bool| {
        let (nr, nc) = mat.shape();
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for cc in 0..nc {
            for rr in 0..nr {
                if (!upper || rr <= cc) && mat[(rr, cc)] != 0.0 {
                    rowval.push(rr);
                    nzval.push(mat[(rr, cc)]);
                }
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(nr, nc, colptr, rowval, nzval)
    };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .unwrap();
    let mut s = DefaultSolver::new(
        &csc(&p, true),
        q.as_slice(),
        &csc(&a, false),
        &b,
        &[SupportedConeT::NonnegativeConeT(m)],
        settings,
    )
    .unwrap();
    s.solve();
    (0..N)
        .map(|i| {
            V3::new(
                s.solution.x[idx(i, 0)],
                s.solution.x[idx(i, 1)],
                s.solution.x[idx(i, 2)],
            )
        })
        .collect()
}

#[test]
fn torque_limited_plan_matches_a_tight_condensed_reference_and_respects_the_limits() {
    for (gain, rate) in [(0.0, 0.0), (8.0, 0.0), (0.0, 1e-6)] {
        torque_limited_plan_with(QpConfig {
            sliding_gain: gain,
            rate_weight: rate,
            ..QpConfig::default()
        });
    }
}

fn torque_limited_plan_with(cfg: QpConfig) {
    // Limits tight enough that the torque rows bind (the unconstrained plan asks for more).
    let c = case(0.5);
    let data = QpData {
        qdd_prev: Some(V3::from(PREV)),
        ..c.data()
    };
    let mut planner = QpPlanner::<3>::new(cfg).unwrap();
    let plan = planner.solve(&data).unwrap().clone();
    assert!(plan.is_solved(), "{:?}", plan.status);
    assert_ne!(plan.path, QpPath::Unconstrained, "a bound is active");
    let reference = condensed_reference(&c, &cfg);
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    let mut binding = 0;
    for i in 0..N {
        worst = worst.max((plan.acc[i] - reference[i]).amax());
        scale = scale.max(reference[i].amax());
        for j in 0..3 {
            assert!(
                plan.torque[i][j].abs() <= c.tau_max[j] * (1.0 + 1e-6),
                "τ {i} {j}"
            );
            if plan.torque[i][j].abs() > c.tau_max[j] * 0.999 {
                binding += 1;
            }
        }
        for j in 0..3 {
            assert!(plan.qd[i + 1][j].abs() <= c.v_max[j] + 1e-6);
        }
    }
    println!(
        "max |Δu| vs the tight condensed solve: {worst:e} rad/s² (of {scale:.1}); {binding} torque \
         rows binding; {} iterations, {:.0} µs",
        plan.iterations,
        plan.solve_time * 1e6
    );
    assert!(binding > 0, "the case must exercise the torque limits");
    assert!(worst < 1e-4 * scale, "{worst} vs {scale}");
}

#[test]
fn in_place_updates_give_what_a_fresh_solver_gives() {
    let cfg = QpConfig::default();
    let mut reused = QpPlanner::<3>::new(cfg).unwrap();
    let first = case(0.5);
    reused.solve(&first.data()).unwrap();
    let mut second = case(0.6);
    for (k, q) in second.q_tgt.iter_mut().enumerate() {
        *q += V3::new(0.01, 0.0, -0.02) * (k as f64 / N as f64);
    }
    second.mass[(0, 0)] = 25.0;
    second.gravity = V3::new(10.0, 120.0, 40.0);
    let a = reused.solve(&second.data()).unwrap().clone();
    let b = QpPlanner::<3>::new(cfg)
        .unwrap()
        .solve(&second.data())
        .unwrap()
        .clone();
    assert_eq!(reused.solves(), 2);
    let (d, scale) = acc_diff(&a.acc, &b.acc, 0.0);
    // Agreement to the interior-point tolerance (the equilibration is the first data's).
    assert!(d < 1e-4 * scale, "updated vs fresh: {d} of {scale}");
}

#[test]
fn bad_data_is_an_error_not_a_panic() {
    let mut planner = QpPlanner::<3>::new(QpConfig::default()).unwrap();
    let mut c = case(1.0);
    c.q_tgt[5] = V3::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(planner.solve(&c.data()), Err(QpError::BadData(_))));
    let mut c = case(1.0);
    c.q_tgt.pop();
    assert!(matches!(planner.solve(&c.data()), Err(QpError::BadData(_))));
    let mut c = case(1.0);
    c.tau_max[1] = 0.0;
    assert!(matches!(planner.solve(&c.data()), Err(QpError::BadData(_))));
    assert!(QpPlanner::<3>::new(QpConfig {
        horizon: 0,
        ..QpConfig::default()
    })
    .is_err());
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        for (cfg, name) in [
            (
                QpConfig {
                    sliding_gain: bad,
                    ..QpConfig::default()
                },
                "qp.sliding_gain",
            ),
            (
                QpConfig {
                    rate_weight: bad,
                    ..QpConfig::default()
                },
                "qp.rate_weight",
            ),
        ] {
            let e = QpPlanner::<3>::new(cfg);
            assert!(
                matches!(e, Err(QpError::Config(kvs_core::FieldError { field, .. })) if field == name),
                "{name} = {bad}"
            );
        }
    }
    // A non-finite applied acceleration is bad data.
    let c = case(1.0);
    let data = QpData {
        qdd_prev: Some(V3::new(0.0, f64::NAN, 0.0)),
        ..c.data()
    };
    assert!(matches!(planner.solve(&data), Err(QpError::BadData(_))));
}

/// The cost (10) of a plan, every step: Σ w_i (‖e_q‖² + μ‖e_q̇ + Λe_q‖²) + ε‖q̈‖² (Λ = 0: the
/// paper's).
fn full_cost(plan: &kvs_core::qp::QpPlan<3>, c: &Case, cfg: &QpConfig) -> f64 {
    let mut j = 0.0;
    for i in 1..=N {
        let w = if i == N { 1.0 + cfg.lambda } else { 1.0 };
        let e = plan.q[i] - c.q_tgt[i - 1];
        let s = plan.qd[i] - c.qd_tgt[i - 1] + e * cfg.sliding_gain;
        j += w * (e.norm_squared() + cfg.mu * s.norm_squared());
        j += cfg.regularization * plan.acc[i - 1].norm_squared();
    }
    j
}

#[test]
fn move_blocked_plans_keep_every_step_within_the_limits_at_a_small_cost() {
    // Torque-limited case: blocks of 3 steps (11 blocks) against the full problem.
    let c = case(0.5);
    let full_cfg = QpConfig::default();
    let full = QpPlanner::<3>::new(full_cfg)
        .unwrap()
        .solve(&c.data())
        .unwrap()
        .clone();
    for block in [3, 11] {
        let cfg = QpConfig {
            block,
            ..QpConfig::default()
        };
        let mut planner = QpPlanner::<3>::new(cfg).unwrap();
        let plan = planner.solve(&c.data()).unwrap().clone();
        assert!(plan.is_solved(), "{:?}", plan.status);
        for i in 0..N {
            // Piecewise-constant accelerations.
            if i % block != 0 {
                assert_eq!(plan.acc[i], plan.acc[i - 1]);
            }
            // The affine torque estimate (12) and the velocity hold at every step, not only at
            // the block ends.
            for j in 0..3 {
                assert!(
                    plan.torque[i][j].abs() <= c.tau_max[j] * (1.0 + 1e-6),
                    "τ {i} {j}"
                );
                assert!(plan.qd[i + 1][j].abs() <= c.v_max[j] + 1e-6);
            }
        }
        let (jf, jb) = (
            full_cost(&full, &c, &full_cfg),
            full_cost(&plan, &c, &full_cfg),
        );
        println!(
            "block {block}: cost {jb:.4e} vs {jf:.4e} unblocked ({:+.2} %); {} iterations, {:.0} µs vs {:.0} µs",
            100.0 * (jb / jf - 1.0),
            plan.iterations,
            plan.solve_time * 1e6,
            full.solve_time * 1e6
        );
        // The blocked plan is feasible for the full problem, so it cannot be cheaper (up to the
        // solver tolerance), and with 3-step blocks it is close.
        assert!(jb >= jf * (1.0 - 1e-6));
        if block == 3 {
            assert!(jb <= jf * 1.05, "{jb} vs {jf}");
        }
    }
    assert!(QpPlanner::<3>::new(QpConfig {
        block: 4,
        ..QpConfig::default()
    })
    .is_err());
}

#[test]
fn soft_torque_limits_give_the_least_violating_plan_and_the_hard_one_when_it_exists() {
    // Infeasible with hard limits: J2 must carry 150 N·m of gravity with 100 N·m, and falling
    // instead would break its 0.05 rad/s velocity limit within the period.
    let mut c = case(1.0);
    c.qd0 = V3::zeros();
    c.v_max = [0.05; 3];
    c.tau_max = [480.0, 100.0, 240.0];
    let hard = QpConfig::default();
    let plan = QpPlanner::<3>::new(hard)
        .unwrap()
        .solve(&c.data())
        .unwrap()
        .clone();
    assert!(
        !plan.is_solved(),
        "hard limits cannot all hold: {:?}",
        plan.status
    );
    let soft = QpConfig {
        slack_penalty: 1e3,
        ..QpConfig::default()
    };
    let plan = QpPlanner::<3>::new(soft)
        .unwrap()
        .solve(&c.data())
        .unwrap()
        .clone();
    assert!(plan.is_solved(), "{:?}", plan.status);
    for i in 0..N {
        for j in 0..3 {
            assert!(
                plan.qd[i + 1][j].abs() <= c.v_max[j] + 1e-6,
                "velocity stays hard"
            );
        }
    }
    // The least violation: gravity 150 on a 100 limit, minus what J2 may fall within its
    // velocity limit (M₂₂ ≈ 15 kg·m² decelerating from 0 to −0.05 rad/s).
    println!(
        "soft limits: torque excess {:.3} of the limit",
        plan.torque_excess
    );
    assert!(
        plan.torque_excess > 0.1 && plan.torque_excess < 0.5,
        "{}",
        plan.torque_excess
    );
    // Feasible case: the soft plan uses no slack and is optimal for the hard problem (the
    // penalty is exact). With ε ≈ 0 the optimal accelerations are not unique (the cost is flat
    // along some directions once the torque rows bind), so compare the cost, not q̈.
    let c = case(0.5);
    let h = QpPlanner::<3>::new(hard)
        .unwrap()
        .solve(&c.data())
        .unwrap()
        .clone();
    let s = QpPlanner::<3>::new(soft)
        .unwrap()
        .solve(&c.data())
        .unwrap()
        .clone();
    let (jh, js) = (full_cost(&h, &c, &hard), full_cost(&s, &c, &hard));
    println!(
        "feasible case: cost soft {js:.6e} vs hard {jh:.6e}; excess {:e}",
        s.torque_excess
    );
    assert!(s.torque_excess < 1e-6);
    assert!((js - jh).abs() <= 1e-6 * jh, "{js} vs {jh}");
    assert!(QpConfig {
        slack_penalty: -1.0,
        ..QpConfig::default()
    }
    .validate()
    .is_err());
}

/// With the target's accelerations given (`qdd_tgt`), the regularisation pulls toward them: a
/// feasible target trajectory starting at the current state is followed exactly even with a
/// large ε, where the plain `ε ‖q̈‖²` makes the plan lag it.
#[test]
fn regularising_toward_the_target_acceleration_follows_a_feasible_target_exactly() {
    let dt = T;
    let q0 = V3::new(0.3, -0.2, 0.5);
    let qd0 = V3::new(0.4, 0.1, -0.2);
    // Target: a double integrator from (q0, qd0) with a smoothly varying acceleration.
    let acc = |i: usize| V3::new(3.0 + 0.1 * i as f64, -2.0, 1.5 * (0.1 * i as f64).cos());
    let (mut q, mut qd) = (q0, qd0);
    let (mut q_tgt, mut qd_tgt, mut qdd_tgt) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..N {
        let a = acc(i);
        qdd_tgt.push(a);
        q += qd * dt + a * (0.5 * dt * dt);
        qd += a * dt;
        q_tgt.push(q);
        qd_tgt.push(qd);
    }
    let cfg = QpConfig {
        regularization: 1e-5,
        ..QpConfig::default()
    };
    let data = |with: bool| QpData {
        dt,
        q0,
        qd0,
        q_tgt: &q_tgt,
        qd_tgt: &qd_tgt,
        qdd_tgt: with.then_some(&qdd_tgt[..]),
        qdd_prev: None,
        per_step: None,
        mass: Matrix3::identity() * 10.0,
        coriolis: Matrix3::zeros(),
        gravity: V3::zeros(),
        v_max: [10.0; 3],
        tau_max: [1e3; 3],
        q_lower: [f64::NEG_INFINITY; 3],
        q_upper: [f64::INFINITY; 3],
        soft: &[],
    };
    let mut p = QpPlanner::<3>::new(cfg).unwrap();
    let exact = p.solve(&data(true)).unwrap().clone();
    assert!(exact.is_solved());
    let mut worst: f64 = 0.0;
    for i in 0..N {
        worst = worst.max((exact.acc[i] - qdd_tgt[i]).amax());
        assert!((exact.q[i + 1] - q_tgt[i]).amax() < 1e-9);
    }
    assert!(worst < 1e-4, "largest acceleration error {worst} rad/s²");
    let lagging = p.solve(&data(false)).unwrap().clone();
    let lag = (lagging.q[N] - q_tgt[N - 1]).amax();
    assert!(
        lag > 1e-6,
        "ε ‖q̈‖² shrinks the accelerations: final error {lag}"
    );
    // A wrong length is refused.
    let short = &qdd_tgt[..N - 1];
    let mut d = data(true);
    d.qdd_tgt = Some(short);
    assert!(p.solve(&d).is_err());
}

/// Re-linearisation: a fast J2/J3 move of the M-16iB-like arm where gravity and inertia change
/// along the horizon. With `M, C, G` frozen at the start, the plan keeps the frozen torque
/// estimate within the limits but the model evaluated step by step exceeds them; one
/// re-linearisation pass brings the step-by-step torques within the limits (to the solver's
/// tolerance). Checked independently here by RNEA along the returned plan.
#[test]
fn relinearised_plan_respects_the_limits_along_its_own_trajectory() {
    use kvs_core::dynamics::{coriolis_matrix, crba, gravity, rnea_rigid};
    use kvs_core::optimal::{
        plan_bounds, plan_matrix, plan_vector, OptimalConfig, PlanModel, PlanRequest, PlanSolver,
        PlanVector, MAX_HORIZON, MAX_PLANNED,
    };
    use kvs_core::reduced::freeze_tail;
    use kvs_core::{presets, Data, Model};

    let full = presets::m16ib();
    let m3: Model<3> = freeze_tail::<6, 3>(&full, &[0.0, -0.8, 0.0]).unwrap();
    let mut d = Data::new(&m3);
    let q0 = V3::new(0.0, -0.3, 0.2);
    let qd0 = V3::new(0.0, 1.2, -1.5);
    let limits = m3.link_torque_limits();
    let mut req = PlanRequest {
        id: 1,
        t0: 0.0,
        dt: T,
        n: N,
        joints: 3,
        track_acceleration: false,
        relinearize: 0,
        model: PlanModel::Arm(m3),
        friction: false,
        q0: plan_vector(q0.as_slice()),
        qd0: plan_vector(qd0.as_slice()),
        qdd0: PlanVector::zeros(),
        // Far away: the plan accelerates as hard as the limits allow.
        q_tgt: [plan_vector(&[0.4, 0.6, -0.8]); MAX_HORIZON],
        qd_tgt: [PlanVector::zeros(); MAX_HORIZON],
        mass: plan_matrix(crba(&m3, &mut d, &q0)),
        coriolis: plan_matrix(coriolis_matrix(&m3, &mut d, &q0, &qd0)),
        gravity: plan_vector(gravity(&m3, &mut d, &q0).as_slice()),
        v_max: plan_bounds(&[3.0; 3], 0.0),
        tau_max: plan_bounds(&[limits[0] * 0.9, limits[1] * 0.9, limits[2] * 0.9], 0.0),
        q_lower: [f64::NEG_INFINITY; MAX_PLANNED],
        q_upper: [f64::INFINITY; MAX_PLANNED],
        view: kvs_core::optimal::NO_SOFT_ROWS,
        view_count: 0,
        approach: kvs_core::optimal::NO_SOFT_ROWS,
        approach_count: 0,
    };
    let cfg = OptimalConfig::default();
    let check = |reply: &kvs_core::optimal::PlanReply, d: &mut Data<3>| {
        let mut peak = 0.0f64;
        for i in 0..N {
            let cut = |v: &PlanVector| V3::new(v[0], v[1], v[2]);
            let (q, qd, a) = (cut(&reply.q[i]), cut(&reply.qd[i]), cut(&reply.acc[i]));
            let tau = *rnea_rigid(&m3, d, &q, &qd, &a);
            for j in 0..3 {
                peak = peak.max(tau[j].abs() / req.tau_max[j]);
            }
        }
        peak
    };
    let mut solver = PlanSolver::new(&cfg, 3).unwrap();
    let frozen = solver.solve(&req).unwrap();
    assert!(frozen.solved);
    let frozen_peak = check(&frozen, &mut d);
    assert!((frozen_peak - frozen.model_torque_ratio).abs() < 1e-9);
    req.relinearize = 1;
    let relin = solver.solve(&req).unwrap();
    assert!(relin.solved);
    let relin_peak = check(&relin, &mut d);
    println!(
        "peak |tau|/limit along the plan: frozen QP {:.4} (model {frozen_peak:.4}), \
         re-linearised QP {:.4} (model {relin_peak:.4}); iterations {} and {}",
        frozen.peak_torque_ratio, relin.peak_torque_ratio, frozen.iterations, relin.iterations
    );
    assert!(frozen.peak_torque_ratio <= 1.0 + 1e-6);
    assert!(
        frozen_peak > 1.01,
        "freezing must matter in this case: {frozen_peak}"
    );
    assert!(relin_peak < 1.0 + 2e-3, "{relin_peak}");
    // A terminal position bound on J1 (the joint limit less a margin, as the law sets it)
    // halfway to where the plan ended from rest: the plan ends on it, within the other limits.
    let bound = 0.5 * frozen.q[N][0];
    assert!(frozen.q[N][0] > 1e-3, "{}", frozen.q[N][0]);
    let mut bounded = req;
    bounded.relinearize = 0;
    bounded.q_upper[0] = bound;
    let r = PlanSolver::new(&cfg, 3).unwrap().solve(&bounded).unwrap();
    println!(
        "J1 ends at {:.5} rad without the bound, {:.8} with it ({bound:.8})",
        frozen.q[N][0], r.q[N][0]
    );
    assert!(r.solved && r.peak_torque_ratio <= 1.0 + 1e-6);
    assert!((r.q[N][0] - bound).abs() < 1e-9, "{}", r.q[N][0]);
    // A soft J1 row at the end, as the view rows are (the plan must stay half short of where it
    // ended, as the bound above), is kept exactly, with no excess; more rows than a request carries, or a row beyond the horizon's
    // blocks, are data errors, not panics.
    let mut viewed = bounded;
    viewed.q_upper[0] = f64::INFINITY;
    let blocks = N / cfg.qp.block;
    viewed.view[0] = kvs_core::qp::SoftRow {
        end: blocks,
        g: plan_bounds(&[1.0], 0.0),
        h: bound,
        penalty: 1e6,
    };
    viewed.view_count = 1;
    let v = PlanSolver::new(&cfg, 3).unwrap().solve(&viewed).unwrap();
    assert!(
        v.solved && (v.q[N][0] - viewed.view[0].h).abs() < 1e-9,
        "{}",
        v.q[N][0]
    );
    assert!(v.view_excess < 1e-9, "{}", v.view_excess);
    let mut over = viewed;
    over.view_count = kvs_core::optimal::MAX_SOFT_ROWS + 1;
    assert!(PlanSolver::new(&cfg, 3).unwrap().solve(&over).is_err());
    let mut beyond = viewed;
    beyond.approach[0] = kvs_core::qp::SoftRow {
        end: N + 1,
        ..viewed.view[0]
    };
    beyond.approach_count = 1;
    assert!(PlanSolver::new(&cfg, 3).unwrap().solve(&beyond).is_err());
    let mut nan = viewed;
    nan.view[0].h = f64::NAN;
    assert!(PlanSolver::new(&cfg, 3).unwrap().solve(&nan).is_err());
    // Re-linearising without a model is refused.
    req.model = PlanModel::None;
    assert!(solver.solve(&req).is_err());
    // Horizons up to MAX_HORIZON plan (the same far target, re-linearised); one step more is
    // a configuration error naming the limit, and a request longer than it a data error.
    req.model = PlanModel::Arm(m3);
    for (n, block) in [(99, 1), (100, 1), (MAX_HORIZON, 1), (99, 11)] {
        let mut cfg = OptimalConfig::default();
        cfg.qp.horizon = n;
        cfg.qp.block = block;
        req.n = n;
        let reply = PlanSolver::new(&cfg, 3).unwrap().solve(&req).unwrap();
        assert!(
            reply.solved && reply.peak_torque_ratio <= 1.0 + 1e-6,
            "N = {n}"
        );
        println!(
            "N = {n}, block {block}: model torque ratio {:.4}",
            reply.model_torque_ratio
        );
    }
    let mut cfg = OptimalConfig::default();
    cfg.qp.horizon = MAX_HORIZON + 1;
    cfg.qp.block = 1;
    let err = PlanSolver::new(&cfg, 3).err().expect("refused").to_string();
    assert!(err.contains("MAX_HORIZON (128)"), "{err}");
    req.n = MAX_HORIZON + 1;
    let err = solver.solve(&req).unwrap_err().to_string();
    assert!(err.contains("MAX_HORIZON"), "{err}");
}

/// The optimal law's settings that bound the plans are checked, and the error names the field.
#[test]
fn bad_optimal_config_names_the_field() {
    use kvs_core::optimal::OptimalConfig;
    let base = OptimalConfig::default();
    assert!(base.validate().is_ok());
    let cases: [(OptimalConfig, &str); 6] = [
        (
            OptimalConfig {
                track_ramp: -0.1,
                ..base
            },
            "optimal.track_ramp",
        ),
        (
            OptimalConfig {
                track_ramp: f64::NAN,
                ..base
            },
            "optimal.track_ramp",
        ),
        (
            OptimalConfig {
                track_ramp_start: 0.0,
                ..base
            },
            "optimal.track_ramp_start",
        ),
        (
            OptimalConfig {
                track_ramp_start: 1.5,
                ..base
            },
            "optimal.track_ramp_start",
        ),
        (
            OptimalConfig {
                settle_std: -1.0,
                ..base
            },
            "optimal.settle_std",
        ),
        (
            OptimalConfig {
                torque_rate: f64::INFINITY,
                ..base
            },
            "optimal.torque_rate",
        ),
    ];
    for (cfg, name) in cases {
        let e = cfg.validate();
        assert!(
            matches!(e, Err(QpError::Config(kvs_core::FieldError { field, .. })) if field == name),
            "{name}: {e:?}"
        );
    }
}
