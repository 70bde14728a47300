//! A kinematic closed loop for controller tests: the M-16iB-like arm following `q̇_d` exactly,
//! an eye-in-hand camera 33 ms late at 30 Hz, and a still target near the tool.

// Each test binary uses a part of it.
#![allow(dead_code)]

use kvs_core::kinematics::{forward_kinematics, frame_pose};
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::prelude::*;
use kvs_core::so3::rotation_exp;
use kvs_core::spatial::rpy_to_matrix;

pub type V6 = SVector<f64, 6>;
pub const DT: f64 = 1e-3;

pub fn mount() -> Transform {
    Transform {
        rot: rpy_to_matrix([0.0, 0.3, 0.0]),
        trans: Vector3::new(0.1, 0.0, -0.15),
    }
}

pub fn tool_at(model: &Model<6>, q: &V6) -> Transform {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q);
    frame_pose(model, &d, FrameId::Tool)
}

/// A tailored-law controller (`cfg`) on the M-16iB-like arm, its start configuration and a
/// still target a few centimetres from its tool.
pub fn setup_with(cfg: &ControllerConfig) -> (Controller<6>, Model<6>, V6, Transform) {
    let flange = *presets::m16ib().tool();
    let tcp = flange.compose(&Transform::from_translation(Vector3::new(0.0, 0.0, 0.15)));
    let model = presets::m16ib().with_tool(tcp).unwrap();
    let q0 = V6::new(0.1, 0.3, -0.2, 0.2, -0.9, 0.1);
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: mount(),
    };
    let ctl = Controller::new(&model, cam, cfg).unwrap();
    let tool0 = tool_at(&model, &q0);
    let tgt = Transform::new(
        rotation_exp(&Vector3::new(0.05, 0.0, 0.05)) * tool0.rot,
        tool0.trans + Vector3::new(0.03, -0.04, 0.02),
    );
    (ctl, model, q0, tgt)
}

pub fn setup() -> (Controller<6>, Model<6>, V6, Transform) {
    setup_with(&ControllerConfig::default())
}

/// What the camera reports at tick `k` when the arm was at `q_capture` 33 ms before.
pub fn seen(model: &Model<6>, q_capture: &V6, tgt: &Transform, k: usize) -> CameraObservation {
    let cam = tool_at(model, q_capture).compose(&mount());
    let rel = cam.inverse().compose(tgt);
    CameraObservation {
        source: 0,
        seq: k as u64,
        capture_time: k as f64 * DT - 0.033,
        position: rel.trans,
        position_cov: None,
        rotation: Some(rel.rot),
    }
}

/// Drives the kinematic arm for `ticks` from tick `from`, with a measurement every 33 ticks;
/// `history` is the joint history (one entry per tick).
pub fn run(
    ctl: &mut Controller<6>,
    model: &Model<6>,
    q: &mut V6,
    history: &mut Vec<V6>,
    tgt: &Transform,
    from: usize,
    ticks: usize,
    out: &mut Output<6>,
) {
    for k in from..from + ticks {
        let t = k as f64 * DT;
        history.push(*q);
        let vision =
            (k % 33 == 0 && history.len() > 33).then(|| seen(model, &history[k - 33], tgt, k));
        let inp = Input {
            t,
            q: *q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: vision.into(),
        };
        ctl.update(&inp, out);
        *q += out.qd_d * DT;
    }
}
