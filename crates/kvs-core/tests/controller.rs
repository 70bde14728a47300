//! The cascade's parts checked against closed forms and independent algorithms: the KVS laws
//! integrated kinematically give the exponential convergence their derivation promises; DSC's
//! acceleration is the derivative of its velocity; the controller's modes, limits and bad-input
//! handling; TOML. RDC has its own file (`tests/rdc.rs`).

mod common;

use kvs_core::controller::{
    ActiveLaw, Controller, ControllerConfig, ControllerError, Input, Law, Mode, Output, Vision,
};
use kvs_core::dsc::{Dsc, DscConfig};
use kvs_core::dynamics::gravity;
use kvs_core::imaging::{rotation_exp, rotation_log};
use kvs_core::kinematics::{forward_kinematics, frame_pose};
use kvs_core::kvs::{
    jacobian_law, tailored_law, tailored_law_with_arm_rates, CameraGeometry, GainFrame,
    JacobianConfig, KvsGains, Switching, TailoredConfig, TailoredGeometry, TargetMotion,
};
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::rdc::RdcLaw;
use kvs_core::spatial::{rpy_to_matrix, Transform};
use kvs_core::vsdc::{CameraMount, CameraObservation};
use kvs_core::{presets, Data, FrameId, Model};

type V6 = SVector<f64, 6>;

use common::arm;

fn mount() -> Transform {
    Transform {
        rot: rpy_to_matrix([0.0, 0.3, 0.0]),
        trans: Vector3::new(0.1, 0.0, -0.15),
    }
}

fn tool_at(model: &Model<6>, q: &V6) -> Transform {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q);
    frame_pose(model, &d, FrameId::Tool)
}

/// A target near the tool at `q0`: offset by `dp` and turned by `dr`, moving with `v`, `w`.
fn target(
    tool: &Transform,
    dp: Vector3<f64>,
    dr: Vector3<f64>,
    v: Vector3<f64>,
    w: Vector3<f64>,
) -> impl Fn(f64) -> TargetMotion {
    let p0 = tool.trans + dp;
    let r0 = rotation_exp(&dr) * tool.rot;
    move |t| TargetMotion {
        pose: Transform::new(rotation_exp(&(w * t)) * r0, p0 + v * t),
        velocity: v,
        angular_velocity: w,
        acceleration: Vector3::zeros(),
    }
}

fn pose_features(t_ct: &Transform) -> SVector<f64, 6> {
    let r = rotation_log(&t_ct.rot);
    SVector::<f64, 6>::new(t_ct.trans.x, t_ct.trans.y, t_ct.trans.z, r.x, r.y, r.z)
}

/// `S₁ = s − s*` of the generic law at `q` for target pose `tp`.
fn s1(model: &Model<6>, q: &V6, tp: &Transform) -> SVector<f64, 6> {
    let tool = tool_at(model, q);
    let t_bc = tool.compose(&mount());
    let s = pose_features(&t_bc.inverse().compose(tp));
    let s_goal = pose_features(&mount().inverse());
    s - s_goal
}

#[test]
fn generic_law_converges_exponentially_in_feature_space() {
    let (model, q0) = arm();
    let tool0 = tool_at(&model, &q0);
    let k = 2.0;
    let gains = KvsGains::linear(k);
    let cam = CameraGeometry {
        frame: FrameId::Tool,
        mount: mount(),
    };
    let cfg = JacobianConfig::default();
    // Static and moving targets: ∂s/∂t must cancel the target motion exactly.
    for (v, w) in [
        (Vector3::zeros(), Vector3::zeros()),
        (Vector3::new(0.0, 0.15, -0.05), Vector3::new(0.0, 0.0, 0.2)),
    ] {
        let tgt = target(
            &tool0,
            Vector3::new(0.04, -0.03, 0.02),
            Vector3::new(0.05, -0.08, 0.1),
            v,
            w,
        );
        let mut q = q0;
        let mut d = Data::new(&model);
        let e0 = s1(&model, &q, &tgt(0.0).pose);
        let h = 2e-4;
        let steps = 2500; // 0.5 s
        for i in 0..steps {
            // Midpoint rule on the closed loop q̇ = law(q, t).
            let t = i as f64 * h;
            let mut qd = V6::zeros();
            forward_kinematics(&model, &mut d, &q);
            jacobian_law(&model, &d, &cam, &cfg, &gains, &tgt(t), &mut qd);
            let qm = q + qd * (0.5 * h);
            forward_kinematics(&model, &mut d, &qm);
            jacobian_law(&model, &d, &cam, &cfg, &gains, &tgt(t + 0.5 * h), &mut qd);
            q += qd * h;
        }
        let t_end = steps as f64 * h;
        let e = s1(&model, &q, &tgt(t_end).pose);
        let expect = e0 * (-k * t_end).exp();
        let err = (e - expect).norm() / e0.norm();
        assert!(
            err < 2e-3,
            "v {v:?}: |e − e0 exp(−Kt)|/|e0| = {err:e}; e = {e:?}, expected {expect:?}"
        );
    }
}

#[test]
fn tailored_law_converges_per_axis_in_the_target_frame_and_tracks_rotation() {
    let (model, q0) = arm();
    let geom = TailoredGeometry::new(&model).unwrap();
    let tool0 = tool_at(&model, &q0);
    let cfg = TailoredConfig::default();
    // Slow along the target's z (the approach axis), fast across it (Fig. 7).
    let k = [3.0, 3.0, 0.8];
    let gains = KvsGains {
        position: k,
        frame: GainFrame::Target,
        switching: Switching::Linear,
        ..KvsGains::default()
    };
    let v = Vector3::new(0.0, 0.2, -0.1);
    let w = Vector3::new(0.3, 0.0, 0.0);
    let tgt = target(
        &tool0,
        Vector3::new(0.05, 0.06, -0.04),
        Vector3::new(0.1, 0.05, -0.1),
        v,
        w,
    );
    let mut d = Data::new(&model);
    let err_in_target = |q: &V6, t: f64, d: &mut Data<6>| {
        forward_kinematics(&model, d, q);
        let tm = tgt(t);
        let e = geom.target_wrist_point(&tm.pose) - geom.wrist_point(d);
        tm.pose.rot.transpose() * e
    };
    let mut q = q0;
    let e0 = err_in_target(&q, 0.0, &mut d);
    let h = 2e-4;
    let steps = 5000; // 1 s
    for i in 0..steps {
        let t = i as f64 * h;
        let mut qd = V6::zeros();
        forward_kinematics(&model, &mut d, &q);
        tailored_law(&model, &d, &geom, &cfg, &gains, &tgt(t), &q, &mut qd);
        let qm = q + qd * (0.5 * h);
        forward_kinematics(&model, &mut d, &qm);
        tailored_law(
            &model,
            &d,
            &geom,
            &cfg,
            &gains,
            &tgt(t + 0.5 * h),
            &qm,
            &mut qd,
        );
        q += qd * h;
    }
    let t_end = steps as f64 * h;
    let e = err_in_target(&q, t_end, &mut d);
    // The wrist point obeys ė = −K e exactly in the (rotating) target frame only if the frame
    // does not rotate; with ω = 0.3 rad/s the per-axis decay is coupled by ω × e, so compare
    // against the integrated closed form of ė_t = −K e_t − ω_t × e_t.
    let mut et = e0;
    let hh = 1e-4;
    for i in 0..(t_end / hh) as usize {
        let r = tgt(i as f64 * hh).pose.rot;
        let wt = r.transpose() * w;
        let f = |x: &Vector3<f64>| -Vector3::new(k[0] * x.x, k[1] * x.y, k[2] * x.z) - wt.cross(x);
        let k1 = f(&et);
        let k2 = f(&(et + k1 * (0.5 * hh)));
        let k3 = f(&(et + k2 * (0.5 * hh)));
        let k4 = f(&(et + k3 * hh));
        et += (k1 + (k2 + k3) * 2.0 + k4) * (hh / 6.0);
    }
    assert!(
        (e - et).norm() < 1e-3 * e0.norm(),
        "wrist-point error {e:?}, closed form {et:?} (from {e0:?})"
    );
    // The approach axis converged slowest: its share of the error grew.
    assert!(e.z.abs() / e.norm() > e0.z.abs() / e0.norm());
    // J4..J6 lock onto the target rotation (gain 40 1/s, with the angular-velocity feedforward).
    let tool = tool_at(&model, &q);
    let rot_err = rotation_log(&(tgt(t_end).pose.rot * tool.rot.transpose())).norm();
    assert!(rot_err < 1e-4, "orientation error {rot_err} rad");
}

/// The wrist's feedforward cancels the angular velocity the arm gives the tool: with the
/// wrist gain at 0, the tool's angular velocity (finite differences of the forward kinematics
/// along `q̇`) is the target's, whether J1..J3 move at the law's own command or at rates given
/// from outside (the optimal law's plan); against the law's own J1..J3 command while the arm
/// does something else, it is not.
#[test]
fn tailored_wrist_feedforward_cancels_the_arm_rates_it_is_given() {
    let (model, q) = arm();
    let geom = TailoredGeometry::new(&model).unwrap();
    let cfg = TailoredConfig {
        wrist_gain: 0.0,
        ..TailoredConfig::default()
    };
    let gains = KvsGains::linear(25.0);
    let w = Vector3::new(0.3, -0.2, 0.4);
    let tgt = target(
        &tool_at(&model, &q),
        Vector3::new(0.2, -0.1, 0.15),
        Vector3::new(0.1, 0.05, -0.1),
        Vector3::new(0.0, 0.2, -0.1),
        w,
    )(0.0);
    let mut d = Data::new(&model);
    forward_kinematics(&model, &mut d, &q);
    let omega = |qd: &V6| {
        let h = 1e-7;
        let r0 = tool_at(&model, &(q - qd * h)).rot;
        let r1 = tool_at(&model, &(q + qd * h)).rot;
        rotation_log(&(r1 * r0.transpose())) / (2.0 * h)
    };
    let mut own = V6::zeros();
    tailored_law(&model, &d, &geom, &cfg, &gains, &tgt, &q, &mut own);
    assert!((omega(&own) - w).norm() < 1e-6, "{:?}", omega(&own));
    let with_arm = |arm: &Vector3<f64>| {
        let mut qd = V6::zeros();
        tailored_law_with_arm_rates(
            &model,
            &d,
            &geom,
            &cfg,
            &gains,
            &tgt,
            &q,
            Some(arm),
            &mut qd,
        );
        qd
    };
    assert_eq!(with_arm(&Vector3::new(own[0], own[1], own[2])), own);
    let plan = Vector3::new(-0.05, 0.1, 0.02);
    let qd = with_arm(&plan);
    // J1..J3 still report the law's own command.
    assert_eq!(qd.fixed_rows::<3>(0), own.fixed_rows::<3>(0));
    let applied = V6::new(plan.x, plan.y, plan.z, qd[3], qd[4], qd[5]);
    assert!((omega(&applied) - w).norm() < 1e-6, "{:?}", omega(&applied));
    // The law's own wrist rates with the plan's arm rates: off by what the arm differs.
    let wrong = V6::new(plan.x, plan.y, plan.z, own[3], own[4], own[5]);
    assert!((omega(&wrong) - w).norm() > 0.1, "{:?}", omega(&wrong));
}

#[test]
fn dsc_acceleration_is_the_derivative_of_its_velocity() {
    let cfg = DscConfig {
        time_constant: 0.01,
        max_deviation: 10.0,
    };
    let dt = 1e-3;
    let mut dsc = Dsc::<1>::default();
    dsc.anchor(&SVector::zeros(), &SVector::repeat(1.0));
    let cmd = |t: f64| SVector::<f64, 1>::new((3.0 * t).cos());
    let mut q_int = 0.0;
    let mut prev = dsc;
    for k in 0..2000 {
        let t = k as f64 * dt;
        dsc.step(&cfg, dt, &cmd(t), &SVector::repeat(q_int));
        if k > 100 {
            // q̈_d is the acceleration that takes q̇_d from one tick to the next ...
            let fd = (dsc.qd[0] - prev.qd[0]) / dt;
            assert!(
                (fd - dsc.qdd[0]).abs() < 1e-9,
                "t {t}: fd {fd} vs {}",
                dsc.qdd[0]
            );
            // ... and the filter's continuous derivative (u − z)/τ to O(Δt/τ).
            let cont = (cmd(t)[0] - dsc.qd[0]) / cfg.time_constant;
            assert!(
                (cont - fd).abs() < 0.06 * (1.0 + fd.abs()),
                "t {t}: {cont} vs {fd}"
            );
            // After the transient the output lags the command like a first-order filter.
            let lagged = (3.0 * (t - 0.01)).cos() / (1.0f64 + 9e-4).sqrt();
            assert!((dsc.qd[0] - lagged).abs() < 2e-3, "t {t}");
        }
        q_int = dsc.q[0];
        prev = dsc;
    }
    // q_d is the integral of the velocity reference: ∫ cos(3(t − τ)) from q(0) = 0.
    let t = 1999.0 * dt;
    let expect = ((3.0 * (t - 0.01)).sin() - (3.0 * -0.01f64).sin()) / 3.0;
    assert!((dsc.q[0] - expect).abs() < 2e-3, "{} vs {expect}", dsc.q[0]);
}

fn controller(law: Law) -> (Controller<6>, Model<6>, V6) {
    let (model, q0) = arm();
    let cfg = ControllerConfig {
        law,
        ..ControllerConfig::default()
    };
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: mount(),
    };
    (Controller::new(&model, cam, &cfg).unwrap(), model, q0)
}

/// The target 5 cm from the tool, seen by the camera at capture time `tc` when the arm is at `q`.
fn seen(model: &Model<6>, q: &V6, tgt: &Transform, seq: u64, tc: f64) -> CameraObservation {
    let cam = tool_at(model, q).compose(&mount());
    let rel = cam.inverse().compose(tgt);
    CameraObservation {
        source: 0,
        seq,
        capture_time: tc,
        position: rel.trans,
        position_cov: None,
        rotation: Some(rel.rot),
    }
}

/// A kinematic robot that follows the velocity reference exactly, driven by the controller.
fn run_kinematic(
    ctl: &mut Controller<6>,
    model: &Model<6>,
    q: &mut V6,
    tgt: &Transform,
    from: usize,
    ticks: usize,
    vision: bool,
    out: &mut Output<6>,
) {
    let dt = 1e-3;
    let mut history = vec![*q; 0];
    for k in from..from + ticks {
        let t = k as f64 * dt;
        history.push(*q);
        let obs = (vision && k % 33 == 0 && history.len() > 33).then(|| {
            seen(
                model,
                &history[history.len() - 34],
                tgt,
                k as u64,
                t - 0.033,
            )
        });
        let inp = Input {
            t,
            q: *q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: obs.into(),
        };
        ctl.update(&inp, out);
        for i in 0..6 {
            assert!(out.tau[i].is_finite());
            assert!(out.tau[i].abs() <= model.link_torque_limits()[i] * (1.0 + 1e-12));
        }
        *q += out.qd_d * dt;
    }
}

#[test]
fn modes_idle_approach_track_hold_and_safe_stop() {
    let (mut ctl, model, q0) = controller(Law::Tailored(TailoredConfig::default()));
    let mut q = q0;
    let tool0 = tool_at(&model, &q0);
    let tgt = Transform::new(
        rotation_exp(&Vector3::new(0.05, 0.0, 0.05)) * tool0.rot,
        tool0.trans + Vector3::new(0.03, -0.04, 0.02),
    );
    let mut out = Output::default();
    // No vision yet: idle, holding.
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 0, 30, false, &mut out);
    assert_eq!(out.telemetry.mode, Mode::Idle);
    assert!((q - q0).norm() < 1e-6);
    // Vision: approach, then track within 2 s.
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 30, 300, true, &mut out);
    assert_eq!(out.telemetry.mode, Mode::Approach);
    assert_eq!(out.telemetry.law, ActiveLaw::Tailored);
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 330, 2000, true, &mut out);
    assert_eq!(out.telemetry.mode, Mode::Track);
    let tool = tool_at(&model, &q);
    assert!(
        (tool.trans - tgt.trans).norm() < 1e-3,
        "{}",
        (tool.trans - tgt.trans).norm()
    );
    // Vision lost for longer than the estimator's restart_after (1 s): hold.
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 2330, 1200, false, &mut out);
    assert_eq!(out.telemetry.mode, Mode::Hold);
    assert_eq!(out.telemetry.law, ActiveLaw::Hold);
    // Seen again: approach/track.
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 3530, 200, true, &mut out);
    assert!(matches!(out.telemetry.mode, Mode::Approach | Mode::Track));
    // Stale joint data (stamp 10 ms old): safe stop with gravity torque, latched.
    let t = 3.730;
    let stale = Input {
        t,
        q,
        qd: V6::zeros(),
        joint_stamp: t - 0.010,
        vision: Vision::NONE,
    };
    ctl.update(&stale, &mut out);
    assert_eq!(out.telemetry.mode, Mode::SafeStop);
    assert_eq!(out.telemetry.law, ActiveLaw::Gravity);
    let mut d = Data::new(&model);
    let g = *gravity(&model, &mut d, &q);
    assert!((out.tau - g).norm() < 1e-9 * g.norm());
    // Fresh data again: still stopped (holding), until engaged.
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 3731, 50, true, &mut out);
    assert_eq!(out.telemetry.mode, Mode::SafeStop);
    assert_eq!(out.telemetry.law, ActiveLaw::Hold);
    ctl.engage();
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 3781, 50, true, &mut out);
    assert!(matches!(out.telemetry.mode, Mode::Approach | Mode::Track));
    // NaN joints: no panic, safe stop, finite torque.
    let bad = Input {
        t: 3.9,
        q: V6::repeat(f64::NAN),
        qd: V6::zeros(),
        joint_stamp: 3.9,
        vision: Vision::NONE,
    };
    ctl.update(&bad, &mut out);
    assert_eq!(out.telemetry.mode, Mode::SafeStop);
    assert!(out.tau.iter().all(|x| x.is_finite()));
    assert!(out.telemetry.bad_joint_ticks >= 2);
    // Time going backwards is bad data too.
    let back = Input {
        t: 3.0,
        q,
        qd: V6::zeros(),
        joint_stamp: 3.0,
        vision: Vision::NONE,
    };
    ctl.engage();
    ctl.update(&back, &mut out);
    assert_eq!(out.telemetry.mode, Mode::SafeStop);
}

/// Disengaged mid-approach, the arm is brought to its hold point without a step in the velocity
/// reference (the hold blended in over `2 · stop_time`), and stops there.
#[test]
fn a_hold_entered_mid_approach_decelerates_without_a_step() {
    let (mut ctl, model, q0) = controller(Law::Tailored(TailoredConfig::default()));
    let mut q = q0;
    let tool0 = tool_at(&model, &q0);
    let tgt = Transform::new(tool0.rot, tool0.trans + Vector3::new(0.15, -0.1, 0.05));
    let mut out = Output::default();
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 0, 700, true, &mut out);
    assert_eq!(out.telemetry.mode, Mode::Approach);
    let speed = out.qd_d.norm();
    assert!(speed > 0.05, "the arm moves: {speed}");
    let mut prev = out.qd_d;
    let mut largest: f64 = 0.0;
    ctl.disengage();
    for k in 700..1900 {
        let t = k as f64 * 1e-3;
        let inp = Input {
            t,
            q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: Vision::NONE,
        };
        ctl.update(&inp, &mut out);
        assert_eq!(out.telemetry.mode, Mode::Idle);
        largest = largest.max((out.qd_d - prev).norm());
        prev = out.qd_d;
        q += out.qd_d * 1e-3;
    }
    // Switched at once, the reference fell by half the speed within the DSC's 15 ms: 3 % of
    // it per tick. Blended, the largest change per tick is that of a 0.2 s deceleration.
    assert!(largest < 0.01 * speed, "{largest} against {speed}");
    assert!(
        out.qd_d.norm() < 1e-3 * speed,
        "stopped: {}",
        out.qd_d.norm()
    );
}

#[test]
fn generic_law_runs_in_the_controller_too() {
    let (mut ctl, model, q0) = controller(Law::Jacobian(JacobianConfig::default()));
    let mut q = q0;
    let tool0 = tool_at(&model, &q0);
    let tgt = Transform::new(
        rotation_exp(&Vector3::new(0.0, 0.05, 0.05)) * tool0.rot,
        tool0.trans + Vector3::new(0.02, 0.03, -0.02),
    );
    let mut out = Output::default();
    run_kinematic(&mut ctl, &model, &mut q, &tgt, 0, 2500, true, &mut out);
    assert_eq!(out.telemetry.law, ActiveLaw::Jacobian);
    let tool = tool_at(&model, &q);
    assert!((tool.trans - tgt.trans).norm() < 1e-3);
    assert!(rotation_log(&(tgt.rot * tool.rot.transpose())).norm() < 2e-3);
    assert!(out.telemetry.kvs.damping.sigma_min > 0.0);
}

#[test]
fn velocity_and_position_limits_shape_the_reference() {
    let (mut ctl, model, _) = controller(Law::Tailored(TailoredConfig::default()));
    // J1 2.5° below its upper limit: the hold law would push it up; the damper stops it.
    let up = model.joint(0).limits.upper;
    let q = V6::new(up - 2.5f64.to_radians(), 0.3, -0.2, 0.2, -0.9, 0.1);
    let mut out = Output::default();
    let tool = tool_at(&model, &q);
    // A target far to the side makes J1 want to turn up at full speed.
    let tgt = Transform::new(
        tool.rot,
        tool.trans + tool.rot * Vector3::zeros() + Vector3::new(0.0, 0.6, 0.0),
    );
    let mut qq = q;
    for k in 0..600 {
        let t = k as f64 * 1e-3;
        let obs = (k % 33 == 0).then(|| seen(&model, &qq, &tgt, k as u64, t));
        ctl.update(
            &Input {
                t,
                q: qq,
                qd: out.qd_d,
                joint_stamp: t,
                vision: obs.into(),
            },
            &mut out,
        );
        qq += out.qd_d * 1e-3;
        let v = model.velocity_limits();
        for i in 0..6 {
            assert!(out.qd_d[i].abs() <= v[i] * 0.9 + 1e-9, "joint {i} velocity");
        }
        assert!(
            qq[0] <= up - 2f64.to_radians() + 1e-3,
            "J1 crossed its stop margin"
        );
    }
    assert!(out.telemetry.position_limited & 1 == 1 || qq[0] < up - 2.4f64.to_radians());
}

#[test]
fn bad_configuration_is_named() {
    let (model, _) = arm();
    let cam = CameraMount::Fixed(Transform::IDENTITY);
    let mut cfg = ControllerConfig::default();
    cfg.dsc.time_constant = 0.0;
    match Controller::new(&model, cam, &cfg) {
        Err(ControllerError::Config(kvs_core::FieldError { field, .. })) => {
            assert_eq!(field, "dsc.time_constant")
        }
        other => panic!("{other:?}"),
    }
    // The generic law needs the camera on the robot.
    let cfg = ControllerConfig {
        law: Law::Jacobian(JacobianConfig::default()),
        ..ControllerConfig::default()
    };
    assert!(matches!(
        Controller::new(&model, cam, &cfg),
        Err(ControllerError::Config(kvs_core::FieldError {
            field: "law",
            ..
        }))
    ));
    // The tailored law needs six joints with a spherical wrist.
    let planar = presets::planar2();
    assert!(matches!(
        Controller::new(&planar, cam, &ControllerConfig::default()),
        Err(ControllerError::Wrist(_))
    ));
}

#[test]
fn toml_round_trip_defaults_and_errors() {
    let cfg = ControllerConfig::default();
    let text = cfg.to_toml();
    assert_eq!(ControllerConfig::from_toml(&text).unwrap(), cfg);
    // Every key is optional.
    assert_eq!(ControllerConfig::from_toml("").unwrap(), cfg);
    let partial = r#"
        lead = 0.01
        [law]
        kind = "jacobian"
        features = "position"
        [gains]
        position = [1.0, 1.0, 0.3]
        frame = "target"
        switching = { kind = "linear" }
        [rdc.law]
        kind = "pid"
        kp = 400.0
        kd = 40.0
        ki = 0.0
        integral_limit = 0.1
    "#;
    let c = ControllerConfig::from_toml(partial).unwrap();
    assert_eq!(c.lead, 0.01);
    assert!(matches!(c.law, Law::Jacobian(j) if j.features == kvs_core::kvs::FeatureSet::Position));
    assert_eq!(c.gains.frame, GainFrame::Target);
    assert!(matches!(c.rdc.law, RdcLaw::Pid { kp, .. } if kp == 400.0));
    // Unknown keys, wrong types and out-of-range values are errors that say where.
    let e = ControllerConfig::from_toml("[dsc]\ntime_constnt = 0.01").unwrap_err();
    assert!(e.to_string().contains("time_constnt"), "{e}");
    let e = ControllerConfig::from_toml("[dsc]\ntime_constant = \"fast\"").unwrap_err();
    assert!(e.to_string().contains("time_constant"), "{e}");
    let e = ControllerConfig::from_toml("[modes]\ntrack_exit = 0.001").unwrap_err();
    assert!(e.to_string().contains("modes.track_exit"), "{e}");
    // In the law's own table too, for every kind (the optimal law's took any key silently).
    for kind in ["jacobian", "tailored", "pose", "optimal"] {
        if kind == "optimal" && !cfg!(feature = "qp") {
            continue;
        }
        let text = format!("[law]\nkind = \"{kind}\"\nwrist_gian = 30.0");
        let e = ControllerConfig::from_toml(&text).unwrap_err();
        assert!(e.to_string().contains("wrist_gian"), "{kind}: {e}");
    }
}

#[test]
fn generic_law_drives_the_planar_two_link_arm_onto_a_point_target() {
    // N = 2, position features only, no orientation: the generic law (3) is not tied to six
    // joints. The sensor looks along the second link (camera z = tool x) like the planar
    // scenario's PSD.
    let model = presets::planar2();
    let mount = Transform {
        rot: rpy_to_matrix([0.0, core::f64::consts::FRAC_PI_2, 0.0]),
        trans: Vector3::zeros(),
    };
    let mut cfg = ControllerConfig {
        law: Law::Jacobian(JacobianConfig {
            features: kvs_core::kvs::FeatureSet::Position,
            ..JacobianConfig::default()
        }),
        ..ControllerConfig::default()
    };
    cfg.vsdc.orientation = None;
    cfg.vsdc.model = kvs_core::vsdc::MotionModel::ConstantVelocity { accel_psd: 0.01 };
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount,
    };
    let mut ctl = Controller::new(&model, cam, &cfg).unwrap();
    let mut q = SVector::<f64, 2>::new(0.3, 1.2);
    let tool_at2 = |q: &SVector<f64, 2>| {
        let mut d = Data::new(&model);
        forward_kinematics(&model, &mut d, q);
        frame_pose(&model, &d, FrameId::Tool)
    };
    let target = tool_at2(&q).trans + Vector3::new(0.04, -0.05, 0.0);
    let mut out = Output::<2>::default();
    let mut hist = Vec::new();
    for k in 0..3000usize {
        let t = k as f64 * 1e-3;
        hist.push(q);
        let vision = (k >= 33 && k % 33 == 0).then(|| {
            let c = tool_at2(&hist[k - 33]).compose(&mount);
            CameraObservation {
                source: 0,
                seq: k as u64,
                capture_time: t - 0.033,
                position: c.inverse().transform_point(&target),
                position_cov: None,
                rotation: None,
            }
        });
        ctl.update(
            &Input {
                t,
                q,
                qd: out.qd_d,
                joint_stamp: t,
                vision: vision.into(),
            },
            &mut out,
        );
        q += out.qd_d * 1e-3;
    }
    assert_eq!(out.telemetry.law, ActiveLaw::Jacobian);
    let e = (tool_at2(&q).trans - target).norm();
    assert!(e < 1e-3, "planar tool {e} m from the target");
    assert_eq!(out.telemetry.kvs.damping.rank, 2);
}

/// The controller is held by value (no allocation): its size is part of the API. The figures in
/// the module docs; this fails when a change grows it by more than 5 %.
#[test]
fn the_controller_size_is_what_the_docs_say() {
    let size = std::mem::size_of::<Controller<6>>();
    eprintln!("Controller<6>: {size} bytes");
    let documented = if cfg!(feature = "qp") {
        279_672
    } else {
        177_976
    };
    assert!(
        size as f64 <= documented as f64 * 1.05,
        "Controller<6> is {size} bytes, the docs say {documented}"
    );
}

/// One home per default: the estimator's default is what the controller's default runs.
#[test]
fn the_estimator_default_is_what_the_controller_default_runs() {
    assert_eq!(
        ControllerConfig::default().vsdc,
        kvs_core::vsdc::VsdcConfig::default()
    );
}

/// The references' rigid-body torque `RNEA(q, q̇, q̈_d)` (what the reference asks of the
/// drives before any feedback) stays within `limits.reference_torque_fraction` of each limit
/// — or, where the bias at zero acceleration is beyond that share, no further out than the
/// bias — when a tracked target jumps 0.4 m to the side (the estimate restarts there, and the
/// approach's first command steps every joint; the engagement ramp does not soften it). With
/// the fraction 0 (off) the same run asks for more than that share: the bound is the
/// scaling's.
#[test]
fn the_references_torque_stays_within_its_share_of_the_limits() {
    let run = |fraction: f64| -> (f64, f64) {
        let (model, q0) = arm();
        let mut cfg = ControllerConfig::default();
        cfg.limits.reference_torque_fraction = fraction;
        let cam = CameraMount::EyeInHand {
            frame: FrameId::Tool,
            mount: mount(),
        };
        let mut ctl = Controller::new(&model, cam, &cfg).unwrap();
        let mut data = Data::new(&model);
        let lim = model.link_torque_limits();
        let tool = tool_at(&model, &q0);
        let near = Transform::new(tool.rot, tool.trans + Vector3::new(0.0, 0.02, 0.0));
        let far = Transform::new(tool.rot, tool.trans + Vector3::new(0.0, 0.4, 0.0));
        let (mut q, mut qd) = (q0, V6::zeros());
        let mut out = Output::default();
        let (mut worst, mut least_scale) = (0.0f64, 1.0f64);
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let tgt = if k < 2000 { &near } else { &far };
            let obs = (k % 33 == 0).then(|| seen(&model, &q, tgt, k as u64, t));
            let inp = Input {
                t,
                q,
                qd,
                joint_stamp: t,
                vision: obs.into(),
            };
            ctl.update(&inp, &mut out);
            let bias = *kvs_core::dynamics::rnea(&model, &mut data, &q, &qd, &V6::zeros());
            let tau = *kvs_core::dynamics::rnea(&model, &mut data, &q, &qd, &out.qdd_d);
            for j in 0..6 {
                // How far past its share (or past the bias, where that is beyond it) the
                // reference's torque goes, in units of the limit.
                let share = (fraction.max(0.8) * lim[j]).max(bias[j].abs());
                worst = worst.max((tau[j].abs() - share) / lim[j]);
            }
            least_scale = least_scale.min(out.telemetry.reference_scale);
            // A kinematic arm on the reference.
            qd = out.qd_d;
            q += qd * 1e-3;
        }
        (worst, least_scale)
    };
    let (worst, least) = run(0.8);
    assert!(least < 0.5, "the step was scaled: smallest factor {least}");
    assert!(worst <= 1e-9, "beyond the share by {worst} of a limit");
    let (worst_off, least_off) = run(0.0);
    eprintln!("on: smallest factor {least:.3}, beyond the share {worst:.1e}; off: beyond {worst_off:.3} of a limit");
    assert_eq!(least_off, 1.0);
    assert!(
        worst_off > 0.1,
        "off, the step asks more than 0.8 of a limit: {worst_off}"
    );
}
