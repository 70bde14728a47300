//! The search (`SearchConfig`): engaged without an estimate, the eye-in-hand camera turns
//! toward the watch point — the configured one before the target was ever seen, where it was
//! last seen after — with the tool held where it was; a target that comes into view is
//! approached from there without a step in the velocity reference; off, or disengaged, the arm
//! holds still. A kinematic arm (it follows the velocity reference exactly).

mod common;

use kvs_core::controller::{
    ActiveLaw, Controller, ControllerConfig, Input, Mode, Output, SearchConfig, Vision,
};
use kvs_core::kinematics::{forward_kinematics, frame_pose};
use kvs_core::nalgebra::{SVector, Vector3};
use kvs_core::spatial::{rpy_to_matrix, Transform};
use kvs_core::vsdc::{CameraMount, CameraObservation};
use kvs_core::{Data, FrameId, Model};

type V6 = SVector<f64, 6>;

/// The lens's half angle (deg): the camera sees the target on the tool (51° off its axis).
const LENS: f64 = 60.0;

fn mount() -> Transform {
    Transform {
        rot: rpy_to_matrix([0.0, 0.3, 0.0]),
        trans: Vector3::new(0.1, 0.0, -0.15),
    }
}

fn poses(model: &Model<6>, q: &V6) -> (Transform, Transform) {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q);
    let tool = frame_pose(model, &d, FrameId::Tool);
    (tool, tool.compose(&mount()))
}

/// Angle (rad) between the camera's optical axis and its line of sight to `p`.
fn off_axis(cam: &Transform, p: &Vector3<f64>) -> f64 {
    let b = (p - cam.trans).normalize();
    cam.rot.column(2).dot(&b).clamp(-1.0, 1.0).acos()
}

fn controller(search: SearchConfig, auto_engage: bool) -> (Controller<6>, Model<6>, V6) {
    let (model, q0) = common::arm();
    let mut cfg = ControllerConfig {
        search,
        ..ControllerConfig::default()
    };
    cfg.modes.auto_engage = auto_engage;
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: mount(),
    };
    (Controller::new(&model, cam, &cfg).unwrap(), model, q0)
}

/// A point `d` m from the camera at `q`, `angle` rad off its optical axis (turned about the
/// camera's x axis).
fn point_off_axis(model: &Model<6>, q: &V6, d: f64, angle: f64) -> Vector3<f64> {
    let (_, cam) = poses(model, q);
    let local = Vector3::new(0.0, -angle.sin(), angle.cos()) * d;
    cam.rot * local + cam.trans
}

/// What the camera at `q` sees of a target at `tgt` (captured now, no latency), if it is within
/// `half_angle` of the optical axis.
fn seen(model: &Model<6>, q: &V6, tgt: &Transform, seq: u64, t: f64, half_angle: f64) -> Vision {
    let (_, cam) = poses(model, q);
    if off_axis(&cam, &tgt.trans) > half_angle {
        return Vision::NONE;
    }
    let rel = cam.inverse().compose(tgt);
    Some(CameraObservation {
        source: 0,
        seq,
        capture_time: t,
        position: rel.trans,
        position_cov: None,
        rotation: Some(rel.rot),
    })
    .into()
}

struct Run {
    largest_step: f64,
    laws: Vec<ActiveLaw>,
}

/// Ticks `from..to` of a kinematic arm; vision from `tgt` through a 60° (half angle) lens,
/// every 33rd tick, when given.
fn run(
    ctl: &mut Controller<6>,
    model: &Model<6>,
    q: &mut V6,
    tgt: Option<&Transform>,
    (from, to): (usize, usize),
    out: &mut Output<6>,
) -> Run {
    let mut r = Run {
        largest_step: 0.0,
        laws: Vec::new(),
    };
    let mut prev = out.qd_d;
    for k in from..to {
        let t = k as f64 * 1e-3;
        let vision = match tgt {
            Some(p) if k % 33 == 0 => seen(model, q, p, k as u64, t, LENS.to_radians()),
            _ => Vision::NONE,
        };
        let inp = Input {
            t,
            q: *q,
            qd: out.qd_d,
            joint_stamp: t,
            vision,
        };
        ctl.update(&inp, out);
        for i in 0..6 {
            assert!(out.tau[i].is_finite());
            assert!(out.tau[i].abs() <= model.link_torque_limits()[i] * (1.0 + 1e-12));
        }
        r.largest_step = r.largest_step.max((out.qd_d - prev).norm());
        prev = out.qd_d;
        r.laws.push(out.telemetry.law);
        *q += out.qd_d * 1e-3;
    }
    r
}

fn on() -> SearchConfig {
    SearchConfig {
        enabled: true,
        ..SearchConfig::default()
    }
}

#[test]
fn never_seen_the_camera_turns_to_the_watch_point_and_the_tool_stays() {
    let (model, q0) = common::arm();
    let watch = point_off_axis(&model, &q0, 0.8, 60f64.to_radians());
    let cfg = SearchConfig {
        watch_point: Some([watch.x, watch.y, watch.z]),
        ..on()
    };
    let (mut ctl, model, mut q) = controller(cfg, true);
    let mut out = Output::default();
    let (tool0, cam0) = poses(&model, &q0);
    let r = run(&mut ctl, &model, &mut q, None, (0, 4000), &mut out);
    let (tool, cam) = poses(&model, &q);
    eprintln!(
        "off axis {:.1} -> {:.2} deg; tool moved {:.2} mm; largest step {:.2e} rad/s",
        off_axis(&cam0, &watch).to_degrees(),
        off_axis(&cam, &watch).to_degrees(),
        (tool.trans - tool0.trans).norm() * 1e3,
        r.largest_step
    );
    assert!(off_axis(&cam, &watch) < 1f64.to_radians());
    assert!((tool.trans - tool0.trans).norm() < 5e-3);
    assert_eq!(out.telemetry.mode, Mode::Idle);
    assert_eq!(out.telemetry.law, ActiveLaw::Search);
    // A turn at 0.6 rad/s at most, blended in: no step a drive would feel.
    assert!(r.largest_step < 5e-3, "{}", r.largest_step);
}

#[test]
fn off_disengaged_or_without_a_watch_point_the_arm_holds_still() {
    let (model, q0) = common::arm();
    let watch = point_off_axis(&model, &q0, 0.8, 60f64.to_radians());
    let with_point = SearchConfig {
        watch_point: Some([watch.x, watch.y, watch.z]),
        ..on()
    };
    let off = SearchConfig {
        enabled: false,
        ..with_point
    };
    for (cfg, auto) in [(off, true), (with_point, false), (on(), true)] {
        let (mut ctl, model, mut q) = controller(cfg, auto);
        let mut out = Output::default();
        let r = run(&mut ctl, &model, &mut q, None, (0, 2000), &mut out);
        assert!((q - q0).norm() < 1e-9, "{cfg:?} auto {auto}: moved");
        assert!(r.laws.iter().all(|l| *l == ActiveLaw::Hold));
    }
}

#[test]
fn a_target_that_comes_into_view_while_searching_is_approached_without_a_step() {
    let (model, q0) = common::arm();
    // Out of the lens at the start (75° off), at the watch point's bearing, 0.3 m away.
    let p = point_off_axis(&model, &q0, 0.3, 75f64.to_radians());
    let (tool0, _) = poses(&model, &q0);
    let tgt = Transform::new(tool0.rot, p);
    let cfg = SearchConfig {
        watch_point: Some([p.x, p.y, p.z]),
        ..on()
    };
    let (mut ctl, model, mut q) = controller(cfg, true);
    let mut out = Output::default();
    let r = run(&mut ctl, &model, &mut q, Some(&tgt), (0, 6000), &mut out);
    let first_law = r.laws.iter().position(|l| *l == ActiveLaw::Tailored);
    let searched = r.laws.iter().filter(|l| **l == ActiveLaw::Search).count();
    let (tool, _) = poses(&model, &q);
    eprintln!(
        "searched {searched} ticks, the law from tick {first_law:?}; error {:.2} mm; largest step {:.2e} rad/s",
        (tool.trans - p).norm() * 1e3,
        r.largest_step
    );
    assert!(searched > 100);
    assert!(first_law.is_some_and(|k| k > 100));
    assert_eq!(out.telemetry.mode, Mode::Track);
    assert!((tool.trans - p).norm() < 2e-3);
    assert!(r.largest_step < 0.05, "{}", r.largest_step);
}

#[test]
fn lost_after_tracking_the_camera_turns_back_to_where_the_target_was_last_seen() {
    let (model, q0) = common::arm();
    let (tool0, _) = poses(&model, &q0);
    // 0.2 m out along the optical axis: in view from the start.
    let p = point_off_axis(&model, &q0, 0.2, 0.0);
    let tgt = Transform::new(tool0.rot, p);
    let (mut ctl, model, mut q) = controller(on(), true);
    let mut out = Output::default();
    run(&mut ctl, &model, &mut q, Some(&tgt), (0, 2500), &mut out);
    assert_eq!(out.telemetry.mode, Mode::Track);
    // Disengaged, the arm is jogged away by hand for 1.5 s (the driver follows the jog, not
    // the controller), out of the camera's view; engaged again, no estimate is left.
    ctl.disengage();
    let jog = V6::new(0.6, 0.0, 0.0, 0.0, 0.3, 0.0) / 1.5;
    for k in 2500..4000 {
        let t = k as f64 * 1e-3;
        let vision = seen(&model, &q, &tgt, k as u64, t, LENS.to_radians());
        let inp = Input {
            t,
            q,
            qd: jog,
            joint_stamp: t,
            vision,
        };
        ctl.update(&inp, &mut out);
        q += jog * 1e-3;
    }
    let (_, cam) = poses(&model, &q);
    let before = off_axis(&cam, &p);
    assert!(before > LENS.to_radians(), "{}", before.to_degrees());
    ctl.engage();
    // The search turns the camera back toward where the target was last seen.
    let r = run(&mut ctl, &model, &mut q, Some(&tgt), (4000, 9000), &mut out);
    let searched = r.laws.iter().filter(|l| **l == ActiveLaw::Search).count();
    let (tool, _) = poses(&model, &q);
    eprintln!(
        "{:.1} deg off axis; searched {searched} ticks; back to {:.2} mm, mode {:?}",
        before.to_degrees(),
        (tool.trans - p).norm() * 1e3,
        out.telemetry.mode
    );
    assert!(searched > 100);
    assert_eq!(out.telemetry.mode, Mode::Track);
    assert!((tool.trans - p).norm() < 2e-3);
}

#[test]
fn a_watch_point_that_is_not_finite_is_named() {
    let (model, _) = common::arm();
    let cfg = ControllerConfig {
        search: SearchConfig {
            watch_point: Some([0.0, f64::NAN, 1.0]),
            ..on()
        },
        ..ControllerConfig::default()
    };
    let cam = CameraMount::EyeInHand {
        frame: FrameId::Tool,
        mount: mount(),
    };
    let e = Controller::new(&model, cam, &cfg).unwrap_err();
    assert!(e.to_string().contains("search.watch_point"), "{e}");
    let bad = SearchConfig {
        max_rate: 0.0,
        ..on()
    };
    assert!(bad.validate().is_err());
}
