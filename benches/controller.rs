//! The 1 kHz budget: one full controller tick (VSDC predict, with a fused measurement every 33
//! ticks, + KVS + DSC + RDC) on the 6-DOF preset, for both laws. Prints the median, p99 and
//! worst case over 100 000 ticks of a tracking run (timed one by one) as a fraction of the 1 ms
//! budget, then the criterion estimate of the plain tick and of the tick with a measurement.
//! Target: median ≤ 5 µs; the pose law for any arm on the 7-DOF Panda (`pose (any arm), 7-DOF`)
//! ≤ 10 µs. With `--features qp`, the optimal law planning all seven of the Panda's joints too:
//! its fused ticks build the period's request (the target's inverse kinematics at every step of
//! the horizon); the requests are solved between ticks, untimed, as a worker thread would.
//!
//! ```text
//! cargo bench --bench controller
//! CTL_ONLY=tailored cargo bench --bench controller -- nomatch   # one law's timed run alone
//! ```

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use kvs::core::controller::{Controller, ControllerConfig, Input, Law, Output, Vision};
use kvs::core::kinematics::{forward_kinematics, frame_pose};
use kvs::core::kvs::{FeatureSet, JacobianConfig};
use kvs::core::nalgebra::{SVector, Vector3};
use kvs::core::presets::{m16ib, panda};
use kvs::core::vsdc::{CameraMount, CameraObservation};
use kvs::core::{Data, FrameId, Model, Transform};

type V6 = SVector<f64, 6>;

struct Rig<const N: usize> {
    model: Model<N>,
    mount: Transform,
    q0: SVector<f64, N>,
}

/// The Panda in its "ready" pose with the hand's camera.
fn panda_rig() -> Rig<7> {
    Rig {
        model: panda(),
        mount: Transform::from_xyz_rpy([0.06, 0.0, -0.10], [0.0, -0.3, 0.0]),
        q0: SVector::from_column_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]),
    }
}

fn rig() -> Rig<6> {
    let flange = *m16ib().tool();
    let model = m16ib()
        .with_tool(flange.compose(&Transform::from_translation(Vector3::new(0.0, 0.0, 0.15))))
        .unwrap();
    Rig {
        model,
        mount: Transform::from_xyz_rpy([0.1, 0.0, -0.15], [0.0, 0.3, 0.0]),
        q0: V6::from_column_slice(&[0.1, 0.3, -0.2, 0.2, -0.9, 0.1]),
    }
}

/// The target swinging ±5 cm about a point near the tool, as the camera sees it.
fn seen<const N: usize>(r: &Rig<N>, q: &SVector<f64, N>, t: f64, seq: u64) -> CameraObservation {
    let mut d = Data::new(&r.model);
    forward_kinematics(&r.model, &mut d, q);
    let cam = frame_pose(&r.model, &d, FrameId::Tool).compose(&r.mount);
    let mut d0 = Data::new(&r.model);
    forward_kinematics(&r.model, &mut d0, &r.q0);
    let tool0 = frame_pose(&r.model, &d0, FrameId::Tool);
    let tgt = Transform::new(
        tool0.rot,
        tool0.trans + Vector3::new(0.02, 0.05 * (3.0 * t).sin(), 0.01 * (6.0 * t).cos()),
    );
    let rel = cam.inverse().compose(&tgt);
    CameraObservation {
        source: 0,
        seq,
        capture_time: t,
        position: rel.trans,
        position_cov: None,
        rotation: Some(rel.rot),
    }
}

fn controller<const N: usize>(r: &Rig<N>, law: Law) -> Controller<N> {
    controller_with(r, law, 0.8)
}

/// [`controller`] with `limits.reference_torque_fraction` set (0: off), to price it side by side.
fn controller_with<const N: usize>(r: &Rig<N>, law: Law, share: f64) -> Controller<N> {
    controller_checks(r, law, share, true)
}

/// `controller_with`, the estimator's small-swing check and rope memory on or off.
fn controller_checks<const N: usize>(
    r: &Rig<N>,
    law: Law,
    share: f64,
    checks: bool,
) -> Controller<N> {
    let mut cfg = ControllerConfig {
        law,
        ..ControllerConfig::default()
    };
    cfg.limits.reference_torque_fraction = share;
    cfg.vsdc.swing_check = checks;
    cfg.vsdc.rope_memory = checks;
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: r.mount,
    };
    Controller::new(&r.model, cam, &cfg).unwrap()
}

/// Runs `ticks` ticks of a kinematic closed loop; returns the per-tick times (ns) and the final
/// state, so the benches can continue from a tracking state.
fn run<const N: usize>(
    r: &Rig<N>,
    ctl: &mut Controller<N>,
    ticks: usize,
    from: usize,
    q: &mut SVector<f64, N>,
) -> Vec<(f64, bool)> {
    run_with(r, ctl, ticks, from, q, |_| {})
}

/// [`run`], calling `after` (untimed) after every tick.
fn run_with<const N: usize>(
    r: &Rig<N>,
    ctl: &mut Controller<N>,
    ticks: usize,
    from: usize,
    q: &mut SVector<f64, N>,
    mut after: impl FnMut(&mut Controller<N>),
) -> Vec<(f64, bool)> {
    let mut out = Output::default();
    let mut times = Vec::with_capacity(ticks);
    let mut pending: Option<CameraObservation> = None;
    for k in from..from + ticks {
        let t = k as f64 * 1e-3;
        // Delivered 33 ms after capture.
        let vision = pending.filter(|o| t - o.capture_time >= 0.033 - 1e-9);
        if vision.is_some() {
            pending = None;
        }
        if k % 33 == 0 {
            pending = Some(seen(r, q, t, k as u64));
        }
        let inp = Input {
            t,
            q: *q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: vision.into(),
        };
        let t0 = Instant::now();
        ctl.update(black_box(&inp), &mut out);
        times.push((t0.elapsed().as_nanos() as f64, vision.is_some()));
        after(ctl);
        *q += out.qd_d * 1e-3;
    }
    times
}

/// [`run`] for the optimal law: each request is solved between ticks (untimed) and handed back.
#[cfg(feature = "qp")]
fn run_planned<const N: usize>(
    r: &Rig<N>,
    ctl: &mut Controller<N>,
    solver: &mut kvs::core::optimal::PlanSolver,
    ticks: usize,
    from: usize,
    q: &mut SVector<f64, N>,
) -> Vec<(f64, bool)> {
    run_with(r, ctl, ticks, from, q, |ctl| {
        if let Some(req) = ctl.take_plan_request() {
            if let Ok(reply) = solver.solve(&req) {
                let _ = ctl.submit_plan(&reply);
            }
        }
    })
}

fn pct(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The generic law (3) on the position features only: its 6×6 matrix has three zero rows.
fn position_law() -> Law {
    Law::Jacobian(JacobianConfig {
        features: FeatureSet::Position,
        ..JacobianConfig::default()
    })
}

/// 100 000 ticks timed one by one after a 3 s warm-up (engaged and tracking).
fn timed<const N: usize>(r: &Rig<N>, law: Law) -> Vec<(f64, bool)> {
    let mut ctl = controller(r, law);
    let mut q = r.q0;
    run(r, &mut ctl, 3000, 0, &mut q);
    assert_eq!(ctl.mode(), kvs::core::controller::Mode::Track);
    run(r, &mut ctl, 100_000, 3000, &mut q)
}

fn bench(c: &mut Criterion) {
    let r = rig();
    println!("\n1 kHz budget, one controller tick (VSDC + KVS + DSC + RDC), 6-DOF:");
    let p = panda_rig();
    for (name, law) in [
        ("tailored (9)", Law::Tailored(Default::default())),
        ("jacobian (3)", Law::Jacobian(JacobianConfig::default())),
        ("jacobian (3), position features", position_law()),
        ("pose (any arm)", Law::Pose(Default::default())),
        ("pose (any arm), 7-DOF", Law::Pose(Default::default())),
    ] {
        if std::env::var("CTL_ONLY").is_ok_and(|o| !name.starts_with(o.as_str())) {
            continue;
        }
        let ticks = if name.ends_with("7-DOF") {
            timed(&p, law)
        } else {
            timed(&r, law)
        };
        let mut with: Vec<f64> = ticks.iter().filter(|x| x.1).map(|x| x.0).collect();
        let mut t: Vec<f64> = ticks.iter().map(|x| x.0).collect();
        with.sort_by(f64::total_cmp);
        t.sort_by(f64::total_cmp);
        let (med, p99, max) = (pct(&t, 0.5), pct(&t, 0.99), t[t.len() - 1]);
        println!(
            "  {name}: median {:.2} µs ({:.2} % of 1 ms), p99 {:.2} µs, worst {:.1} µs ({:.1} %) over {} ticks",
            med / 1e3,
            med / 1e4,
            p99 / 1e3,
            max / 1e3,
            max / 1e4,
            t.len()
        );
        println!(
            "    the {} ticks that fuse a measurement: median {:.2} µs, worst {:.1} µs",
            with.len(),
            pct(&with, 0.5) / 1e3,
            with[with.len() - 1] / 1e3
        );
    }
    #[cfg(feature = "qp")]
    {
        let optimal = kvs::core::optimal::OptimalConfig {
            approach_while_settling: true,
            ..Default::default()
        };
        let law = Law::Optimal {
            tailored: Default::default(),
            optimal,
        };
        let mut ctl = controller(&p, law);
        ctl.engage();
        let mut solver = kvs::core::optimal::PlanSolver::new(&optimal, 7).unwrap();
        let mut q = p.q0;
        run_planned(&p, &mut ctl, &mut solver, 3000, 0, &mut q);
        let ticks = run_planned(&p, &mut ctl, &mut solver, 30_000, 3000, &mut q);
        let mut with: Vec<f64> = ticks.iter().filter(|x| x.1).map(|x| x.0).collect();
        let mut t: Vec<f64> = ticks.iter().map(|x| x.0).collect();
        with.sort_by(f64::total_cmp);
        t.sort_by(f64::total_cmp);
        println!(
            "  optimal (whole arm), 7-DOF: median {:.2} µs, p99 {:.2} µs, worst {:.1} µs over {} ticks; the {} that fuse a measurement (and build the request): median {:.1} µs, worst {:.1} µs",
            pct(&t, 0.5) / 1e3,
            pct(&t, 0.99) / 1e3,
            t[t.len() - 1] / 1e3,
            t.len(),
            with.len(),
            pct(&with, 0.5) / 1e3,
            with[with.len() - 1] / 1e3
        );
    }
    let mut g = c.benchmark_group("controller_tick");
    for (name, law, share, checks) in [
        ("tailored", Law::Tailored(Default::default()), 0.8, true),
        // The references' torque share off: what its two RNEAs per tick cost.
        (
            "tailored_share_off",
            Law::Tailored(Default::default()),
            0.0,
            true,
        ),
        // The estimator's small-swing check and rope memory off: what their state costs.
        (
            "tailored_checks_off",
            Law::Tailored(Default::default()),
            0.8,
            false,
        ),
        (
            "jacobian",
            Law::Jacobian(JacobianConfig::default()),
            0.8,
            true,
        ),
        ("jacobian_position", position_law(), 0.8, true),
    ] {
        let mut ctl = controller_checks(&r, law, share, checks);
        let mut q = r.q0;
        run(&r, &mut ctl, 3000, 0, &mut q);
        let mut out = Output::default();
        let mut k = 3000u64;
        g.bench_function(format!("{name}/predict_only"), |b| {
            b.iter(|| {
                k += 1;
                let t = k as f64 * 1e-3;
                let inp = Input {
                    t,
                    q,
                    qd: V6::zeros(),
                    joint_stamp: t,
                    vision: Vision::NONE,
                };
                ctl.update(black_box(&inp), &mut out);
                out.tau[0]
            })
        });
        // One vision period: 33 ticks, one of them with a measurement (rewind 33 ms, fuse,
        // re-propagate). Divide by 33 for the mean tick.
        g.bench_function(format!("{name}/vision_period_33_ticks"), |b| {
            b.iter_batched(
                || {
                    let t0 = (k + 1) as f64 * 1e-3;
                    let o = seen(&r, &q, t0, k + 1);
                    k += 33;
                    (t0, o)
                },
                |(t0, o)| {
                    for i in 0..33u64 {
                        let t = t0 + 0.033 + i as f64 * 1e-3;
                        let inp = Input {
                            t,
                            q,
                            qd: V6::zeros(),
                            joint_stamp: t,
                            vision: (i == 0).then_some(o).into(),
                        };
                        ctl.update(black_box(&inp), &mut out);
                    }
                    out.tau[0]
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
