//! Every kvs-core algorithm on the tick path allocates nothing (counting global allocator).

use kvs::core::camera::Pinhole;
use kvs::core::dynamics::{
    aba, coriolis_matrix, coriolis_torque, crba, gravity, nonlinear_effects, rnea,
};
use kvs::core::imaging::{damped_pinv, pixel_interaction, pose_interaction, DampingSchedule};
use kvs::core::kinematics::{forward_kinematics, frame_pose, jacobian, jacobian_dot_times_qdot};
use kvs::core::nalgebra::Matrix3;
use kvs::core::nalgebra::{SVector, Vector3};
use kvs::core::presets::m16ib;
use kvs::core::reduced::freeze_tail;
use kvs::core::vsdc::{CameraMount, CameraObservation, TargetSample, Vsdc, VsdcConfig};
use kvs::core::wrist::{ArmBranch, ArmWrist};
use kvs::core::{Data, FrameId, Model, Transform};

#[global_allocator]
static GLOBAL: kvs_testkit::CountingAllocator = kvs_testkit::CountingAllocator;

fn allocs() -> u64 {
    kvs_testkit::thread_allocations()
}

#[test]
fn tick_path_algorithms_do_not_allocate() {
    let model = m16ib();
    let aw = ArmWrist::new(&model).unwrap();
    let mut d = Data::new(&model);
    let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.3, -0.2, 0.4, 0.5, -0.6]);
    let qd = SVector::<f64, 6>::from_element(0.3);
    let qdd = SVector::<f64, 6>::from_element(-0.7);
    let before = allocs();
    let mut sink = 0.0;
    for _ in 0..100 {
        forward_kinematics(&model, &mut d, &q);
        sink += frame_pose(&model, &d, FrameId::Tool).trans.x;
        sink += jacobian(&model, &d, FrameId::Tool)[(0, 0)];
        sink += jacobian_dot_times_qdot(&model, &mut d, &q, &qd, FrameId::Tool)[0];
        let tau = *rnea(&model, &mut d, &q, &qd, &qdd);
        sink += gravity(&model, &mut d, &q)[1];
        sink += nonlinear_effects(&model, &mut d, &q, &qd)[1];
        sink += coriolis_torque(&model, &mut d, &q, &qd)[1];
        sink += crba(&model, &mut d, &q)[(1, 1)];
        sink += coriolis_matrix(&model, &mut d, &q, &qd)[(1, 2)];
        sink += aba(&model, &mut d, &q, &qd, &tau)[0];
        let q3 = aw
            .inverse_position(&model, &Vector3::new(1.0, 0.1, 1.2), ArmBranch::FRONT_UP)
            .unwrap();
        sink += aw.wrist_jacobian(&model, &q3)[(0, 0)];
        let r1 = aw.arm_rotation(&model, &q3);
        sink += aw.wrist_angles(&r1, &r1, &[0.0; 3]).q[0];
        let reduced: Model<3> = freeze_tail(&model, &[q[3], q[4], q[5]]).unwrap();
        sink += reduced.link(2).inertia.mass;
    }
    let after = allocs();
    assert!(sink.is_finite());
    assert_eq!(after - before, 0, "allocations on the tick path");

    // VSDC (built before counting): 2000 ticks with a measurement every 33 ticks, 33 ms late,
    // plus the blind-reckoning prediction and the imaging helpers.
    let mount = Transform::from_xyz_rpy([0.0, 0.0, 0.05], [0.0; 3]);
    let mut vsdc: Vsdc<6> = Vsdc::new(
        VsdcConfig::oscillator(),
        CameraMount::EyeInHand {
            frame: FrameId::Tool,
            mount,
        },
    )
    .unwrap();
    let mut plan = [TargetSample::default(); 34];
    let cam = Pinhole::vga(1.0).unwrap();
    let before = allocs();
    for k in 0..2000u64 {
        let t = k as f64 * 1e-3;
        let o = (k >= 33 && k % 33 == 0).then(|| CameraObservation {
            source: 0,
            seq: k,
            capture_time: t - 0.033,
            position: Vector3::new(0.01 * (t * 3.0).sin(), 0.0, 0.6),
            position_cov: None,
            rotation: Some(Matrix3::identity()),
        });
        let e = vsdc.step(&model, &mut d, t, &q, o.as_ref());
        sink += e.position.x;
        if o.is_some() {
            vsdc.estimator().predict_trajectory(1e-3, &mut plan);
            sink += plan[33].position.x;
        }
    }
    let p = Vector3::new(0.1, 0.05, 0.7);
    sink += pixel_interaction(&cam, &p)[(0, 0)];
    sink += pose_interaction(&Transform::from_translation(p))[(0, 0)];
    let (pinv, rep) = damped_pinv(
        &jacobian(&model, &d, FrameId::Tool),
        &DampingSchedule::default(),
    );
    sink += pinv[(0, 0)] + rep.lambda;
    let after = allocs();
    assert!(sink.is_finite());
    assert_eq!(vsdc.estimator().estimate().counters.fused, 60);
    assert_eq!(after - before, 0, "allocations in VSDC / imaging");
}

/// The M-16iB preset with a 0.15 m TCP and an eye-in-hand camera behind it.
fn arm_with_camera() -> (Model<6>, Transform, CameraMount) {
    let flange = *m16ib().tool();
    let model = m16ib()
        .with_tool(flange.compose(&Transform::from_translation(Vector3::new(0.0, 0.0, 0.15))))
        .unwrap();
    let mount = Transform::from_xyz_rpy([0.1, 0.0, -0.15], [0.0, 0.3, 0.0]);
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount,
    };
    (model, mount, cam)
}

/// A start configuration, the tool pose there, and a static target a few cm from it.
fn start_and_target(model: &Model<6>) -> (SVector<f64, 6>, Transform, Transform) {
    let mut d = Data::new(model);
    let q0 = SVector::<f64, 6>::from_column_slice(&[0.1, 0.3, -0.2, 0.2, -0.9, 0.1]);
    forward_kinematics(model, &mut d, &q0);
    let tool = frame_pose(model, &d, FrameId::Tool);
    let tgt = Transform::new(tool.rot, tool.trans + Vector3::new(0.03, -0.02, 0.02));
    (q0, tool, tgt)
}

#[test]
fn controller_tick_does_not_allocate() {
    use kvs::core::controller::{Controller, ControllerConfig, Input, Law, Mode, Output};
    use kvs::core::kvs::JacobianConfig;
    // Both laws, both RDC variants, through approach, track, vision loss (hold) and a stale
    // joint sample (safe stop), built before counting.
    let (model, mount, cam) = arm_with_camera();
    let mut ctls = Vec::new();
    for law in [
        Law::Tailored(Default::default()),
        Law::Jacobian(JacobianConfig::default()),
    ] {
        let mut cfg = ControllerConfig {
            law,
            ..ControllerConfig::default()
        };
        ctls.push(Controller::new(&model, cam, &cfg).unwrap());
        cfg.rdc.law = kvs::core::rdc::RdcLaw::Pid {
            kp: 400.0,
            kd: 40.0,
            ki: 10.0,
            integral_limit: 0.1,
        };
        ctls.push(Controller::new(&model, cam, &cfg).unwrap());
    }
    let (q0, tool, tgt) = start_and_target(&model);
    let mut out = Output::default();
    let mut modes = Vec::with_capacity(16);
    let before = allocs();
    for ctl in ctls.iter_mut() {
        let mut q = q0;
        for k in 0..3000u64 {
            let t = k as f64 * 1e-3;
            let vision = ((33..1500).contains(&k) && k % 33 == 0).then(|| {
                let rel = tool.compose(&mount).inverse().compose(&tgt);
                CameraObservation {
                    source: 0,
                    seq: k,
                    capture_time: t - 0.033,
                    position: rel.trans,
                    position_cov: None,
                    rotation: Some(rel.rot),
                }
            });
            let stamp = if k == 2990 { t - 0.05 } else { t };
            ctl.update(
                &Input {
                    t,
                    q,
                    qd: out.qd_d,
                    joint_stamp: stamp,
                    vision: vision.into(),
                },
                &mut out,
            );
            q += out.qd_d * 1e-3;
            if modes.last() != Some(&out.telemetry.mode) && modes.len() < modes.capacity() {
                modes.push(out.telemetry.mode);
            }
        }
    }
    let after = allocs();
    assert_eq!(after - before, 0, "allocations in Controller::update");
    for m in [Mode::Idle, Mode::Approach, Mode::Hold, Mode::SafeStop] {
        assert!(modes.contains(&m), "{m:?} not visited: {modes:?}");
    }
}

#[cfg(feature = "qp")]
#[test]
fn optimal_law_tick_does_not_allocate() {
    use kvs::core::controller::{ActiveLaw, Controller, ControllerConfig, Input, Law, Output};
    use kvs::core::optimal::{solve_request, OptimalConfig};
    use kvs::core::qp::QpPlanner;
    // The tick of the optimal law builds a plan request at each fused measurement (prediction,
    // wrist-point IK, the frozen J1..J3 model) and follows the plan with the feedback (13):
    // no allocation. The solve happens outside the tick (it is the worker's job) and is not
    // counted.
    let (model, mount, cam) = arm_with_camera();
    let optimal = OptimalConfig::default();
    let cfg = ControllerConfig {
        law: Law::Optimal {
            tailored: Default::default(),
            optimal,
        },
        ..ControllerConfig::default()
    };
    let mut ctl = Controller::new(&model, cam, &cfg).unwrap();
    let mut planner = QpPlanner::<3>::new(optimal.qp).unwrap();
    let mut d = Data::new(&model);
    let (q0, _, tgt) = start_and_target(&model);
    let mut out = Output::default();
    let mut q = q0;
    let mut history = Vec::with_capacity(2600);
    let (mut counted, mut solved, mut optimal_ticks) = (0u64, 0usize, 0usize);
    for k in 0..2500u64 {
        let t = k as f64 * 1e-3;
        history.push(q);
        let vision = (k >= 33 && k % 33 == 0).then(|| {
            // What the camera saw 33 ms ago, from where it was then.
            forward_kinematics(&model, &mut d, &history[k as usize - 33]);
            let cam = frame_pose(&model, &d, FrameId::Tool).compose(&mount);
            let rel = cam.inverse().compose(&tgt);
            CameraObservation {
                source: 0,
                seq: k,
                capture_time: t - 0.033,
                position: rel.trans,
                position_cov: None,
                rotation: Some(rel.rot),
            }
        });
        let inp = Input {
            t,
            q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: vision.into(),
        };
        let before = allocs();
        ctl.update(&inp, &mut out);
        counted += allocs() - before;
        if out.telemetry.law == ActiveLaw::Optimal {
            optimal_ticks += 1;
        }
        if let Some(req) = ctl.take_plan_request() {
            let reply = solve_request(&mut planner, &req).unwrap();
            ctl.submit_plan(&reply).unwrap();
            solved += 1;
        }
        q += out.qd_d * 1e-3;
    }
    assert_eq!(counted, 0, "allocations in the optimal law's ticks");
    assert!(solved > 35, "{solved} plans");
    assert!(optimal_ticks > 1000);
    assert_eq!(out.telemetry.plans[1] as usize, solved);
}
