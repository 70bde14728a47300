//! VSDC estimator: latency compensation against closed forms, parameter estimation, rejection
//! of bad measurements without losing state, dropout behaviour, the blind-reckoning prediction,
//! and the eye-in-hand transform at capture time.

mod common;

use kvs_core::kinematics::{forward_kinematics, frame_pose};
use kvs_core::nalgebra::{Matrix3, SVector, Vector3};
use kvs_core::vsdc::{
    BaseObservation, CameraMount, CameraObservation, Event, MotionModel, OrientationConfig,
    Rejection, Status, TargetEstimator, TargetSample, Vsdc, VsdcConfig,
};
use kvs_core::{presets, Data, FrameId, Transform};

const DT: f64 = 1e-3;

fn obs(seq: u64, t: f64, p: Vector3<f64>) -> BaseObservation {
    BaseObservation {
        source: 0,
        seq,
        capture_time: t,
        position: p,
        position_cov: Matrix3::from_diagonal_element(1e-6),
        rotation: None,
    }
}

/// Deterministic pseudo-noise in [-1, 1].
fn noise(k: u64) -> f64 {
    let mut z = k
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z as f64 / u64::MAX as f64) * 2.0 - 1.0
}

/// Runs an estimator at 1 kHz against `truth(t)`, with 30 Hz captures `latency` late and
/// uniform noise of half-width `amp`; returns the RMS error over `t ≥ from`.
fn run(
    est: &mut TargetEstimator,
    truth: impl Fn(f64) -> Vector3<f64>,
    latency: f64,
    amp: f64,
    secs: f64,
    from: f64,
) -> f64 {
    let period = 1.0 / 30.0;
    let mut pending: Vec<BaseObservation> = Vec::new();
    let mut next_capture = 0.0;
    let mut seq = 0;
    let (mut s, mut n) = (0.0, 0);
    let ticks = (secs / DT) as usize;
    for k in 0..=ticks {
        let t = k as f64 * DT;
        if t + 1e-9 >= next_capture {
            let mut p = truth(t);
            for a in 0..3 {
                p[a] += amp * noise(seq * 3 + a as u64);
            }
            pending.push(obs(seq, t, p));
            seq += 1;
            next_capture += period;
        }
        est.predict(t);
        if let Some(i) = pending
            .iter()
            .position(|o| o.capture_time + latency <= t + 1e-9)
        {
            let o = pending.remove(i);
            est.update(&o);
        }
        if t >= from {
            let e = est.estimate();
            s += (e.position - truth(t)).norm_squared();
            n += 1;
        }
    }
    (s / n as f64).sqrt()
}

fn cv_config() -> VsdcConfig {
    VsdcConfig {
        model: MotionModel::ConstantVelocity { accel_psd: 1e-4 },
        orientation: None,
        ..VsdcConfig::oscillator()
    }
}

#[test]
fn constant_velocity_target_is_compensated_exactly_for_latency() {
    // Exact measurements of a constant-velocity target, 33 ms late: the latency-compensated
    // estimate converges to the true *current* position; the held measurement lags by v·latency.
    let v = Vector3::new(0.3, -0.2, 0.1);
    let truth = |t: f64| Vector3::new(1.0, 0.2, 1.0) + v * t;
    let mut est = TargetEstimator::new(cv_config()).unwrap();
    let rms = run(&mut est, truth, 0.033, 0.0, 3.0, 2.0);
    assert!(rms < 1e-5, "rms {rms}");
    assert!((est.estimate().velocity - v).norm() < 1e-4);
    assert_eq!(est.estimate().status, Status::Tracking);
}

#[test]
fn oscillator_model_estimates_frequency_and_beats_constant_velocity() {
    let (w, zeta, amp): (f64, f64, f64) = (3.1, 0.01, 0.3);
    let truth = |t: f64| {
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let e = (-zeta * w * t).exp();
        Vector3::new(1.2, 0.1 + amp * e * (wd * t).cos(), 1.6)
    };
    let mut osc = TargetEstimator::new(VsdcConfig {
        orientation: None,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    let rms_osc = run(&mut osc, truth, 0.033, 1e-3, 12.0, 4.0);
    let e = osc.estimate();
    assert!(
        (e.oscillator[1][0] - w).abs() < 0.02 * w,
        "omega {:?}",
        e.oscillator
    );
    let mut cv = TargetEstimator::new(VsdcConfig {
        model: MotionModel::ConstantVelocity { accel_psd: 2.0 },
        orientation: None,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    let rms_cv = run(&mut cv, truth, 0.033, 1e-3, 12.0, 4.0);
    assert!(rms_osc < 1.5e-3, "oscillator rms {rms_osc}");
    assert!(
        rms_osc * 2.0 < rms_cv,
        "oscillator {rms_osc} vs cv {rms_cv}"
    );
}

#[test]
fn bad_measurements_are_rejected_counted_and_change_nothing() {
    let mut est = TargetEstimator::new(cv_config()).unwrap();
    est.predict(0.0);
    assert_eq!(
        est.update(&obs(0, 0.0, Vector3::new(1.0, 0.0, 1.0))),
        Event::Initialized
    );
    est.predict(0.05);
    assert_eq!(
        est.update(&obs(1, 0.02, Vector3::new(1.0, 0.0, 1.0))),
        Event::Fused
    );
    est.predict(0.06);
    let before = est.estimate();
    let cases = [
        (obs(2, f64::NAN, Vector3::zeros()), Rejection::NonFinite),
        (
            obs(2, 0.055, Vector3::new(f64::INFINITY, 0.0, 0.0)),
            Rejection::NonFinite,
        ),
        (obs(2, 0.07, Vector3::new(1.0, 0.0, 1.0)), Rejection::Future),
        (
            obs(1, 0.03, Vector3::new(1.0, 0.0, 1.0)),
            Rejection::Duplicate,
        ),
        (
            obs(2, 0.02, Vector3::new(1.0, 0.0, 1.0)),
            Rejection::Duplicate,
        ),
        (
            obs(2, 0.01, Vector3::new(1.0, 0.0, 1.0)),
            Rejection::OutOfOrder,
        ),
        (obs(2, -0.5, Vector3::new(1.0, 0.0, 1.0)), Rejection::TooOld),
        (
            obs(2, 0.05, Vector3::new(1.5, 0.0, 1.0)),
            Rejection::Outlier,
        ),
    ];
    for (o, why) in cases {
        assert_eq!(est.update(&o), Event::Rejected(why), "{o:?}");
        let after = est.estimate();
        assert_eq!(after.position, before.position);
        assert_eq!(after.position_var, before.position_var);
        assert_eq!(after.event, Event::Rejected(why));
    }
    let c = est.estimate().counters;
    assert_eq!(c.rejected, [2, 1, 2, 1, 1, 1, 0, 0]);
    assert_eq!(c.fused, 2);
    // A good one still fuses afterwards.
    assert_eq!(
        est.update(&obs(2, 0.05, Vector3::new(1.0, 0.0, 1.0))),
        Event::Fused
    );
}

#[test]
fn dropout_grows_covariance_reports_staleness_and_restarts_cleanly() {
    let cfg = cv_config();
    let mut est = TargetEstimator::new(cfg).unwrap();
    let truth = |t: f64| Vector3::new(1.0 + 0.1 * t, 0.0, 1.0);
    run(&mut est, truth, 0.033, 0.0, 1.0, 0.5);
    let e0 = est.estimate();
    assert_eq!(e0.status, Status::Tracking);
    let mut last_var = e0.position_var.x;
    let mut t = e0.t;
    let mut seen = [false; 2];
    while t < e0.t + 1.5 {
        t += DT;
        est.predict(t);
        let e = est.estimate();
        assert!(e.position_var.x >= last_var);
        last_var = e.position_var.x;
        match e.status {
            Status::Coasting => seen[0] = true,
            Status::Lost => seen[1] = true,
            _ => {}
        }
        // Keeps predicting along the estimated velocity.
        assert!((e.position - truth(t)).norm() < 1e-3);
    }
    assert!(seen[0] && seen[1]);
    assert!(est.estimate().staleness > cfg.restart_after);
    // The target reappeared elsewhere: the next measurement restarts the filter.
    let p = Vector3::new(0.5, 0.5, 0.5);
    assert_eq!(est.update(&obs(1000, t - 0.03, p)), Event::Initialized);
    let e = est.estimate();
    assert_eq!(e.status, Status::Tracking);
    assert!((e.position - p).norm() < 1e-9);
    assert_eq!(e.counters.restarts, 2);
}

/// A 30 Hz camera 90 ms late (the `random` family's cameras go to 100 ms): between its frames
/// the capture is up to 123 ms old, past `stale_after`, but frames arrive — the status stays
/// Tracking. When they stop it is Coasting `stale_after` after the last one arrived, and Lost
/// once that one's capture is `restart_after` old.
#[test]
fn a_late_camera_is_tracking_between_its_frames_and_coasting_when_they_stop() {
    let cfg = cv_config();
    assert!(0.090 + 1.0 / 30.0 > cfg.stale_after);
    let mut est = TargetEstimator::new(cfg).unwrap();
    let truth = |t: f64| Vector3::new(1.0 + 0.1 * t, 0.0, 1.0);
    let (latency, period) = (0.090, 1.0 / 30.0);
    let mut seq = 0;
    let mut last_arrival = f64::NEG_INFINITY;
    let mut last_capture = f64::NEG_INFINITY;
    let mut next_capture = 0.0;
    for k in 0..4000 {
        let t = k as f64 * DT;
        est.predict(t);
        // Frames until 2 s, then none.
        if t < 2.0 && t >= next_capture + latency - 1e-9 {
            seq += 1;
            assert_ne!(
                est.update(&obs(seq, next_capture, truth(next_capture))),
                Event::Rejected(Rejection::Outlier)
            );
            (last_arrival, last_capture) = (t, next_capture);
            next_capture += period;
        }
        let e = est.estimate();
        if seq < 3 {
            continue;
        }
        let want = if t - last_capture > cfg.restart_after {
            Status::Lost
        } else if t - last_arrival > cfg.stale_after + 1e-9 {
            Status::Coasting
        } else {
            Status::Tracking
        };
        assert_eq!(e.status, want, "t = {t:.3}");
        assert!((e.staleness - (t - last_capture)).abs() < 1e-9);
    }
    assert_eq!(est.estimate().status, Status::Lost);
}

#[test]
fn after_a_gap_a_measurement_where_the_prediction_says_is_fused_not_restarted() {
    // A blackout longer than `restart_after`: the filter is Lost, but the target is where the
    // coasted prediction says, so the next measurement is fused and the estimate keeps its
    // velocity (a restart would start it at rest).
    let cfg = cv_config();
    let mut est = TargetEstimator::new(cfg).unwrap();
    let truth = |t: f64| Vector3::new(1.0 + 0.1 * t, 0.0, 1.0);
    run(&mut est, truth, 0.033, 0.0, 1.0, 0.5);
    let mut t = est.estimate().t;
    let end = t + cfg.restart_after + 0.2;
    while t < end {
        t += DT;
        est.predict(t);
    }
    assert_eq!(est.estimate().status, Status::Lost);
    let restarts = est.estimate().counters.restarts;
    assert_eq!(
        est.update(&obs(2000, t - 0.03, truth(t - 0.03))),
        Event::Fused
    );
    let e = est.estimate();
    assert_eq!(e.status, Status::Tracking);
    assert_eq!(e.counters.restarts, restarts);
    assert!(
        (e.velocity.x - 0.1).abs() < 0.02,
        "velocity {}",
        e.velocity.x
    );
}

#[test]
fn repeated_outliers_mean_the_target_moved_and_restart_the_filter() {
    let cfg = cv_config();
    let mut est = TargetEstimator::new(cfg).unwrap();
    run(
        &mut est,
        |_| Vector3::new(1.0, 0.0, 1.0),
        0.0,
        0.0,
        0.5,
        0.0,
    );
    let mut t = est.estimate().t;
    let jumped = Vector3::new(1.3, 0.0, 1.0);
    let mut events = Vec::new();
    for k in 0..=cfg.max_outliers {
        t += 1.0 / 30.0;
        est.predict(t);
        events.push(est.update(&obs(100 + u64::from(k), t, jumped)));
    }
    assert!(events[..cfg.max_outliers as usize]
        .iter()
        .all(|e| *e == Event::Rejected(Rejection::Outlier)));
    assert_eq!(*events.last().unwrap(), Event::Initialized);
    assert!((est.estimate().position - jumped).norm() < 1e-9);
}

#[test]
fn predicted_trajectory_matches_the_estimator_own_prediction() {
    let mut est = TargetEstimator::new(VsdcConfig {
        orientation: None,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    let truth = |t: f64| Vector3::new(1.0, 0.2 * (3.0 * t).sin(), 1.5);
    run(&mut est, truth, 0.033, 0.0, 3.0, 2.0);
    let mut plan = [TargetSample::default(); 34];
    est.predict_trajectory(DT, &mut plan);
    assert_eq!(plan[0].position, est.estimate().position);
    let mut copy = est;
    for (i, s) in plan.iter().enumerate().skip(1) {
        copy.predict(est.estimate().t + i as f64 * DT);
        let e = copy.estimate();
        assert!((s.position - e.position).norm() < 1e-9, "step {i}");
        assert!((s.velocity - e.velocity).norm() < 1e-9);
        assert!((s.t - e.t).abs() < 1e-12);
    }
    // And the prediction is close to the truth over the vision period.
    for s in &plan {
        assert!((s.position - truth(s.t)).norm() < 2e-3);
    }
}

/// Runs an estimator on noise-free, 33 ms late, 30 Hz orientation measurements of `rot` for
/// `ticks` ms; returns the final estimate and the RMS orientation error over the second half.
fn run_orientation(
    cfg: VsdcConfig,
    rot: &dyn Fn(f64) -> Matrix3<f64>,
    ticks: usize,
) -> (kvs_core::vsdc::Estimate, f64) {
    let mut est = TargetEstimator::new(cfg).unwrap();
    let period = 1.0 / 30.0;
    let mut seq = 0;
    let (mut se, mut n) = (0.0, 0.0);
    for k in 0..ticks {
        let t = k as f64 * DT;
        est.predict(t);
        let tc = (t - 0.033).max(0.0);
        if t >= 0.033 && ((tc / period).fract() < DT / period) {
            est.update(&BaseObservation {
                rotation: Some(rot(tc)),
                ..obs(seq, tc, Vector3::new(1.0, 0.0, 1.0))
            });
            seq += 1;
        }
        if k > ticks / 2 {
            let e = est.estimate();
            se +=
                kvs_core::imaging::rotation_log(&(e.rotation * rot(t).transpose())).norm_squared();
            n += 1.0;
        }
    }
    (est.estimate(), (se / n).sqrt())
}

fn with_swing(swing: Option<MotionModel>) -> VsdcConfig {
    VsdcConfig {
        model: MotionModel::ConstantVelocity { accel_psd: 1e-4 },
        orientation: Some(OrientationConfig {
            swing,
            ..OrientationConfig::default()
        }),
        ..VsdcConfig::oscillator()
    }
}

#[test]
fn orientation_with_constant_angular_velocity_is_tracked() {
    let w = Vector3::new(0.0, 0.0, 0.4);
    let r0 = kvs_core::spatial::rpy_to_matrix([0.1, -0.2, 0.3]);
    let rot = |t: f64| kvs_core::imaging::rotation_exp(&(w * t)) * r0;
    // The SO(3) error-state filter, and the chart filter with a constant-velocity model, which
    // has to re-centre its chart four times over the 1.2 rad turned here.
    for swing in [
        None,
        Some(MotionModel::ConstantVelocity { accel_psd: 1e-4 }),
    ] {
        let (e, _) = run_orientation(with_swing(swing), &rot, 3000);
        let err = kvs_core::imaging::rotation_log(&(e.rotation * rot(e.t).transpose())).norm();
        let tol = if swing.is_none() { 1e-4 } else { 2e-3 };
        assert!(err < tol, "{swing:?}: orientation error {err}");
        assert!(
            (e.angular_velocity - w).norm() < 10.0 * tol,
            "{swing:?}: {:?}",
            e.angular_velocity
        );
    }
}

#[test]
fn swinging_orientation_is_followed_by_the_chart_oscillator() {
    // A workpiece swinging ±0.3 rad about x at 3 rad/s (a hanging pendulum), with a slow spin.
    let r0 = kvs_core::spatial::rpy_to_matrix([0.0, -1.5, 0.0]);
    let rot = |t: f64| {
        let th = 0.3 * (3.0 * t).cos();
        kvs_core::spatial::axis_angle(&Vector3::x(), th)
            * kvs_core::spatial::axis_angle(&Vector3::z(), 0.05 * t)
            * r0
    };
    let (_, rms_cv) = run_orientation(with_swing(None), &rot, 8000);
    let (_, rms_osc) = run_orientation(with_swing(Some(OrientationConfig::SWING)), &rot, 8000);
    // The constant-angular-velocity model lags a 0.9 rad/s swing by degrees over the 33 ms + one
    // period it must predict; the oscillator learns the swing and follows it.
    assert!(
        rms_osc < 0.2 * rms_cv,
        "oscillator {rms_osc} vs CV {rms_cv} rad"
    );
    assert!(rms_osc < 1e-3, "oscillator {rms_osc} rad");
}

#[test]
fn eye_in_hand_uses_the_camera_pose_at_capture_time() {
    let model = presets::m16ib();
    let mut data = Data::new(&model);
    let mount = Transform::from_xyz_rpy([0.0, 0.08, 0.05], [0.0, 0.0, 0.2]);
    let mut vsdc: Vsdc<6> = Vsdc::new(
        VsdcConfig {
            model: MotionModel::ConstantVelocity { accel_psd: 1e-4 },
            ..VsdcConfig::oscillator()
        },
        CameraMount::EyeInHand {
            frame: FrameId::Tool,
            mount,
        },
    )
    .unwrap();
    // The robot moves; a still target is observed from the camera pose at capture time.
    let q_at = |t: f64| SVector::<f64, 6>::from_fn(|i, _| 0.2 * (i as f64 + 1.0) * (2.0 * t).sin());
    let target = Vector3::new(1.4, 0.1, 1.0);
    let r_target = Matrix3::identity();
    let mut capture_pose = None;
    let mut last = None;
    for k in 0..200 {
        let t = k as f64 * DT;
        let q = q_at(t);
        let mut o = None;
        if k == 120 {
            let (tc, cam) = capture_pose.unwrap();
            let cam: Transform = cam;
            let inv = cam.inverse();
            o = Some(CameraObservation {
                source: 0,
                seq: 1,
                capture_time: tc,
                position: inv.transform_point(&target),
                rotation: Some(inv.rot * r_target),
                position_cov: None,
            });
        }
        if k == 87 {
            // Capture between ticks (t = 86.5 ms): the history interpolates the joints.
            let tc = 0.0865;
            let qc = q_at(tc);
            forward_kinematics(&model, &mut data, &qc);
            capture_pose = Some((tc, frame_pose(&model, &data, FrameId::Tool).compose(&mount)));
        }
        last = Some(vsdc.step(&model, &mut data, t, &q, o.as_ref()));
    }
    let e = last.unwrap();
    assert_eq!(e.counters.fused, 1);
    // Interpolating q linearly over 1 ms on a smooth path: error ≪ 1 mm.
    assert!(
        (e.position - target).norm() < 1e-4,
        "{:?}",
        e.position - target
    );
    // The same measurement moved with the camera pose *now* would be far off.
    let now_cam = vsdc.camera_pose_at(&model, &mut data, 0.199).unwrap();
    let (_, cap_cam) = capture_pose.unwrap();
    let wrong = now_cam.transform_point(&cap_cam.inverse().transform_point(&target));
    assert!((wrong - target).norm() > 0.05);
    // Too old for the history (capacity 256 ticks): rejected as such.
    let o = CameraObservation {
        source: 0,
        seq: 2,
        capture_time: -1.0,
        position: Vector3::new(0.0, 0.0, 1.0),
        rotation: None,
        position_cov: None,
    };
    assert_eq!(vsdc.to_base(&model, &mut data, &o), Err(Rejection::TooOld));
}

/// The measurement's covariance turns with the camera whole (a tilted camera's depth noise is
/// correlated across the base axes, not only its diagonal), a detector's own covariance replaces
/// the configured one, and a covariance that is not symmetric positive definite is refused.
#[test]
fn the_camera_covariance_is_carried_to_the_base_whole() {
    let model = presets::m16ib();
    let mut data = Data::new(&model);
    let tilt = Transform::from_xyz_rpy([0.0, 0.0, 0.0], [0.9, 0.0, 0.3]);
    let mut vsdc: Vsdc<6> = Vsdc::new(
        VsdcConfig {
            meas_pos_std: [2e-3, 2e-3, 8e-3],
            ..VsdcConfig::oscillator()
        },
        CameraMount::Fixed(tilt),
    )
    .unwrap();
    let q = SVector::<f64, 6>::zeros();
    vsdc.step(&model, &mut data, 0.0, &q, None);
    let mut o = CameraObservation {
        source: 0,
        seq: 1,
        capture_time: 0.0,
        position: Vector3::new(0.0, 0.0, 1.0),
        rotation: None,
        position_cov: None,
    };
    let r = tilt.rot;
    let configured = Matrix3::from_diagonal(&Vector3::new(4e-6, 4e-6, 64e-6));
    let b = vsdc.to_base(&model, &mut data, &o).unwrap();
    let expected = r * configured * r.transpose();
    assert!(
        (b.position_cov - expected).amax() < 1e-15,
        "{}",
        b.position_cov
    );
    assert!(expected[(1, 2)].abs() > 1e-5, "correlated across base axes");
    // A detector's covariance (here: depth 10x the image axes, and correlated) is used instead,
    // with the camera pose's own error added (it knows only the image).
    let own = Matrix3::new(1e-6, 2e-7, 0.0, 2e-7, 1e-6, 0.0, 0.0, 0.0, 1e-4);
    o.position_cov = Some(own);
    let b = vsdc.to_base(&model, &mut data, &o).unwrap();
    let pose = VsdcConfig::oscillator().camera_pose_std.powi(2);
    let want = r * own * r.transpose() + Matrix3::identity() * pose;
    assert!((b.position_cov - want).amax() < 1e-15);
    for bad in [
        Matrix3::new(1e-6, 5e-7, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6), // not symmetric
        Matrix3::from_diagonal(&Vector3::new(1e-6, -1e-6, 1e-6)),      // not positive
        Matrix3::new(1e-6, 2e-6, 0.0, 2e-6, 1e-6, 0.0, 0.0, 0.0, 1e-6), // indefinite
        Matrix3::from_diagonal(&Vector3::new(1e-6, f64::NAN, 1e-6)),
    ] {
        o.position_cov = Some(bad);
        assert_eq!(
            vsdc.to_base(&model, &mut data, &o),
            Err(Rejection::NonFinite),
            "{bad}"
        );
        let e = vsdc.step(&model, &mut data, 1e-3, &q, Some(&o));
        assert_eq!(e.event, Event::Rejected(Rejection::NonFinite));
    }
}

#[test]
fn configuration_errors_name_the_field() {
    let bad = [
        (
            VsdcConfig {
                meas_pos_std: [1e-3, 0.0, 1e-3],
                ..VsdcConfig::oscillator()
            },
            "meas_pos_std",
        ),
        (
            VsdcConfig {
                model: MotionModel::Singer {
                    accel_std: 1.0,
                    tau: 0.0,
                },
                ..VsdcConfig::oscillator()
            },
            "model.tau",
        ),
        (
            VsdcConfig {
                restart_after: 0.01,
                ..VsdcConfig::oscillator()
            },
            "restart_after",
        ),
        (
            VsdcConfig {
                gate: f64::NAN,
                ..VsdcConfig::oscillator()
            },
            "gate",
        ),
        (
            VsdcConfig {
                hold_time: -1.0,
                ..VsdcConfig::oscillator()
            },
            "hold_time",
        ),
        (
            VsdcConfig {
                hold_time: f64::NAN,
                ..VsdcConfig::oscillator()
            },
            "hold_time",
        ),
    ];
    for (cfg, field) in bad {
        let e = TargetEstimator::new(cfg).unwrap_err();
        assert_eq!(e.field, field);
        assert!(e.to_string().contains(field));
    }
}

/// Standard normal from two hashed uniforms (Box–Muller).
fn gauss(k: u64) -> f64 {
    let u1 = 0.5 * (noise(2 * k) + 1.0) * (1.0 - 1e-12) + 1e-12;
    let u2 = 0.5 * (noise(2 * k + 1) + 1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

#[test]
fn em_recovers_the_noise_of_a_simulated_constant_velocity_process() {
    // Exact discrete CV process, PSD q = 0.5 m²/s³, measurement std 2 mm, 30 Hz, 40 s, 3 axes.
    let (q, r_std, dt): (f64, f64, f64) = (0.5, 2e-3, 1.0 / 30.0);
    let mut log = Vec::new();
    let mut x = [[0.0f64; 2]; 3];
    let mut n = 0u64;
    for k in 0..1200 {
        let mut p = Vector3::zeros();
        for (a, xa) in x.iter_mut().enumerate() {
            // w ~ N(0, q [[dt³/3, dt²/2], [dt²/2, dt]]) by its Cholesky factor.
            let l11 = (q * dt.powi(3) / 3.0).sqrt();
            let c = q * dt * dt / 2.0 / l11;
            let l22 = (q * dt - c * c).sqrt();
            let (g1, g2) = (gauss(n), gauss(n + 1));
            n += 2;
            xa[0] += xa[1] * dt + l11 * g1;
            xa[1] += c * g1 + l22 * g2;
            p[a] = xa[0] + r_std * gauss(n);
            n += 1;
        }
        log.push(obs(k, k as f64 * dt, p));
    }
    let start = VsdcConfig {
        model: MotionModel::ConstantVelocity { accel_psd: 20.0 },
        meas_pos_std: [1e-2; 3],
        orientation: None,
        ..VsdcConfig::oscillator()
    };
    let (fitted, rep) = kvs_core::vsdc::tuning::fit(&start, &log, &Default::default()).unwrap();
    println!("{rep:?}");
    assert!(
        (rep.meas_std - r_std).abs() < 0.15 * r_std,
        "meas std {}",
        rep.meas_std
    );
    assert!((rep.accel - q).abs() < 0.2 * q, "psd {}", rep.accel);
    // EM never decreases the likelihood.
    assert!(rep.log_likelihood.windows(2).all(|w| w[1] >= w[0] - 1e-6));
    assert!(matches!(fitted.model, MotionModel::ConstantVelocity { .. }));
    // Bad logs are refused with the field named.
    assert_eq!(
        kvs_core::vsdc::tuning::fit(&start, &log[..5], &Default::default())
            .unwrap_err()
            .field,
        "log"
    );
    let mut back = log.clone();
    back.swap(3, 4);
    assert!(kvs_core::vsdc::tuning::fit(&start, &back, &Default::default()).is_err());
}

#[test]
fn em_finds_the_swing_frequency_and_the_fitted_config_tracks_better() {
    let (w, zeta): (f64, f64) = (3.13, 0.01);
    let truth = |t: f64| {
        let wd = w * (1.0 - zeta * zeta).sqrt();
        Vector3::new(1.2, 0.1 + 0.3 * (-zeta * w * t).exp() * (wd * t).cos(), 1.6)
    };
    let dt = 1.0 / 30.0;
    let log: Vec<_> = (0..600)
        .map(|k| {
            let t = k as f64 * dt;
            let mut p = truth(t);
            for a in 0..3 {
                p[a] += 1e-3 * gauss(10_000 + 3 * k + a as u64);
            }
            obs(k, t, p)
        })
        .collect();
    let mut model = MotionModel::SWING_OSCILLATOR;
    if let MotionModel::Oscillator { omega, .. } = &mut model {
        *omega = 1.5; // a poor prior: half the true frequency
    }
    let start = VsdcConfig {
        model,
        meas_pos_std: [5e-3; 3],
        orientation: None,
        ..VsdcConfig::oscillator()
    };
    let opts = kvs_core::vsdc::tuning::FitOptions {
        rounds: 3,
        iterations: 5,
        axes: [false, true, false],
    };
    let (fitted, rep) = kvs_core::vsdc::tuning::fit(&start, &log, &opts).unwrap();
    println!("{rep:?}");
    let [w_fit, _] = rep.omega_zeta.unwrap();
    assert!((w_fit - w).abs() < 0.03 * w, "omega {w_fit}");
    assert!(
        (rep.meas_std - 1e-3).abs() < 0.3e-3,
        "meas std {}",
        rep.meas_std
    );
    assert!(rep.log_likelihood.windows(2).all(|p| p[1] >= p[0] - 1e-6));
    // The fitted configuration tracks the swing better than the starting one.
    let mut a = TargetEstimator::new(start).unwrap();
    let mut b = TargetEstimator::new(fitted).unwrap();
    let rms_start = run(&mut a, truth, 0.033, 1e-3, 8.0, 1.0);
    let rms_fit = run(&mut b, truth, 0.033, 1e-3, 8.0, 1.0);
    assert!(rms_fit < rms_start, "fitted {rms_fit} vs start {rms_start}");
}
