//! Faulty and hostile inputs through `Controller` (no processes), 10,000 ticks each: the torque
//! is finite and within the limits on every tick, and the mode is what a careful engineer
//! expects — a sensor fault safe-stops (latched until engage), a bad measurement is rejected
//! with its reason and never reaches the estimate, another source cannot blind the camera.

mod support;

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::prelude::*;
use kvs_core::vsdc::{Event, Rejection, Status};
use kvs_core::Fault;
use support::{seen, setup, DT, V6};

const TICKS: usize = 10_000;

/// Runs the kinematic loop for `TICKS`; `corrupt(k, input)` may change each tick's input.
/// Checks the torque on every tick and returns the outputs of every tick.
fn drive(
    ctl: &mut Controller<6>,
    model: &Model<6>,
    tgt: &Transform,
    q0: V6,
    mut corrupt: impl FnMut(usize, &mut Input<6>),
    mut each: impl FnMut(usize, &Output<6>, &mut Controller<6>),
) {
    let limits = model.link_torque_limits();
    let mut q = q0;
    let mut history: Vec<V6> = Vec::with_capacity(TICKS);
    let mut out = Output::default();
    for k in 0..TICKS {
        let t = k as f64 * DT;
        history.push(q);
        let vision =
            (k % 33 == 0 && history.len() > 33).then(|| seen(model, &history[k - 33], tgt, k));
        let mut inp = Input {
            t,
            q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: vision.into(),
        };
        corrupt(k, &mut inp);
        ctl.update(&inp, &mut out);
        for j in 0..6 {
            assert!(
                out.tau[j].is_finite(),
                "tick {k}: torque {j} = {}",
                out.tau[j]
            );
            assert!(
                out.tau[j].abs() <= limits[j] * (1.0 + 1e-12),
                "tick {k}: |torque {j}| = {} over {}",
                out.tau[j].abs(),
                limits[j]
            );
            assert!(out.q_d[j].is_finite() && out.qd_d[j].is_finite());
        }
        each(k, &out, ctl);
        q += out.qd_d * DT;
    }
}

/// One corrupted joint sample at tick 3000; the operator engages again at tick 3500.
fn single_bad_joint_tick(bad: impl Fn(&mut Input<6>), fault: Fault) {
    let (mut ctl, model, q0, tgt) = setup();
    let mut seen_fault = false;
    let mut final_dist = f64::INFINITY;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            if k == 3000 {
                bad(inp);
            }
        },
        |k, out, ctl| {
            let tel = &out.telemetry;
            if k == 3000 {
                assert_eq!(tel.mode, Mode::SafeStop, "tick {k}");
                assert_eq!(tel.fault, Some(fault));
                seen_fault = true;
            }
            if (3000..3500).contains(&k) {
                assert_eq!(tel.mode, Mode::SafeStop, "latched until engage, tick {k}");
                // Stopping: the references decelerate to rest, never chase the bad sample.
                assert!(
                    out.qd_d.norm() < 1.0,
                    "tick {k}: |qd_d| = {}",
                    out.qd_d.norm()
                );
            }
            if k == 3499 {
                ctl.engage();
            }
            if k == TICKS - 1 {
                final_dist = tel.position_error.norm();
            }
        },
    );
    assert!(seen_fault);
    assert!(
        final_dist < 2e-3,
        "tracking again after engage: {final_dist} m"
    );
}

#[test]
fn one_implausible_joint_position_safe_stops() {
    single_bad_joint_tick(|inp| inp.q[1] = 1e6, Fault::ImplausibleJoints);
}

#[test]
fn one_huge_finite_joint_position_safe_stops() {
    single_bad_joint_tick(|inp| inp.q[2] = 1e200, Fault::ImplausibleJoints);
}

#[test]
fn one_huge_joint_velocity_safe_stops() {
    single_bad_joint_tick(|inp| inp.qd[0] = 1e300, Fault::ImplausibleJoints);
}

#[test]
fn a_joint_jump_within_the_limits_safe_stops() {
    // 0.5 rad in 1 ms: within the position limits, but no joint moves that fast.
    single_bad_joint_tick(|inp| inp.q[0] += 0.5, Fault::ImplausibleJoints);
}

#[test]
fn non_finite_joints_safe_stop() {
    single_bad_joint_tick(|inp| inp.qd[4] = f64::NAN, Fault::NonFiniteJoints);
    single_bad_joint_tick(|inp| inp.q[5] = f64::INFINITY, Fault::NonFiniteJoints);
}

/// A measurement corrupted by `bad` every 33 ticks from tick 2000 on (the real ones keep
/// coming too, every other vision period); each corrupted one is rejected for `why`.
fn bad_measurements(bad: impl Fn(&mut CameraObservation), why: Rejection) {
    let (mut ctl, model, q0, tgt) = setup();
    let mut rejected = 0u64;
    let mut final_dist = f64::INFINITY;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            if k >= 2000 && (k / 33) % 2 == 0 {
                for v in inp.vision.iter_mut() {
                    bad(v);
                }
            }
        },
        |k, out, _| {
            let tel = &out.telemetry;
            if let Event::Rejected(r) = tel.vision_event {
                if k >= 2000 {
                    assert_eq!(r, why, "tick {k}");
                    rejected += 1;
                }
            }
            let e = out.estimate.unwrap();
            assert!(e.position.iter().all(|x| x.is_finite() && x.abs() < 10.0));
            if k > 2000 {
                assert_ne!(tel.mode, Mode::SafeStop);
                assert_eq!(
                    e.status,
                    Status::Tracking,
                    "tick {k}: the real frames keep coming"
                );
            }
            if k == TICKS - 1 {
                final_dist = tel.position_error.norm();
                let i = why as usize;
                assert_eq!(e.counters.rejected[i], rejected, "counted by reason");
            }
        },
    );
    assert!(rejected >= 100, "{rejected}");
    assert!(final_dist < 2e-3, "still tracking: {final_dist} m");
}

#[test]
fn nan_and_infinite_measurements_are_rejected() {
    bad_measurements(|v| v.position.x = f64::NAN, Rejection::NonFinite);
    bad_measurements(|v| v.position.z = f64::NEG_INFINITY, Rejection::NonFinite);
}

#[test]
fn future_and_far_past_captures_are_rejected() {
    bad_measurements(|v| v.capture_time += 1.0, Rejection::Future);
    bad_measurements(|v| v.capture_time -= 1.0, Rejection::TooOld);
}

#[test]
fn non_rotations_are_rejected() {
    // One column scaled by 1.5: not orthonormal.
    bad_measurements(
        |v| {
            let mut r = v.rotation.unwrap();
            r.set_column(0, &(r.column(0) * 1.5));
            v.rotation = Some(r);
        },
        Rejection::BadRotation,
    );
    // A reflection (det −1).
    bad_measurements(
        |v| {
            v.rotation =
                Some(v.rotation.unwrap() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)))
        },
        Rejection::BadRotation,
    );
}

#[test]
fn slightly_non_orthonormal_rotations_are_repaired_and_fused() {
    let (mut ctl, model, q0, tgt) = setup();
    let mut fused = 0;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |_, inp| {
            for v in inp.vision.iter_mut() {
                let mut r = v.rotation.unwrap();
                r[(0, 0)] += 1e-3;
                v.rotation = Some(r);
            }
        },
        |k, out, _| {
            if out.telemetry.vision_event == Event::Fused {
                fused += 1;
            }
            if k == TICKS - 1 {
                assert!(out.telemetry.position_error.norm() < 2e-3);
                assert!(out.telemetry.orientation_error < 0.01);
            }
        },
    );
    assert!(fused > 250, "{fused}");
}

#[test]
fn positions_beyond_the_working_range_are_rejected() {
    bad_measurements(|v| v.position *= 1e300, Rejection::OutOfRange);
    bad_measurements(|v| v.position.z = 50.0, Rejection::OutOfRange);
}

#[test]
fn duplicates_and_replays_are_rejected() {
    // The corrupted frames repeat the previous frame's sequence number and capture time.
    let (mut ctl, model, q0, tgt) = setup();
    let mut last: Option<CameraObservation> = None;
    let mut rejected = 0;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            let first = inp.vision.iter().next().copied();
            if let Some(v) = first {
                if k >= 2000 && (k / 33) % 2 == 0 {
                    inp.vision = last.into();
                }
                last = Some(v);
            }
        },
        |k, out, _| {
            if let Event::Rejected(r) = out.telemetry.vision_event {
                assert_eq!(r, Rejection::Duplicate, "tick {k}");
                rejected += 1;
            }
            if k > 2000 {
                assert_eq!(out.estimate.unwrap().status, Status::Tracking);
            }
        },
    );
    assert!(rejected >= 100, "{rejected}");
}

/// Regression: one message with a high sequence number from another source blinded the real
/// camera for the rest of the run (one sequence number was kept across all sources).
#[test]
fn a_high_sequence_number_on_another_source_does_not_blind_the_camera() {
    let (mut ctl, model, q0, tgt) = setup();
    let mut fused_after = 0;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            if k == 2001 {
                // A stray message: another source, a huge sequence number, a plausible pose.
                let mut v = seen(&model, &inp.q, &tgt, k);
                v.source = 7;
                v.seq = u64::MAX - 1;
                inp.vision = v.into();
            }
        },
        |k, out, _| {
            if k > 2001 && out.telemetry.vision_event == Event::Fused {
                fused_after += 1;
            }
            if k > 2100 {
                assert_eq!(out.estimate.unwrap().status, Status::Tracking, "tick {k}");
            }
        },
    );
    // Every real frame after it is fused: (10000 − 2002) / 33.
    assert!(fused_after >= 240, "{fused_after}");
}

#[test]
fn a_restarted_camera_is_taken_again() {
    // From tick 5000 the camera's numbering starts again from 1 (a restarted vision process).
    let (mut ctl, model, q0, tgt) = setup();
    let mut fused_after = 0;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            for v in inp.vision.iter_mut() {
                if k >= 5000 {
                    v.seq = (k - 5000) as u64 / 33 + 1;
                }
            }
        },
        |k, out, _| {
            if k >= 5000 && out.telemetry.vision_event == Event::Fused {
                fused_after += 1;
            }
            if k >= 5000 {
                assert!(
                    !matches!(out.telemetry.vision_event, Event::Rejected(_)),
                    "tick {k}: {:?}",
                    out.telemetry.vision_event
                );
            }
        },
    );
    assert!(fused_after >= 150, "{fused_after}");
}

#[test]
fn two_cameras_are_both_fused() {
    two_cameras(0.033);
}

/// The second camera 66 ms late: its frames arrive after later captures of the first one and
/// are fused in their place (not rejected as out of order).
#[test]
fn a_later_second_camera_is_fused_in_capture_order() {
    two_cameras(0.066);
}

/// A second eye-in-hand camera at the same mount, its own numbering, delivering half a period
/// after the first with `latency`.
fn two_cameras(latency: f64) {
    let (mut ctl, model, q0, tgt) = setup();
    let mut history: Vec<V6> = Vec::new();
    let mut fused = [0u32; 2];
    let mut q = q0;
    let mut out = Output::default();
    let mut last_fused = 0u64;
    for k in 0..TICKS {
        let t = k as f64 * DT;
        history.push(q);
        let vision = if k % 33 == 0 && k > 33 {
            Some(seen(&model, &history[k - 33], &tgt, k))
        } else if k % 33 == 16 && k > 100 {
            let lag = (latency / DT).round() as usize;
            let mut v = seen(&model, &history[k - lag], &tgt, k);
            v.capture_time = (k - lag) as f64 * DT;
            v.source = 1;
            v.seq = 1_000_000 + k as u64;
            Some(v)
        } else {
            None
        };
        let source = vision.map(|v| v.source as usize);
        let inp = Input {
            t,
            q,
            qd: out.qd_d,
            joint_stamp: t,
            vision: vision.into(),
        };
        ctl.update(&inp, &mut out);
        let e = out.estimate.unwrap();
        assert_eq!(e.counters.rejected[3], 0, "tick {k}: nothing out of order");
        let c = e.counters.fused;
        if let (Some(s), true) = (source, c > last_fused) {
            fused[s] += 1;
        }
        last_fused = c;
        q += out.qd_d * DT;
    }
    assert!(fused[0] > 250 && fused[1] > 250, "{fused:?}");
    assert!(out.telemetry.position_error.norm() < 2e-3);
}

/// Regression: `tau > lim` is false for NaN, so a NaN torque passed the limits.
#[test]
fn the_torque_limits_never_pass_a_non_finite_torque() {
    use kvs_core::nalgebra::SVector;
    use kvs_core::rdc::clip_torque;
    let limits = [4.0, 4.0, 2.0];
    let mut tau = SVector::<f64, 3>::new(f64::NAN, f64::INFINITY, -1.0);
    let c = clip_torque(&mut tau, &limits, 1.0);
    assert_eq!(tau, SVector::<f64, 3>::new(0.0, 0.0, -1.0));
    assert_eq!(c.non_finite, 2);
    let mut tau = SVector::<f64, 3>::new(f64::NEG_INFINITY, 5.0, 1.0);
    let c = clip_torque(&mut tau, &limits, 0.5);
    assert_eq!(tau, SVector::<f64, 3>::new(0.0, 2.0, 1.0));
    assert_eq!((c.non_finite, c.joints_clipped), (1, 2));
}

/// A host stall: the joint samples stop being fresh for `stall` seconds from tick 3000 (their
/// stamp frozen), then come back. Returns (the modes seen during the stall, the final error).
fn stall(stall: f64, tolerance: f64) -> (Vec<Mode>, f64, u64) {
    let mut cfg = ControllerConfig::default();
    cfg.modes.stale_tolerance = tolerance;
    let (mut ctl, model, q0, tgt) = support::setup_with(&cfg);
    let ticks = (stall / DT).round() as usize;
    let mut modes = Vec::new();
    let mut last_tau = None;
    let mut err = f64::INFINITY;
    let mut ridden = 0;
    drive(
        &mut ctl,
        &model,
        &tgt,
        q0,
        |k, inp| {
            if (3000..3000 + ticks).contains(&k) {
                inp.joint_stamp = 2999.0 * DT;
            }
        },
        |k, out, _| {
            let tel = &out.telemetry;
            if tel.fault.is_none() && tel.mode != Mode::SafeStop {
                last_tau = Some(out.tau);
            } else if tel.fault == Some(Fault::StaleJoints) && tel.mode != Mode::SafeStop {
                assert_eq!(
                    Some(out.tau),
                    last_tau,
                    "tick {k}: the last good command again"
                );
            }
            if (3000..3000 + ticks).contains(&k) {
                modes.push(tel.mode);
            }
            if k == TICKS - 1 {
                err = out.telemetry.position_error.norm();
                ridden = out.telemetry.faults.stale_ridden;
            }
        },
    );
    (modes, err, ridden)
}

#[test]
fn a_short_host_stall_is_ridden_through_a_long_one_safe_stops() {
    // Within the tolerance: no safe stop, tracking goes on.
    let (modes, err, ridden) = stall(0.02, 0.05);
    assert!(modes.iter().all(|m| *m != Mode::SafeStop), "{modes:?}");
    assert!(err < 2e-3, "{err}");
    assert!(ridden >= 14, "{ridden}");
    // Beyond it: safe stop once the last good sample is older than the tolerance, latched.
    let (modes, _, _) = stall(0.1, 0.05);
    // The stamp is frozen at tick 2999: the samples are fresh for the 5 ms timeout (to tick
    // 3003 or 3004, by rounding), ridden through for 50 ms after that last good tick, then the
    // safe stop latches.
    let first = modes.iter().position(|m| *m == Mode::SafeStop).unwrap();
    assert!((53..=56).contains(&first), "{first}: {modes:?}");
    assert!(modes[first..].iter().all(|m| *m == Mode::SafeStop));
    // Without a tolerance (the default): the first stale sample safe-stops.
    let (modes, _, ridden) = stall(0.02, 0.0);
    assert!(
        modes[5..].iter().all(|m| *m == Mode::SafeStop) && ridden == 0,
        "{modes:?}"
    );
}
