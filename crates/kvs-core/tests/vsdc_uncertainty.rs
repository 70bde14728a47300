//! The estimator's predicted position uncertainty (what the optimal law gates its plans on),
//! against the estimator's own propagation tick by tick and, for the constant-velocity model,
//! the closed-form bound of a double integrator driven by white acceleration noise.

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{BaseObservation, MotionModel, TargetEstimator, VsdcConfig};

const DT: f64 = 1e-3;

/// Feeds 30 Hz measurements of `truth`, 33 ms late, for `secs` s at 1 kHz.
fn feed(est: &mut TargetEstimator, truth: impl Fn(f64) -> Vector3<f64>, secs: f64) {
    let mut pending: Vec<BaseObservation> = Vec::new();
    let (mut next, mut seq) = (0.0, 0);
    for k in 0..=(secs / DT) as usize {
        let t = k as f64 * DT;
        if t + 1e-9 >= next {
            pending.push(BaseObservation {
                source: 0,
                seq,
                capture_time: t,
                position: truth(t),
                position_cov: Matrix3::from_diagonal_element(1e-6),
                rotation: None,
            });
            seq += 1;
            next += 1.0 / 30.0;
        }
        est.predict(t);
        if let Some(i) = pending
            .iter()
            .position(|o| o.capture_time + 0.033 <= t + 1e-9)
        {
            let o = pending.remove(i);
            est.update(&o);
        }
    }
}

/// `predicted_position_std(T)` against a copy of the estimator advanced by `T` in 1 ms ticks.
fn agrees_with_ticking(est: &TargetEstimator, horizon: f64, rel: f64) {
    let s = est.predicted_position_std(horizon);
    let mut copy = *est;
    let t0 = est.estimate().t;
    for k in 1..=(horizon / DT).round() as usize {
        copy.predict(t0 + k as f64 * DT);
    }
    let v = copy.estimate().position_var;
    for a in 0..3 {
        let ticked = v[a].sqrt();
        assert!(
            (s[a] - ticked).abs() <= rel * ticked,
            "axis {a}: {} vs {ticked} (horizon {horizon})",
            s[a]
        );
    }
}

#[test]
fn the_predicted_uncertainty_is_the_estimators_own_propagation() {
    // Constant velocity: linear, so one step over the horizon is the ticked propagation.
    let psd = 1e-2;
    let mut cv = TargetEstimator::new(VsdcConfig {
        model: MotionModel::ConstantVelocity { accel_psd: psd },
        orientation: None,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    assert!(cv
        .predicted_position_std(0.033)
        .iter()
        .all(|s| s.is_infinite()));
    feed(
        &mut cv,
        |t| Vector3::new(1.0, 0.2, 1.0) + Vector3::new(0.3, -0.2, 0.1) * t,
        1.0,
    );
    for h in [0.0, 0.033, 0.1] {
        agrees_with_ticking(&cv, h, 1e-6);
    }
    // The closed-form bound: σ(T) ≤ σ_p + T σ_v + √(q T³ / 3) (Cauchy–Schwarz on the
    // position–velocity covariance, plus the double integrator's own noise), and it grows.
    let e = cv.estimate();
    let mut last = cv.predicted_position_std(0.0);
    for h in [0.033, 0.1, 0.3] {
        let s = cv.predicted_position_std(h);
        for a in 0..3 {
            let bound = e.position_var[a].sqrt()
                + h * e.velocity_var[a].sqrt()
                + (psd * h * h * h / 3.0).sqrt();
            assert!(s[a] <= bound * (1.0 + 1e-9), "axis {a}: {} > {bound}", s[a]);
            assert!(s[a] >= last[a], "axis {a} shrank");
        }
        last = s;
    }
    // The default (pendulum) model: nonlinear, one linearised step over a vision period
    // against 33 relinearised ticks.
    let mut pend = TargetEstimator::new(VsdcConfig {
        orientation: None,
        ..VsdcConfig::oscillator()
    })
    .unwrap();
    feed(
        &mut pend,
        |t| Vector3::new(1.0, 0.2 * (3.0 * t).sin(), 1.5),
        2.0,
    );
    agrees_with_ticking(&pend, 0.033, 0.02);
    let (now, later) = (
        pend.predicted_position_std(0.0),
        pend.predicted_position_std(0.033),
    );
    assert!((0..3).all(|a| later[a] >= now[a]), "{now} {later}");
}

/// A blackout: the estimate advanced by one second in one call (what the first measurement after
/// it is gated against) against the same second in 1 ms ticks, for the shipped configuration
/// (pendulum, orientation in the rope frame) and the per-axis oscillator with the orientation
/// error state: position and orientation standard deviations within 2 %.
#[test]
fn a_long_interval_is_propagated_as_accurately_as_ticks() {
    let shipped = kvs_core::controller::ControllerConfig::default().vsdc;
    let oscillator = VsdcConfig {
        model: MotionModel::SWING_OSCILLATOR,
        ..shipped
    };
    for (name, cfg) in [("shipped", shipped), ("oscillator", oscillator)] {
        let mut est = TargetEstimator::new(cfg).unwrap();
        feed(
            &mut est,
            |t| Vector3::new(1.0, 0.25 * (3.0 * t).sin(), 1.5 + 0.03 * (6.0 * t).cos()),
            2.0,
        );
        for horizon in [0.3, 1.0] {
            agrees_with_ticking(&est, horizon, 0.02);
            let t0 = est.estimate().t;
            let (mut jump, mut ticked) = (est, est);
            jump.predict(t0 + horizon);
            for k in 1..=(horizon / DT).round() as usize {
                ticked.predict(t0 + k as f64 * DT);
            }
            let (j, t) = (jump.estimate(), ticked.estimate());
            for a in 0..3 {
                for (what, x, y) in [
                    ("position", j.position_var[a], t.position_var[a]),
                    ("orientation", j.orientation_var[a], t.orientation_var[a]),
                ] {
                    let (x, y) = (x.sqrt(), y.sqrt());
                    assert!(
                        (x - y).abs() <= 0.02 * y,
                        "{name}, {what} axis {a}, {horizon} s: one step {x} vs ticks {y}"
                    );
                }
            }
        }
    }
}
