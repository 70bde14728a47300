//! The QP's soft rows (`QpData::soft`, an exact penalty solved as bounded multipliers by the
//! dual active-set method) against Clarabel on the dense export with an explicit slack per
//! soft row.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use kvs_core::qp::{DenseQp, QpConfig, QpData, QpPath, QpPlanner, SoftRow};

mod common;
mod qp_case;
use qp_case::{case, N, T, V3};

/// The penalised objective of the dense problem at `u` (`½uᵀHu + fᵀu + Σ w max(0, a u − b)`).
fn objective(dense: &DenseQp, u: &[f64]) -> f64 {
    let n = dense.vars;
    let mut o = 0.0;
    for r in 0..n {
        o += dense.f[r] * u[r];
        for c in 0..n {
            o += 0.5 * u[r] * dense.h[r * n + c] * u[c];
        }
    }
    for (r, (b, w)) in dense.soft_upper.iter().zip(&dense.soft_weight).enumerate() {
        let v: f64 = (0..n).map(|c| dense.soft_a[r * n + c] * u[c]).sum();
        o += w * (v - b).max(0.0);
    }
    o
}

/// Clarabel on the dense export, each soft row with its own slack `s ≥ 0` at cost `w s`.
fn clarabel_with_slacks(dense: &DenseQp) -> (Vec<f64>, clarabel::solver::SolverStatus) {
    let (n, rows, soft) = (dense.vars, dense.lower.len(), dense.soft_upper.len());
    let vars = n + soft;
    let p = CscMatrix::from(
        &(0..vars)
            .map(|r| {
                (0..vars)
                    .map(|c| {
                        if r < n && c < n && c >= r {
                            dense.h[r * n + c]
                        } else {
                            0.0
                        }
                    })
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>(),
    );
    let q: Vec<f64> = dense
        .f
        .iter()
        .copied()
        .chain(dense.soft_weight.iter().copied())
        .collect();
    // Rows: A u ≤ upper, −A u ≤ −lower, a_s u − s ≤ b_s, −s ≤ 0.
    let mut a = Vec::new();
    let mut b = Vec::new();
    for r in 0..2 * rows {
        let (row, sign) = (r % rows, if r < rows { 1.0 } else { -1.0 });
        let mut v = vec![0.0; vars];
        for c in 0..n {
            v[c] = sign * dense.a[row * n + c];
        }
        a.push(v);
        b.push(if r < rows {
            dense.upper[row]
        } else {
            -dense.lower[row]
        });
    }
    for s in 0..soft {
        let mut v = vec![0.0; vars];
        v[..n].copy_from_slice(&dense.soft_a[s * n..(s + 1) * n]);
        v[n + s] = -1.0;
        a.push(v);
        b.push(dense.soft_upper[s]);
        let mut v = vec![0.0; vars];
        v[n + s] = -1.0;
        a.push(v);
        b.push(0.0);
    }
    let a = CscMatrix::from(&a);
    let settings = qp_case::tight_settings();
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    (solver.solution.x[..n].to_vec(), solver.solution.status)
}

/// Seeded random periods with soft rows on the positions at random block ends, some of them
/// tighter than the unconstrained plan, with penalties from far below to far above the
/// multipliers the rows would need held: the planner's plan is the penalised problem's
/// optimum (Clarabel's with explicit slacks, to its tolerance, and never costlier), the
/// reported excess is the plan's, and both outcomes occur — rows kept where the penalty is
/// high enough, rows broken at a price where it is not.
#[test]
fn soft_rows_are_an_exact_penalty() {
    let mut rng = common::Rng(0x5eed_50f7_0000_0001);
    let (mut kept, mut broken, mut exact, mut total) = (0, 0, 0, 0);
    for block in [1usize, 3, 11] {
        let cfg = QpConfig {
            block,
            ..QpConfig::default()
        };
        let blocks = N / block;
        for _ in 0..30 {
            let mut r = |a: f64, b: f64| rng.uniform(a, b);
            let limits = 10f64.powf(r(-0.3, 1.0));
            let mut c = case(limits);
            c.q0 = V3::new(r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0));
            c.qd0 = V3::new(r(-0.5, 0.5), r(-0.5, 0.5), r(-0.5, 0.5));
            let off = V3::new(r(-0.05, 0.05), r(-0.05, 0.05), r(-0.05, 0.05));
            c.q_tgt = (1..=N)
                .map(|i| c.q0 + off * (i as f64 / N as f64))
                .collect();
            c.qd_tgt = vec![off / (N as f64 * T); N];
            // The soft rows: bounds placed around the unconstrained plan's positions.
            let mut free = QpPlanner::<3>::new(cfg).unwrap();
            let plan0 = free.solve(&c.data()).unwrap().clone();
            let soft: Vec<SoftRow<3>> = (0..1 + (r(0.0, 1.0) * 6.0) as usize)
                .map(|_| {
                    let end = 1 + ((r(0.0, 1.0) * blocks as f64) as usize).min(blocks - 1);
                    let g = [r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0)];
                    let q = plan0.q[end * block];
                    let at = (0..3).map(|j| g[j] * q[j]).sum::<f64>();
                    SoftRow {
                        end,
                        g,
                        h: at - r(-0.002, 0.01),
                        penalty: 10f64.powf(r(-1.0, 5.0)),
                    }
                })
                .collect();
            let data = QpData {
                soft: &soft,
                ..c.data()
            };
            let mut planner = QpPlanner::<3>::new(cfg).unwrap();
            let dense = planner.dense_problem(&data).unwrap();
            let plan = planner.solve(&data).unwrap().clone();
            assert!(plan.is_solved(), "{:?}", plan.status);
            total += 1;
            let u: Vec<f64> = (0..blocks)
                .flat_map(|k| (0..3).map(move |j| (k, j)))
                .map(|(k, j)| plan.acc[k * block][j])
                .collect();
            // The reported excess is the plan's own.
            let excess = soft
                .iter()
                .map(|s| {
                    let q = plan.q[s.end * block];
                    (0..3).map(|j| s.g[j] * q[j]).sum::<f64>() - s.h
                })
                .fold(0.0f64, f64::max);
            assert!(
                (excess - plan.soft_excess).abs() < 1e-12,
                "{excess} vs {}",
                plan.soft_excess
            );
            if !matches!(plan.path, QpPath::Unconstrained | QpPath::WarmStart) {
                // The fallback (Clarabel, then the polish) ignores the soft rows
                // (documented): nothing to compare.
                continue;
            }
            exact += 1;
            if excess > 1e-9 {
                broken += 1;
            } else {
                kept += 1;
            }
            let (x, status) = clarabel_with_slacks(&dense);
            let (mine, theirs) = (objective(&dense, &u), objective(&dense, &x));
            assert!(
                mine <= theirs + 1e-9 * theirs.abs().max(1e-12),
                "block {block} {:?} ({status:?}): objective {mine:.12e} vs Clarabel's {theirs:.12e}",
                plan.path
            );
            let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let d = x
                .iter()
                .zip(&u)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                d < 1e-4 * scale || mine <= theirs,
                "block {block}: plans differ by {d} of {scale}"
            );
        }
    }
    println!(
        "{total} periods: {exact} solved exactly with the soft rows ({kept} keep them all, \
         {broken} break one at its price)"
    );
    assert!(exact * 10 >= total * 9, "{exact} of {total}");
    assert!(kept >= 10 && broken >= 10, "{kept} kept, {broken} broken");
}

/// A soft row that no plan can keep (the joint would have to jump) is broken by the least the
/// penalty allows, and the period still has a plan; the same row with a penalty far above
/// its multiplier is then broken only as far as the hard limits force.
#[test]
fn an_unkeepable_soft_row_still_leaves_a_plan() {
    let c = case(1.0);
    // J1 at block end 1 (the first step) 0.1 rad beyond where it starts: out of reach.
    let soft = [SoftRow {
        end: 1,
        g: [-1.0, 0.0, 0.0],
        h: -(c.q0[0] + 0.1),
        penalty: 1e6,
    }];
    let data = QpData {
        soft: &soft,
        ..c.data()
    };
    let mut planner = QpPlanner::<3>::new(QpConfig::default()).unwrap();
    let plan = planner.solve(&data).unwrap().clone();
    assert!(plan.is_solved());
    assert!(plan.soft_excess > 0.09, "{}", plan.soft_excess);
    // The plan pushes J1 forward as hard as the limits let it on the first step.
    let tau = plan.torque[0][0].abs();
    assert!(
        tau > 0.99 * c.tau_max[0] || plan.qd[1][0].abs() > 0.99 * c.v_max[0],
        "{tau}"
    );
}
