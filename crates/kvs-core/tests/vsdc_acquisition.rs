//! Acquisition of a swing the prior at rest cannot explain: a 40° swing on a 41 cm rope
//! (0.78 Hz) first seen at its turning point by a 17 Hz camera. Its first frames accelerate away
//! from the prior at rest faster than the gate allows (6 cm in 60 ms); they must reach the
//! kinematic fit that starts the filter on the swing's phase, not be thrown away as outliers
//! (which starved the fit and lost the track before it was ever fitted).

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::nalgebra::Vector3;
use kvs_core::vsdc::TargetEstimator;

const LENGTH: f64 = 0.41;
const THETA0: f64 = 0.7;
const CAMERA_HZ: f64 = 17.0;
const LATENCY: f64 = 0.023;
const STD: f64 = 1.8e-3;

fn point(th: f64) -> Vector3<f64> {
    Vector3::new(1.2, 0.0, 1.2 + LENGTH) + Vector3::new(0.0, LENGTH * th.sin(), -LENGTH * th.cos())
}

/// One run of `secs`: the estimator and, per fused frame's arrival, (time, estimate error).
fn run(seed: u64, secs: f64) -> (TargetEstimator, Vec<(f64, f64)>) {
    let mut rng = common::Rng(seed);
    let mut est = TargetEstimator::new(ControllerConfig::default().vsdc).unwrap();
    let th = common::pendulum_angles(LENGTH, THETA0, f64::INFINITY, secs);
    let errs = common::camera_arrivals(&mut est, &mut rng, secs, (CAMERA_HZ, LATENCY, STD), |k| {
        point(th[k])
    });
    (est, errs)
}

#[test]
fn a_large_swing_seen_first_at_its_turning_point_is_acquired_without_a_restart() {
    let mut worst: f64 = 0.0;
    for seed in 1..=12 {
        let (est, errs) = run(seed, 3.0);
        let c = est.estimate().counters;
        // One start, no restart: the track was fitted, not lost and begun again.
        assert_eq!(c.restarts, 1, "seed {seed}: {c:?}");
        let late = errs.iter().filter(|(t, _)| *t >= 1.0).map(|e| e.1);
        let w = late.fold(0.0, f64::max);
        assert!(w < 0.01, "seed {seed}: estimate off by {w} m after 1 s");
        worst = worst.max(w);
    }
    eprintln!(
        "worst estimate error after 1 s over 12 seeds: {:.2} mm",
        worst * 1e3
    );
}
