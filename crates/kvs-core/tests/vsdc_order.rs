//! The estimator gives one answer whatever order the measurements arrive in: late measurements
//! of a second camera are fused in their place (rewind and replay of the whole state, hypothesis
//! bank included) for every motion model and the shipped gate, and hardware-synchronised cameras
//! (equal capture times) have every frame fused.

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::imaging::rotation_exp;
use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{
    BaseObservation, Estimate, Event, MotionModel, Rejection, TargetEstimator, VsdcConfig,
};

/// A workpiece on a 1.1 m rope swinging `amp` rad about x (and a quarter of it about y), as a
/// pose.
fn truth(amp: f64, t: f64) -> (Vector3<f64>, Matrix3<f64>) {
    let (l, w) = (1.1, (9.80665f64 / 1.1).sqrt());
    let (ax, ay) = (amp * (w * t).cos(), 0.25 * amp * (w * t + 0.7).sin());
    let pivot = Vector3::new(1.2, 0.0, 2.3);
    let p = pivot + Vector3::new(l * ay.sin(), l * ax.sin(), -l * ax.cos() * ay.cos());
    let r = rotation_exp(&Vector3::new(ax, -ay, 0.0))
        * rotation_exp(&Vector3::new(0.0, -core::f64::consts::FRAC_PI_2, 0.0));
    (p, r)
}

/// One camera's frame: 3 mm uniform position noise, 0.01 rad orientation noise, 5 mm configured.
fn frame(rng: &mut common::Rng, amp: f64, source: u32, seq: u64, tc: f64) -> BaseObservation {
    let (p, r) = truth(amp, tc);
    BaseObservation {
        source,
        seq,
        capture_time: tc,
        position: p + rng.vec3(3e-3),
        position_cov: Matrix3::from_diagonal_element(25e-6),
        rotation: Some(rotation_exp(&rng.vec3(0.01)) * r),
    }
}

/// `(arrival time, measurement)` of two cameras for 3 s: camera 1 at 30 Hz, 33 ms late; camera 2
/// at 30 Hz half a period later, 66 ms late, so its frames arrive after camera 1's later ones.
/// A few of camera 1's frames are 0.15 m off (gated out on arrival), one is stamped again.
fn two_cameras(seed: u64) -> Vec<(f64, BaseObservation)> {
    let mut rng = common::Rng(seed);
    let mut out = Vec::new();
    for k in 0..90u64 {
        let tc = 0.1 + k as f64 / 30.0;
        let mut a = frame(&mut rng, 0.35, 1, k + 1, tc);
        if k % 29 == 17 {
            a.position += Vector3::new(0.0, 0.15, 0.0);
        }
        out.push((tc + 0.033, a));
        if k == 40 {
            out.push((tc + 0.034, a));
        }
        let tc2 = tc + 0.5 / 30.0;
        out.push((tc2 + 0.066, frame(&mut rng, 0.35, 2, k + 1, tc2)));
    }
    out
}

/// Feeds `(arrival, measurement)` pairs in the order given, each at its arrival time, then
/// predicts to `t_end`; returns the estimate and how many were fused while the bank was open.
fn feed(cfg: VsdcConfig, input: &[(f64, BaseObservation)], t_end: f64) -> (Estimate, usize) {
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut with_bank = 0;
    for (arrival, m) in input {
        est.predict(*arrival);
        let open = est.estimate().hypotheses > 1;
        let ev = est.update(m);
        assert_ne!(ev, Event::Rejected(Rejection::OutOfOrder), "{m:?}");
        if open && ev == Event::Fused {
            with_bank += 1;
        }
    }
    est.predict(t_end);
    (est.estimate(), with_bank)
}

fn assert_same(a: &Estimate, b: &Estimate, what: &str) {
    assert_eq!(a.counters, b.counters, "{what}: the same fused and gated");
    let dp = (a.position - b.position).norm();
    let dv = (a.velocity - b.velocity).norm();
    let dr = kvs_core::imaging::rotation_log(&(a.rotation * b.rotation.transpose())).norm();
    // The variance reaches now by another path (1 ms ticks linearised at their starts, against
    // intervals from the anchor of up to a swing phase of 0.35 rad or 40 ms, linearised at
    // their midpoints): the same to the linearisation's path and the series' truncation
    // (measured at most 1.5e-4 of it, the Singer model's; each path's std within 0.3 % of 1 ms
    // steps over 1 s, tests/vsdc_uncertainty.rs); the posteriors are the same.
    let dvar = (a.position_var - b.position_var).amax() / a.position_var.amax();
    assert!(
        dp <= 1e-9 && dv <= 1e-8 && dr <= 1e-9 && dvar <= 1e-3,
        "{what}: in capture order vs as arrived: {dp:e} m, {dv:e} m/s, {dr:e} rad, {dvar:e} of the variance"
    );
}

/// The configurations users get: the controller's (pendulum with the hypothesis bank and the
/// orientation in the rope frame), the pendulum without the bank, and the per-axis models, all
/// with the shipped gate.
fn configs() -> Vec<(&'static str, VsdcConfig)> {
    let shipped = ControllerConfig::default().vsdc;
    let with = |model| VsdcConfig { model, ..shipped };
    vec![
        ("shipped (pendulum, bank)", shipped),
        (
            "pendulum, one hypothesis",
            VsdcConfig {
                hypotheses: 1,
                ..shipped
            },
        ),
        ("oscillator", with(MotionModel::SWING_OSCILLATOR)),
        (
            "constant velocity",
            with(MotionModel::ConstantVelocity { accel_psd: 4.0 }),
        ),
        (
            "singer",
            with(MotionModel::Singer {
                accel_std: 3.0,
                tau: 0.3,
            }),
        ),
    ]
}

#[test]
fn late_measurements_of_a_second_camera_are_fused_in_capture_order_for_every_model() {
    for seed in 1..=3 {
        let captures = two_cameras(seed);
        let mut by_capture = captures.clone();
        by_capture.sort_by(|x, y| x.1.capture_time.total_cmp(&y.1.capture_time));
        let mut by_arrival = captures.clone();
        by_arrival.sort_by(|x, y| x.0.total_cmp(&y.0));
        let late = by_arrival
            .iter()
            .enumerate()
            .filter(|(i, (_, m))| {
                by_arrival[..*i]
                    .iter()
                    .any(|(_, o)| o.capture_time > m.capture_time)
            })
            .count();
        assert!(late > 80, "{late} late measurements");
        // In capture order, each is given as soon as it was captured.
        let in_order: Vec<_> = by_capture
            .iter()
            .map(|(_, m)| (m.capture_time + 1e-6, *m))
            .collect();
        let t_end = by_arrival.last().unwrap().0 + 0.01;
        for (name, cfg) in configs() {
            let (a, _) = feed(cfg, &in_order, t_end);
            let (b, with_bank) = feed(cfg, &by_arrival, t_end);
            assert!(a.counters.fused > 170, "{name}: {:?}", a.counters);
            assert!(
                a.counters.rejected[5] >= 2,
                "{name}: the off frames are gated out: {:?}",
                a.counters
            );
            if name.contains("bank") {
                assert!(
                    with_bank > 20,
                    "{name}: {with_bank} fused with the bank open"
                );
            }
            assert_same(&a, &b, &format!("seed {seed}, {name}"));
        }
    }
}

/// Two cameras triggered together: every frame of both is fused (none is a duplicate), and
/// whichever of a pair arrives first, the estimate is the same.
#[test]
fn synchronised_cameras_have_every_frame_fused_in_either_order() {
    for (name, cfg) in configs() {
        let mut rng = common::Rng(7);
        let mut pairs = Vec::new();
        for k in 0..60u64 {
            let tc = 0.1 + k as f64 / 30.0;
            pairs.push((
                frame(&mut rng, 0.2, 3, k + 1, tc),
                frame(&mut rng, 0.2, 5, k + 1, tc),
            ));
        }
        let one_first: Vec<_> = pairs
            .iter()
            .flat_map(|(a, b)| [(a.capture_time + 0.033, *a), (b.capture_time + 0.033, *b)])
            .collect();
        let other_first: Vec<_> = pairs
            .iter()
            .flat_map(|(a, b)| [(b.capture_time + 0.033, *b), (a.capture_time + 0.033, *a)])
            .collect();
        let t_end = 2.2;
        let (a, _) = feed(cfg, &one_first, t_end);
        let (b, _) = feed(cfg, &other_first, t_end);
        let fused = a.counters.fused + a.counters.rejected[5];
        assert_eq!(
            a.counters.rejected[2], 0,
            "{name}: no duplicate: {:?}",
            a.counters
        );
        assert_eq!(fused, 120, "{name}: every frame reaches the filter");
        assert_same(&a, &b, name);
    }
}

/// What is still a duplicate: the same source's sequence number or capture time again, and
/// another source's exact copy of a fused frame (bit for bit: a relay or a replay under another
/// id, not a second camera — it would count one view twice). A second camera's own frame of
/// the same instant is fused.
#[test]
fn a_source_repeating_its_frame_is_a_duplicate() {
    let cfg = ControllerConfig::default().vsdc;
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut rng = common::Rng(3);
    let a = frame(&mut rng, 0.2, 1, 1, 0.1);
    est.predict(0.13);
    assert_eq!(est.update(&a), Event::Initialized);
    assert_eq!(est.update(&a), Event::Rejected(Rejection::Duplicate));
    let restamped = BaseObservation { seq: 2, ..a };
    assert_eq!(
        est.update(&restamped),
        Event::Rejected(Rejection::Duplicate)
    );
    let copy = BaseObservation { source: 2, ..a };
    assert_eq!(est.update(&copy), Event::Rejected(Rejection::Duplicate));
    let second_camera = BaseObservation {
        source: 2,
        position: a.position + kvs_core::nalgebra::Vector3::new(1e-4, 0.0, 0.0),
        ..a
    };
    assert_eq!(est.update(&second_camera), Event::Fused);
}

/// The same across a change of motion: the swing caught and held at 4.5 s (mid-swing), seen by
/// the two cameras of [`two_cameras`] for 8 s. The change's detectors (the jump fit and its
/// rivals, the still point) are in the estimator's state, so a late frame across them is fused
/// in its place as well.
#[test]
fn late_measurements_across_a_change_of_motion_are_fused_in_capture_order() {
    let held = |tc: f64| tc.min(4.5);
    for seed in 1..=3 {
        let mut rng = common::Rng(seed);
        let mut captures = Vec::new();
        for k in 0..240u64 {
            let tc = 0.1 + k as f64 / 30.0;
            captures.push((tc + 0.033, frame(&mut rng, 0.35, 1, k + 1, held(tc))));
            let tc2 = tc + 0.5 / 30.0;
            captures.push((tc2 + 0.066, frame(&mut rng, 0.35, 2, k + 1, held(tc2))));
        }
        // The frames' own capture times (`frame` stamped the held truth's).
        for (i, c) in captures.iter_mut().enumerate() {
            let k = (i / 2) as f64;
            c.1.capture_time = 0.1 + k / 30.0 + if i % 2 == 1 { 0.5 / 30.0 } else { 0.0 };
        }
        let mut by_capture = captures.clone();
        by_capture.sort_by(|x, y| x.1.capture_time.total_cmp(&y.1.capture_time));
        let in_order: Vec<_> = by_capture
            .iter()
            .map(|(_, m)| (m.capture_time + 1e-6, *m))
            .collect();
        let mut by_arrival = captures;
        by_arrival.sort_by(|x, y| x.0.total_cmp(&y.0));
        let t_end = by_arrival.last().unwrap().0 + 0.01;
        let cfg = ControllerConfig::default().vsdc;
        let (a, _) = feed(cfg, &in_order, t_end);
        let (b, _) = feed(cfg, &by_arrival, t_end);
        assert!(
            a.counters.maneuvers >= 1,
            "seed {seed}: the catch is detected: {:?}",
            a.counters
        );
        assert_same(&a, &b, &format!("seed {seed}, caught at 4.5 s"));
    }
}
