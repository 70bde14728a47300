//! QP solve time per vision period (J1..J3, N = 33), as the constrained-optimal law solves it:
//! one planner built once, 300 consecutive periods of a target swinging in joint space with
//! the torque limits binding in part of them. Prints median and worst solve time, iterations,
//! status counts, and the heap allocations per steady-state solve (counting allocator).
//! Target here: median ≤ 300 µs, worst ≤ 1 ms.
//!
//! ```text
//! cargo bench --bench qp --features qp        # QP_N=99 for another horizon, QP_TOL=1e-8 …
//! QP_ONLY=soft cargo bench --bench qp --features qp   # the soft-row runs alone
//! ```
//!
//! Runs the problem as written (block 1) and with move blocking (blocks of 3 and 11 steps; see
//! `QpConfig::block`), each twice side by side: Clarabel on every period (the planner without
//! its unconstrained path and polish, as it was before them), then the planner as shipped
//! (`QpPath`: the exact unconstrained path, else the warm start, else the coarse screen and the
//! polish, else Clarabel), with the periods that have an active bound reported apart; then the
//! planner as shipped with four soft rows on the positions (`QpData::soft`, binding in most
//! periods: a stress case of the field-of-view and approach rows). Then the
//! optimal law's own requests through `PlanSolver` (the M-16iB-like J1..J3 model, friction
//! included) frozen and with one re-linearisation pass (two
//! solves per period), counting the plans whose torques, evaluated step by step with the
//! model, exceed the limits.
//!
//! ```text
//! ```
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use kvs::core::nalgebra::{Matrix3, SVector};
use kvs::core::qp::{QpConfig, QpData, QpPath, QpPlanner, SoftRow};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

type V3 = SVector<f64, 3>;

fn main() {
    let n: usize = std::env::var("QP_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(33);
    // Move blocking: every block size that divides the horizon among 1, 3, 11 (interleaved
    // runs would not share one planner, so they run one after the other).
    // Each case twice, side by side: Clarabel on every period (the planner without its
    // unconstrained path, as before it had one), then the planner as shipped.
    // QP_ONLY=soft: the soft-row runs alone (for a profiler).
    let only_soft = std::env::var("QP_ONLY").is_ok_and(|v| v == "soft");
    for block in [1, 3, 11]
        .into_iter()
        .filter(|b| n.is_multiple_of(*b) && !only_soft)
    {
        let every = run(n, block, false, false);
        let kvs = run(n, block, true, false);
        println!(
            "qp N={n} block={block}: kvs / Clarabel on every period, all periods: median {:.3}, \
             p90 {:.3}, worst {:.3}",
            kvs[0] / every[0],
            kvs[1] / every[1],
            kvs[2] / every[2]
        );
    }
    // The planner as shipped with soft rows (`QpData::soft`, the field of view's and the
    // approach cone's kind): four per period on the positions, tight on part of the swing.
    for block in [1, 11].into_iter().filter(|b| n.is_multiple_of(*b)) {
        run(n, block, true, true);
    }
    // The optimal law's requests as its solver side sees them (PlanSolver: the M-16iB-like
    // J1..J3 model with the wrist frozen, friction in C and G), frozen and re-linearised.
    for (block, relin) in [(11, 0), (11, 1), (3, 0), (3, 1)] {
        if n.is_multiple_of(block) && !only_soft {
            run_law(n, block, relin);
        }
    }
}

/// 300 periods of the optimal law's own requests: a swinging J1..J3 target on the
/// M-16iB-like reduced model, the state following the plans.
fn run_law(n: usize, block: usize, relinearize: u32) {
    use kvs::core::dynamics::{coriolis_matrix, crba, gravity};
    use kvs::core::optimal::{
        plan_bounds, plan_matrix, plan_vector, OptimalConfig, PlanModel, PlanRequest, PlanSolver,
        PlanVector, MAX_HORIZON,
    };
    use kvs::core::{presets, reduced::freeze_tail, Data, Model};
    let dt = 1e-3;
    let mut cfg = OptimalConfig::default();
    cfg.qp.horizon = n;
    cfg.qp.block = block;
    cfg.relinearize = relinearize;
    let full = presets::m16ib();
    let m3: Model<3> = freeze_tail::<6, 3>(&full, &[0.0, -0.8, 0.0]).unwrap();
    let mut d = Data::new(&m3);
    let limits = m3.link_torque_limits();
    let first = Instant::now();
    let mut solver = match PlanSolver::new(&cfg, 3) {
        Ok(s) => s,
        Err(e) => {
            println!("Optimal law's requests (PlanSolver), N = {n}: {e}");
            return;
        }
    };
    let (mut q, mut qd) = (V3::new(0.0, -0.2, 0.1), V3::zeros());
    let (mut times, mut iters, mut allocs) = (Vec::new(), Vec::new(), Vec::new());
    let (mut first_solve, mut over) = (0.0, 0usize);
    for k in 0..300 {
        let t0 = k as f64 * n as f64 * dt;
        let tgt = |t: f64| {
            (
                V3::new(
                    0.3 * (1.5 * t).sin(),
                    -0.2 + 0.25 * (3.0 * t).sin(),
                    0.1 + 0.2 * (3.0 * t).cos(),
                ),
                V3::new(
                    0.45 * (1.5 * t).cos(),
                    0.75 * (3.0 * t).cos(),
                    -0.6 * (3.0 * t).sin(),
                ),
            )
        };
        let mass = *crba(&m3, &mut d, &q);
        let mut cor = *coriolis_matrix(&m3, &mut d, &q, &qd);
        let mut grav = *gravity(&m3, &mut d, &q);
        for j in 0..3 {
            let dr = m3.joint(j).drive;
            cor[(j, j)] += dr.viscous;
            grav[j] += dr.friction(qd[j]) - dr.viscous * qd[j];
        }
        let mut req = PlanRequest {
            id: k,
            t0,
            dt,
            n,
            joints: 3,
            track_acceleration: true,
            relinearize,
            model: PlanModel::Arm(m3),
            friction: true,
            q0: plan_vector(q.as_slice()),
            qd0: plan_vector(qd.as_slice()),
            qdd0: PlanVector::zeros(),
            q_tgt: [PlanVector::zeros(); MAX_HORIZON],
            qd_tgt: [PlanVector::zeros(); MAX_HORIZON],
            // (n ≤ MAX_HORIZON: PlanSolver::new checked it.)
            mass: plan_matrix(&mass),
            coriolis: plan_matrix(&cor),
            gravity: plan_vector(grav.as_slice()),
            v_max: plan_bounds(&[2.5; 3], 0.0),
            tau_max: plan_bounds(&[limits[0] * 0.95, limits[1] * 0.95, limits[2] * 0.95], 0.0),
            q_lower: [f64::NEG_INFINITY; kvs::core::optimal::MAX_PLANNED],
            q_upper: [f64::INFINITY; kvs::core::optimal::MAX_PLANNED],
            view: kvs::core::optimal::NO_SOFT_ROWS,
            view_count: 0,
            approach: kvs::core::optimal::NO_SOFT_ROWS,
            approach_count: 0,
        };
        for i in 1..=n {
            let (a, b) = tgt(t0 + i as f64 * dt);
            req.q_tgt[i - 1] = plan_vector(a.as_slice());
            req.qd_tgt[i - 1] = plan_vector(b.as_slice());
        }
        let a0 = ALLOCS.load(Ordering::Relaxed);
        let start = Instant::now();
        let reply = solver.solve(&req).expect("solve");
        let el = start.elapsed().as_secs_f64();
        let a1 = ALLOCS.load(Ordering::Relaxed);
        if k == 0 {
            first_solve = first.elapsed().as_secs_f64();
        } else {
            times.push(el);
            iters.push(reply.iterations);
            allocs.push(a1 - a0);
        }
        over += usize::from(reply.model_torque_ratio > 1.001);
        q = reply.q[n].fixed_rows::<3>(0).into_owned();
        qd = reply.qd[n].fixed_rows::<3>(0).into_owned();
    }
    times.sort_by(f64::total_cmp);
    iters.sort();
    allocs.sort();
    let m = times.len();
    println!(
        "Optimal law's requests (PlanSolver), N = {n}, blocks of {block}, {relinearize} re-linearisation pass(es), {m} periods:"
    );
    println!("  first solve {:.0} µs; solve time median {:.0} µs, p90 {:.0} µs, worst {:.0} µs; iterations median {}, worst {}",
        first_solve * 1e6, times[m / 2] * 1e6, times[m * 9 / 10] * 1e6, times[m - 1] * 1e6, iters[m / 2], iters[m - 1]);
    println!(
        "  plans whose step-by-step model torque exceeds the limit by > 0.1 %: {over} of 300; heap allocations per solve: median {}, worst {}",
        allocs[m / 2],
        allocs[m - 1]
    );
}

/// One planner over 300 periods; prints its figures and returns the median, p90 and worst
/// solve time (s) of the steady-state periods.
fn run(n: usize, block: usize, unconstrained_path: bool, soft: bool) -> [f64; 3] {
    let dt = 1e-3;
    let first = Instant::now();
    let tolerance = std::env::var("QP_TOL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(QpConfig::default().tolerance);
    let active_set_tolerance = if unconstrained_path {
        std::env::var("QP_ACTIVE_TOL")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(QpConfig::default().active_set_tolerance)
    } else {
        0.0
    };
    let mut planner = QpPlanner::<3>::new(QpConfig {
        horizon: n,
        block,
        tolerance,
        unconstrained_path,
        active_set_tolerance,
        ..QpConfig::default()
    })
    .unwrap();
    let mut first_solve = 0.0;
    let mut times = Vec::new();
    let mut iters = Vec::new();
    let mut status: BTreeMap<String, usize> = BTreeMap::new();
    let mut allocs = Vec::new();
    let (mut clarabel_times, mut clarabel_iters, mut polished) = (Vec::new(), Vec::new(), 0);
    let mut warm = 0;
    // Periods whose plan breaks a soft row (at its penalty's price).
    let mut broken = 0;
    let (mut q, mut qd) = (V3::new(0.3, 0.5, -0.4), V3::zeros());
    let mass = Matrix3::new(20.0, 2.0, 1.0, 2.0, 15.0, 3.0, 1.0, 3.0, 8.0);
    let cor = Matrix3::new(0.5, -0.2, 0.1, 0.3, 0.4, -0.1, 0.0, 0.2, 0.3);
    for k in 0..300 {
        let t0 = k as f64 * n as f64 * dt;
        // Target: a 0.2 rad, 3 rad/s swing on J1, a slower one on J2, an offset step at k = 100.
        let tgt = |t: f64| {
            let off = if k >= 100 { 0.15 } else { 0.0 };
            (
                V3::new(
                    0.3 + 0.2 * (3.0 * t).sin() + off,
                    0.5 + 0.05 * (1.5 * t).cos(),
                    -0.4,
                ),
                V3::new(0.6 * (3.0 * t).cos(), -0.075 * (1.5 * t).sin(), 0.0),
            )
        };
        let q_tgt: Vec<V3> = (1..=n).map(|i| tgt(t0 + i as f64 * dt).0).collect();
        let qd_tgt: Vec<V3> = (1..=n).map(|i| tgt(t0 + i as f64 * dt).1).collect();
        // J1 + 0.3 J2 at most 0.62 rad and J2 − J3 at least 0.85 rad at the last two block
        // ends: the first binds near the swing's peaks, the second where J2 dips.
        let blocks = n / block;
        let rows = [
            SoftRow {
                end: blocks,
                g: [1.0, 0.3, 0.0],
                h: 0.62,
                penalty: 1e3,
            },
            SoftRow {
                end: blocks.max(2) - 1,
                g: [1.0, 0.3, 0.0],
                h: 0.62,
                penalty: 1e3,
            },
            SoftRow {
                end: blocks,
                g: [0.0, -1.0, 1.0],
                h: -0.85,
                penalty: 1e3,
            },
            SoftRow {
                end: blocks.max(2) - 1,
                g: [0.0, -1.0, 1.0],
                h: -0.85,
                penalty: 1e3,
            },
        ];
        let data = QpData {
            dt,
            q0: q,
            qd0: qd,
            q_tgt: &q_tgt,
            qd_tgt: &qd_tgt,
            qdd_tgt: None,
            qdd_prev: None,
            per_step: None,
            mass,
            coriolis: cor,
            gravity: V3::new(0.0, 150.0, 60.0),
            v_max: [2.5; 3],
            tau_max: [240.0, 320.0, 120.0],
            q_lower: [f64::NEG_INFINITY; 3],
            q_upper: [f64::INFINITY; 3],
            soft: if soft { &rows } else { &[] },
        };
        let a0 = ALLOCS.load(Ordering::Relaxed);
        let start = Instant::now();
        let plan = planner.solve(&data).expect("solve");
        let el = start.elapsed().as_secs_f64();
        let a1 = ALLOCS.load(Ordering::Relaxed);
        if k == 0 {
            first_solve = first.elapsed().as_secs_f64();
        }
        if k > 0 {
            times.push(el);
            iters.push(plan.iterations);
            allocs.push(a1 - a0);
            if plan.path != QpPath::Unconstrained {
                clarabel_times.push(el);
                clarabel_iters.push(plan.iterations);
            }
            polished += usize::from(plan.path == QpPath::Polished);
            warm += usize::from(plan.path == QpPath::WarmStart);
            broken += usize::from(plan.soft_excess > 1e-9);
        }
        *status.entry(format!("{:?}", plan.status)).or_default() += 1;
        // The robot follows the plan exactly.
        q = plan.q[n];
        qd = plan.qd[n];
    }
    times.sort_by(f64::total_cmp);
    clarabel_times.sort_by(f64::total_cmp);
    clarabel_iters.sort();
    iters.sort();
    allocs.sort();
    let m = times.len();
    let blocks = n / block;
    let how = match (unconstrained_path, soft) {
        (true, true) => "as shipped, with 4 soft rows",
        (true, false) => "unconstrained path, then Clarabel",
        _ => "Clarabel on every period",
    };
    println!(
        "QP per vision period ({how}), J1..J3, N = {n}, move blocking {block} ({} variables, {} equalities, {} inequalities), {m} steady-state solves:",
        9 * blocks,
        6 * blocks,
        // Velocity and torque rows per block, and the terminal position rows.
        6 * blocks + if block > 1 { 12 } else { 6 } * blocks + 6
    );
    println!(
        "  first solve (planner built, solver set up): {:.0} µs",
        first_solve * 1e6
    );
    println!(
        "  solve time median {:.0} µs, p90 {:.0} µs, worst {:.0} µs",
        times[m / 2] * 1e6,
        times[m * 9 / 10] * 1e6,
        times[m - 1] * 1e6
    );
    println!(
        "  iterations median {}, worst {}; status {:?}",
        iters[m / 2],
        iters[m - 1],
        status
    );
    let c = clarabel_times.len();
    if c > 0 {
        println!(
            "  periods with an active bound: {c} of {m}, {warm} warm-started (no Clarabel call), \
             {polished} polished after Clarabel: median {:.0} µs, p90 {:.0} µs, worst {:.0} µs; iterations median {}, worst {}",
            clarabel_times[c / 2] * 1e6,
            clarabel_times[c * 9 / 10] * 1e6,
            clarabel_times[c - 1] * 1e6,
            clarabel_iters[c / 2],
            clarabel_iters[c - 1]
        );
    }
    if soft {
        println!("  periods whose plan breaks a soft row (at its price): {broken} of {m}");
    }
    println!(
        "  heap allocations per solve: median {}, worst {} (Clarabel's own work vectors)",
        allocs[m / 2],
        allocs[m - 1]
    );
    [times[m / 2], times[m * 9 / 10], times[m - 1]]
}
