//! The planner's paths (`QpPath`) against Clarabel alone and against its own dense export.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use kvs_core::qp::{QpConfig, QpData, QpPath, QpPlanner};

mod common;
mod qp_case;
use qp_case::{acc_diff, case, N, T, V3};

/// Seeded random periods, from far inside the limits to far outside them, with and without move
/// blocking, the sliding gain and target accelerations: the planner with its unconstrained path and its polish
/// gives Clarabel's plan (Clarabel at the tight tolerance on every period) to the interior-point
/// tolerance, never a plan that breaks a bound, and every path is exercised.
#[test]
fn unconstrained_path_gives_clarabels_plan_on_random_periods() {
    let mut rng = common::Rng(0x2545_f491_4f6c_dd1d);
    let (mut fast, mut polished, mut total) = (0, 0, 0);
    // Move blocking, and the sliding gain's cross term (`QpConfig::sliding_gain`).
    for (block, sliding_gain) in [(1usize, 0.0), (3, 0.0), (11, 0.0), (3, 6.0), (11, 6.0)] {
        let cfg = QpConfig {
            block,
            sliding_gain,
            ..QpConfig::default()
        };
        let mut with = QpPlanner::<3>::new(cfg).unwrap();
        let mut without = QpPlanner::<3>::new(QpConfig {
            unconstrained_path: false,
            active_set_tolerance: 0.0,
            ..cfg
        })
        .unwrap();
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
            let data = QpData {
                qdd_tgt: Some(&qdd),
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
            assert_eq!(b.path, QpPath::InteriorPoint);
            let (d, scale) = acc_diff(&a.acc, &b.acc, 1.0);
            assert!(
                d < 1e-4 * scale,
                "block {block}, Λ {sliding_gain}, limits ×{limits:.2}, {:?}: {d} of {scale}",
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
            }
        }
    }
    println!("{total} periods: {fast} on the unconstrained path, {polished} polished");
    assert!(
        fast > total / 5 && fast < total * 4 / 5,
        "{fast} of {total}"
    );
    assert!(
        polished > (total - fast) / 2,
        "{polished} of {}",
        total - fast
    );
}

/// The dense condensed export is the planner's problem: Clarabel on it (dense Hessian, no
/// states, the rows two-sided) finds the planner's plan, polished or not, and the plan meets
/// its rows.
#[test]
fn dense_export_is_the_planners_problem() {
    for (block, limits) in [(1, 0.5), (3, 0.5), (11, 0.6), (1, 1e3)] {
        let cfg = QpConfig {
            block,
            ..QpConfig::default()
        };
        let c = case(limits);
        let mut planner = QpPlanner::<3>::new(cfg).unwrap();
        let dense = planner.dense_problem(&c.data()).unwrap();
        let plan = planner.solve(&c.data()).unwrap().clone();
        let n = dense.vars;
        let rows = dense.lower.len();
        assert_eq!(n, 3 * N / block);
        assert_eq!(rows, 3 * N / block * if block > 1 { 3 } else { 2 });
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
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .build()
            .unwrap();
        let cones = [SupportedConeT::NonnegativeConeT(2 * rows)];
        let mut solver = DefaultSolver::new(&p, &dense.f, &a, &b, &cones, settings).unwrap();
        solver.solve();
        let x = &solver.solution.x;
        let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let d = x
            .iter()
            .zip(&u)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "block {block}, limits ×{limits}: {:?}, max |Δu| {d:.2e} of {scale:.1}",
            plan.path
        );
        assert!(d < 1e-5 * scale, "block {block}: {d} of {scale}");
    }
}
