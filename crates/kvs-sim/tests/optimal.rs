//! The constrained-optimal law end to end (work in progress, issue [5/7 optimal]): on the rigid
//! plant the controller requests a plan at every fused measurement, the adapter's planner solves
//! it outside the tick, and J1..J3 follow the plans. Fig. 12's targets (no saturation on the
//! flexible plant) are not reached yet; see the issue notes.

use kvs_core::controller::{ActiveLaw, Law};
use kvs_core::optimal::{OptimalConfig, PlanState};
use kvs_sim::paper::fig6_config;
use kvs_sim::{KvsController, PlantConfig, RunOutcome, Scenario};

#[test]
fn optimal_law_plans_every_period_and_tracks_on_the_rigid_plant() {
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.plant = PlantConfig::ideal();
    sc.plant.saturate = true;
    let mut cfg = fig6_config();
    cfg.law = Law::Optimal {
        tailored: Default::default(),
        optimal: OptimalConfig {
            feedback: [100.0, 20.0],
            ..OptimalConfig::default()
        },
    };
    let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &cfg).unwrap();
    let log = sc.run(&mut ctl).unwrap();
    assert_eq!(log.outcome, RunOutcome::Completed);
    let tel = &ctl.telemetry;
    let [requested, applied] = tel.last().unwrap().plans;
    // Ticks of the optimal law once its first plan arrived (not Pending).
    let optimal = tel
        .iter()
        .filter(|t| t.law == ActiveLaw::Optimal && t.plan != PlanState::Pending)
        .count();
    let fresh = tel.iter().filter(|t| t.plan == PlanState::Fresh).count();
    let mut st = ctl.solve_times.clone();
    st.sort_by(f64::total_cmp);
    println!(
        "requested {requested}, applied {applied}, failed {}, optimal ticks {optimal}, fresh {fresh}, \
         median solve {:.0} µs",
        ctl.failed_plans,
        st[st.len() / 2] * 1e6
    );
    // One plan per fused measurement (30 Hz over ~8 s, from the 20th on), all solved and
    // applied.
    assert!(requested >= 190, "{requested}");
    assert_eq!(ctl.failed_plans, 0);
    assert!(applied + 1 >= requested);
    assert!(fresh as f64 > 0.8 * optimal as f64, "{fresh} of {optimal}");
    // And it tracks: the last second within a few mm.
    let tail: Vec<f64> = log
        .records
        .iter()
        .filter(|r| r.t > 7.0)
        .map(|r| r.pos_error.norm())
        .collect();
    let rms = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rms < 5e-3, "rms over the last second {rms}");
}

/// The planar arm's plan request: every step's joint target puts the tool on the predicted
/// target point (checked by forward kinematics), its velocities are consistent with the
/// target's (finite differences of the joint targets against the requested rates), and the
/// request solves.
#[test]
fn planar_plan_request_reaches_the_target_point() {
    use kvs_core::controller::{Controller, Input, Output};
    use kvs_core::kinematics::{forward_kinematics, frame_pose};
    use kvs_core::nalgebra::{SVector, Vector3};
    use kvs_core::optimal::PlanSolver;
    use kvs_core::vsdc::{CameraMount, CameraObservation};
    use kvs_core::{Data, FrameId, Transform};

    let sc = Scenario::planar2_conveyor().unwrap();
    let model = sc.model;
    let optimal = OptimalConfig::default();
    let mut cfg = kvs_core::ControllerConfig {
        law: Law::Optimal {
            tailored: Default::default(),
            optimal,
        },
        ..kvs_core::ControllerConfig::default()
    };
    cfg.vsdc.model = kvs_core::vsdc::MotionModel::ConstantVelocity { accel_psd: 0.01 };
    let mount = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: sc.camera.mount,
    };
    let mut ctl = Controller::new(&model, mount, &cfg).unwrap();
    let mut solver = PlanSolver::new(&optimal, 2).unwrap();
    let q = SVector::<f64, 2>::new(0.3, 1.2);
    // A target moving at 5 cm/s along y, in reach.
    let p0 = Vector3::new(0.35, 0.25, 0.0);
    let vel = Vector3::new(0.0, 0.05, 0.0);
    let mut d = Data::new(&model);
    forward_kinematics(&model, &mut d, &q);
    let cam = frame_pose(&model, &d, FrameId::Tool).compose(&sc.camera.mount);
    let mut out = Output::default();
    let mut last = None;
    // Plans start after `settle_measurements` fused measurements.
    let ticks = 33 * (optimal.settle_measurements as u64 + 12);
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let vision = (k >= 33 && k % 33 == 0).then(|| {
            let tc = t - 0.033;
            let rel = cam
                .inverse()
                .compose(&Transform::from_translation(p0 + vel * tc));
            CameraObservation {
                source: 0,
                seq: k,
                capture_time: tc,
                position: rel.trans,
                position_cov: None,
                rotation: Some(rel.rot),
            }
        });
        let inp = Input {
            t,
            q,
            qd: SVector::zeros(),
            joint_stamp: t,
            vision: vision.into(),
        };
        ctl.update(&inp, &mut out);
        if let Some(req) = ctl.take_plan_request() {
            last = Some((t, req));
        }
    }
    let (t0, req) = last.expect("the planar law made plan requests");
    assert_eq!(req.joints, 2);
    assert_eq!(out.telemetry.plans_skipped, 0);
    let dt = req.dt;
    for i in 1..=req.n {
        let qt = SVector::<f64, 2>::new(req.q_tgt[i - 1][0], req.q_tgt[i - 1][1]);
        forward_kinematics(&model, &mut d, &qt);
        let p = frame_pose(&model, &d, FrameId::Tool).trans;
        let truth = p0 + vel * (t0 + i as f64 * dt);
        // The VSDC's prediction after ten fused measurements of an exact constant velocity.
        assert!((p - truth).xy().norm() < 2e-3, "step {i}: {p} vs {truth}");
        assert_eq!(req.q_tgt[i - 1][2], 0.0);
        if i > 1 && i < req.n {
            let fd = (req.q_tgt[i] - req.q_tgt[i - 2]) / (2.0 * dt);
            assert!(
                (fd - req.qd_tgt[i - 1]).norm() < 1e-3,
                "rates at step {i}: {fd} vs {}",
                req.qd_tgt[i - 1]
            );
        }
    }
    let reply = solver.solve(&req).unwrap();
    assert!(reply.solved);
    assert!(reply.peak_torque_ratio <= 1.0 + 1e-6);
    // A 3-joint planner refuses a planar request.
    let mut wrong = PlanSolver::new(&optimal, 3).unwrap();
    assert!(wrong.solve(&req).is_err());
}

/// Fig. 10: the optimal law on the planar arm following a hand-moved target on the flexible
/// plant keeps the requested torque within the limits but for rare, minor excess, while the
/// Jacobian law at the same gain saturates; both track.
#[test]
fn fig10_planar_optimal_law_stays_within_the_torque_limits() {
    use kvs_sim::paper::{fig10_config, fig10_jacobian_config, torque_stats};
    // Six hand-moved paths, each with its own camera/plant noise seeds.
    for seed in 1..=6 {
        let sc = kvs_sim::paper::with_seed(&Scenario::planar2_hand(seed).unwrap(), seed);
        let run = |cfg: &kvs_core::ControllerConfig| {
            let mut ctl = KvsController::new(&sc.model, sc.camera.mount, cfg).unwrap();
            let log = sc.run(&mut ctl).unwrap();
            assert_eq!(log.outcome, RunOutcome::Completed);
            let s = torque_stats(&log, &ctl.telemetry, 1.0);
            let vel = (0..2)
                .map(|j| {
                    log.records
                        .iter()
                        .filter(|r| r.qd[j].abs() > log.velocity_limits[j])
                        .count()
                })
                .sum::<usize>();
            (
                s,
                vel,
                ctl.failed_plans,
                ctl.telemetry.last().unwrap().plans,
            )
        };
        let (opt, vel, failed, [requested, applied]) = run(&fig10_config());
        println!(
            "seed {seed} optimal: {opt:?}, velocity violations {vel}, plans {requested}/{applied}"
        );
        assert!(requested >= 220, "{requested} plans in 8 s");
        assert_eq!(failed, 0);
        assert!(applied + 1 >= requested);
        // Rare, minor excess: one tick at 1.16 on seed 3 of six.
        assert!(opt.peak.iter().all(|p| *p < 1.2), "{:?}", opt.peak);
        assert!(
            opt.ticks_over * 1000 < opt.ticks,
            "{} ticks over",
            opt.ticks_over
        );
        assert_eq!(vel, 0);
        assert!(opt.rms_after < 4e-3, "RMS {}", opt.rms_after);
        assert!(opt.max_after < 10e-3, "max {}", opt.max_after);
        let (jac, _, _, _) = run(&fig10_jacobian_config());
        println!("seed {seed} jacobian: {jac:?}");
        assert!(
            jac.peak[0] > 2.0,
            "the Jacobian law saturates: {:?}",
            jac.peak
        );
        assert!(jac.rms_after < 5e-3);
    }
}

/// Fig. 12 on the flexible plant with the Fig. 8 settings: the optimal law re-linearised along
/// its plans tracks the swinging workpiece with the requested torque within the limits, frozen
/// `M, C, G` within 1.05 (on a few ticks over the limits), no
/// velocity-limit violation, converging no slower than 1.5× the tailored law tuned to just
/// avoid saturation; the tailored law with the same settings saturates. 6 seeds.
#[test]
fn fig12_optimal_law_tracks_within_the_limits() {
    use kvs_sim::paper::{
        fig12_config, fig12_frozen_config, fig12_tailored_baseline_config, fig8_config,
        torque_stats, with_seed, FIG12_MEAS_POS_STD,
    };
    use kvs_sim::{Metrics, MetricsConfig};
    let nominal = Scenario::m16ib_swinging().unwrap();
    for seed in 1..=6 {
        let sc = with_seed(&nominal, seed);
        let run = |cfg: &kvs_core::ControllerConfig| {
            let mut ctl = KvsController::new(&sc.model, sc.camera.mount, cfg).unwrap();
            let log = sc.run(&mut ctl).unwrap();
            assert_eq!(log.outcome, RunOutcome::Completed);
            let s = torque_stats(&log, &ctl.telemetry, 3.0);
            let m = Metrics::compute(
                &log,
                &MetricsConfig {
                    converge_threshold: 10e-3,
                    ..MetricsConfig::default()
                },
            );
            let plan_peak = ctl.plan_torque.iter().map(|p| p[1]).fold(0.0, f64::max);
            (s, m, plan_peak, ctl.failed_plans)
        };
        let max = |p: &[f64; 6]| p.iter().cloned().fold(0.0, f64::max);
        let (s, m, plan_peak, failed) = run(&fig12_config());
        println!(
            "seed {seed} re-linearised: {s:?} converged {:?}, plans' model peak {plan_peak}",
            m.converge_time
        );
        assert_eq!(failed, 0);
        // No tick over the limits: the preset's torque rate keeps the feedforward a convex
        // combination of feasible accelerations (1.002–1.020 on 1–3 ticks without it).
        assert!(max(&s.peak) <= 1.0 + 1e-9 && s.ticks_over == 0, "{s:?}");
        assert_eq!(m.velocity_violations.iter().sum::<usize>(), 0);
        assert!(s.rms_after < 3e-3, "RMS {}", s.rms_after);
        // The plans' step-by-step model torque against each plan's own budget (85 % of the
        // limits, 70 % of that at a track's first plan, `OptimalConfig::track_ramp`), with one
        // re-linearisation pass: 1.001 on seeds 1, 3, 4, 6, 1.14–1.15 on seeds 2 and 5, where
        // the first plans cross the workspace on the smaller budget (1.117 on every seed
        // without the ramp); frozen 1.08–1.16. What reaches the motors is what counts, above.
        assert!(plan_peak < 1.2, "re-linearised plans {plan_peak}");
        let (sf, mf, frozen_peak, _) = run(&fig12_frozen_config());
        println!("seed {seed} frozen: {sf:?}, plans' model peak {frozen_peak}");
        assert!(max(&sf.peak) <= 1.05, "{:?}", sf.peak);
        assert_eq!(mf.velocity_violations.iter().sum::<usize>(), 0);
        assert!(frozen_peak > 1.03, "frozen plans {frozen_peak}");
        // Frozen `M, C, G` may request more than the limits on a few ticks (1.015–1.023 on
        // 0–4 ticks on seeds 1–6 with the preset's torque rate; 6–8 before it), re-linearised on
        // none.
        assert!(sf.ticks_over <= 8, "{sf:?}");
        let (sb, mb, _, _) = run(&fig12_tailored_baseline_config());
        println!(
            "seed {seed} baseline: {sb:?} converged {:?}",
            mb.converge_time
        );
        assert!(
            max(&sb.peak) <= 1.0,
            "the baseline avoids saturation: {:?}",
            sb.peak
        );
        let (t, tb) = (m.converge_time.unwrap(), mb.converge_time.unwrap());
        assert!(t <= 1.5 * tb, "converged at {t} s against {tb} s");
        let mut f8 = fig8_config();
        f8.vsdc.meas_pos_std = [FIG12_MEAS_POS_STD; 3];
        let (s8, _, _, _) = run(&f8);
        assert!(
            max(&s8.peak) > 3.0,
            "the tailored law saturates: {:?}",
            s8.peak
        );
    }
}

/// `settle_std`: plans wait until the estimate's position std predicted one horizon ahead is
/// below it. A bound nothing meets keeps J1..J3 pending for the whole run; one everything
/// meets plans from the first measurement; 6 mm plans after a dozen measurements
/// (the VSDC's prior is 33 mm, 1 m/s), before a 20-measurement count would.
#[test]
fn settle_std_gates_the_plans_on_the_estimators_covariance() {
    use kvs_core::optimal::PlanState;
    let sc = kvs_sim::paper::with_seed(&Scenario::m16ib_swinging().unwrap(), 1);
    let first_request = |settle_measurements: u32, settle_std: f64| {
        let mut cfg = kvs_sim::paper::fig12_config();
        if let Law::Optimal { optimal, .. } = &mut cfg.law {
            optimal.settle_measurements = settle_measurements;
            optimal.settle_std = settle_std;
        }
        let mut sc = sc.clone();
        sc.duration = 1.5;
        let mut ctl = KvsController::new(&sc.model, sc.camera.mount, &cfg).unwrap();
        sc.run(&mut ctl).unwrap();
        let pending = ctl
            .telemetry
            .iter()
            .filter(|t| t.plan == PlanState::Pending)
            .count();
        let first = ctl.telemetry.iter().position(|t| t.plans[0] > 0);
        // The telemetry's gate std: at the first request, and the smallest before it.
        let k = first.unwrap_or(ctl.telemetry.len());
        let gate = (
            ctl.telemetry.get(k).map(|t| t.plan_gate_std),
            ctl.telemetry[..k]
                .iter()
                .map(|t| t.plan_gate_std)
                .fold(f64::INFINITY, f64::min),
        );
        (
            first.map(|k| k as f64 * sc.dt),
            pending,
            ctl.telemetry.len(),
            gate,
        )
    };
    let (never, pending, ticks, _) = first_request(1, 1e-9);
    assert_eq!(never, None);
    assert!(pending + 50 > ticks, "{pending} of {ticks}");
    let (any, _, _, _) = first_request(1, 10.0);
    let (vouched, _, _, (at_first, before)) = first_request(1, 0.006);
    let (counted, _, _, (gate_off, _)) = first_request(20, 0.0);
    // The telemetry reports the std the gate tested: over 6 mm until the first request, under
    // it there; 0 without the gate.
    let at_first = at_first.unwrap();
    assert!(at_first <= 0.006 && before > 0.006, "{at_first} {before}");
    assert_eq!(gate_off, Some(0.0));
    let (any, vouched, counted) = (any.unwrap(), vouched.unwrap(), counted.unwrap());
    println!(
        "first plan request: any {any:.3} s, σ ≤ 6 mm {vouched:.3} s, 20 fused {counted:.3} s"
    );
    assert!(any < 0.1, "{any}");
    assert!(vouched > any + 0.05 && vouched < counted, "{vouched}");
}

/// The torque rate (`OptimalConfig::torque_rate`): from engagement on (the approach included),
/// the optimal preset's largest 1 ms torque step stays under half the limit and the requested
/// torque within the limits; without it the plans' bang-bang switches step the torque by more
/// than the limit during the approach (1.66 worst over 12 seeds). 3 seeds.
#[test]
fn torque_rate_keeps_the_approach_free_of_torque_steps() {
    use kvs_sim::suite::{run, with_settings, Case, Law};
    let preset = Law::Optimal.config().unwrap();
    let off = with_settings(&preset, &["law.optimal.torque_rate=0".to_string()]).unwrap();
    let mut worst_off = 0.0f64;
    for seed in 1..=3 {
        let on = run(Case::Nominal, Law::Optimal, seed, None, None).unwrap();
        println!(
            "seed {seed} rate on: step {:.3} at {:?}, requested {:.4}, 5 mm at {:.3} s",
            on.record.max_step,
            on.record.max_step_at,
            on.record.peak_requested,
            on.record.time_to_5mm
        );
        assert!(on.record.max_step <= 0.5, "{:?}", on.record.max_step_at);
        assert!(on.record.peak_requested <= 1.0 + 1e-9);
        assert!(on.record.ok, "{:?}", on.record.failed);
        let r = run(Case::Nominal, Law::Optimal, seed, Some(&off), None).unwrap();
        println!(
            "seed {seed} rate off: step {:.3} at {:?}, requested {:.4}",
            r.record.max_step, r.record.max_step_at, r.record.peak_requested
        );
        worst_off = worst_off.max(r.record.max_step);
    }
    assert!(worst_off > 1.0, "without the rate: {worst_off}");
}

/// `track_ramp`: each estimator track's first plan gets 70 % of the QP's torque bound, the
/// bound rising linearly to the whole over 0.3 s; a restart (the target stops, the track is
/// replaced) ramps again. Off, every plan gets the whole bound.
#[test]
fn track_ramp_bounds_each_tracks_first_plans() {
    use kvs_sim::suite::{with_settings, Case, Law as SuiteLaw};
    let preset = SuiteLaw::Optimal.config().unwrap();
    let sc = Case::TargetStops.scenario(1).unwrap();
    let run = |cfg: &kvs_core::ControllerConfig| {
        let mut ctl = KvsController::new(&sc.model, sc.camera.mount, cfg).unwrap();
        let log = sc.run(&mut ctl).unwrap();
        let restarts = ctl.inner().vsdc().estimator().estimate().counters.restarts;
        let Law::Optimal { optimal, .. } = &cfg.law else {
            panic!("the optimal preset")
        };
        let frac = optimal.planned_torque_fraction(&cfg.rdc);
        // Each request's bound as a fraction of the whole, the same on every joint.
        let ratios: Vec<(f64, f64)> = ctl
            .plan_bounds
            .iter()
            .map(|(t0, tau)| {
                let r: Vec<f64> = (0..3)
                    .map(|j| tau[j] / (frac * log.torque_limits[j]))
                    .collect();
                assert!(r.iter().all(|x| (x - r[0]).abs() < 1e-12), "{r:?}");
                (*t0, r[0])
            })
            .collect();
        (ratios, restarts)
    };
    let (ratios, restarts) = run(&preset);
    assert!(restarts >= 2, "{restarts}");
    assert!((ratios[0].1 - 0.7).abs() < 1e-12, "{:?}", ratios[0]);
    // Ramps start where the bound drops back to 70 %; within one the bound is linear in time.
    let mut start = ratios[0].0;
    let mut ramps = 0;
    for (k, &(t, r)) in ratios.iter().enumerate() {
        if k > 0 && (r - 0.7).abs() < 1e-12 && ratios[k - 1].1 > 0.7 + 1e-12 {
            start = t;
            ramps += 1;
        }
        let want = 0.7 + 0.3 * ((t - start) / 0.3).min(1.0);
        assert!((r - want).abs() < 1e-9, "at {t} s: {r} for {want}");
    }
    assert!(ramps >= 1, "the restart's track ramps again");
    assert!(ratios.iter().any(|&(_, r)| r == 1.0));
    let off = with_settings(&preset, &["law.optimal.track_ramp=0".to_string()]).unwrap();
    let (ratios, _) = run(&off);
    assert!(ratios.iter().all(|&(_, r)| (r - 1.0).abs() < 1e-12));
}

/// Plan replies come from another thread or process: a malformed one (more steps than
/// `MAX_HORIZON`, which indexed past the plan's arrays; a NaN in its states; an id no request
/// had) is refused whole with its reason, and the arm tracks on with the good ones. A
/// well-formed plan that leads J1 0.5 rad off (past its velocity and deviation bounds), once, is
/// applied only through the limits every law's command passes: the references never leave
/// `max_deviation` of the measured joints nor the position limits, and the clamp is reported.
#[test]
fn malformed_plan_replies_are_refused_and_the_arm_tracks_on() {
    use kvs_core::optimal::{PlanRejection, PlanSolver, MAX_HORIZON};
    use kvs_sim::controller::{ControlInput, ControlOutput, Controller, TargetEstimate};
    use kvs_sim::paper::fig12_config;

    struct Hostile {
        inner: Box<kvs_core::Controller<6>>,
        planner: PlanSolver,
        out: kvs_core::Output<6>,
        k: u64,
        refused: Vec<PlanRejection>,
        guarded: usize,
    }
    impl Controller<6> for Hostile {
        fn name(&self) -> &str {
            "hostile planner"
        }
        fn update(&mut self, input: &ControlInput<'_, 6>, out: &mut ControlOutput<6>) {
            let inp = kvs_core::Input {
                t: input.t,
                q: input.joints.q,
                qd: input.joints.qd,
                joint_stamp: input.t,
                vision: input
                    .vision
                    .map(kvs_sim::VisionMeasurement::to_observation)
                    .into(),
            };
            self.inner.update(&inp, &mut self.out);
            if let Some(req) = self.inner.take_plan_request() {
                let mut reply = self.planner.solve(&req).unwrap();
                self.k += 1;
                // One in four: corrupted three ways in turn.
                match self.k % 12 {
                    3 => reply.n = MAX_HORIZON + 72,
                    7 => reply.q[1][0] = f64::NAN,
                    11 => reply.id = u64::MAX,
                    // Once, early: well-formed but 0.5 rad and 5 rad/s off on J1.
                    5 if self.k == 5 => {
                        for k in 0..reply.n {
                            reply.q[k][0] += 0.5;
                            reply.qd[k][0] += 5.0;
                        }
                    }
                    _ => {}
                }
                if let Err(e) = self.inner.submit_plan(&reply) {
                    self.refused.push(e);
                }
            }
            self.guarded += usize::from(self.out.telemetry.position_limited & 1 != 0);
            out.tau = self.out.tau;
            out.q_ref = self.out.q_d;
            out.qd_ref = self.out.qd_d;
            out.estimate = self.out.estimate.as_ref().and_then(TargetEstimate::of);
        }
    }
    let sc = Scenario::m16ib_swinging().unwrap();
    let cfg = fig12_config();
    let optimal = match cfg.law {
        Law::Optimal { optimal, .. } => optimal,
        _ => unreachable!("fig12 is the optimal law"),
    };
    let mut ctl = Hostile {
        inner: Box::new(
            kvs_core::Controller::new(
                &sc.model,
                kvs_core::vsdc::CameraMount::EyeInHand {
                    frame: kvs_core::FrameId::Tool,
                    mount: sc.camera.mount,
                },
                &cfg,
            )
            .unwrap(),
        ),
        planner: PlanSolver::new(&optimal, 3).unwrap(),
        out: kvs_core::Output::default(),
        k: 0,
        refused: Vec::new(),
        guarded: 0,
    };
    let log = sc.run(&mut ctl).unwrap();
    assert_eq!(log.outcome, RunOutcome::Completed);
    assert!(ctl.guarded > 0, "the offset plans were clamped and said so");
    let dev = cfg.dsc.max_deviation;
    for r in &log.records {
        for j in 0..6 {
            let l = sc.model.joint(j).limits;
            assert!(
                (r.q_ref[j] - r.q_meas[j]).abs() <= dev + 1e-9,
                "t {}: J{}",
                r.t,
                j + 1
            );
            assert!(r.q_ref[j] >= l.lower && r.q_ref[j] <= l.upper);
            assert!(r.qd_ref[j].abs() <= sc.model.joint(j).limits.velocity + 1e-9);
        }
    }
    for why in [
        PlanRejection::Steps,
        PlanRejection::NonFinite,
        PlanRejection::Id,
    ] {
        assert!(
            ctl.refused.contains(&why),
            "{why:?} refused: {:?}",
            ctl.refused
        );
    }
    let tail: Vec<f64> = log
        .records
        .iter()
        .filter(|r| r.t > 5.0)
        .map(|r| r.pos_error.norm())
        .collect();
    let rms = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rms < 5e-3, "tracks on with the good plans: {rms} m RMS");
}
