//! Long ropes: a workpiece on a 2–11 m rope (0.15–0.35 Hz) swinging a 5–50 cm arc, seen by a
//! 30 Hz camera 50 ms late with 1.5 mm noise, from a random phase. The rope's length is seen only
//! through a sub-millimetre vertical rise, and the pendulum filter started on the prior's rope
//! used to settle on a wrong frequency and pivot (biased by several millimetres for the rest of
//! the run). The small-swing check (`VsdcConfig::swing_check`, a harmonic fit of the track's
//! frames) restarts it from the global fit.
//!
//! `cargo test --release -p kvs-core --test vsdc_long_rope -- --nocapture` prints the figures.

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::nalgebra::Vector3;
use kvs_core::vsdc::TargetEstimator;

const CAMERA: (f64, f64, f64) = (30.0, 0.05, 1.5e-3);
const SECS: f64 = 12.0;
/// The error is judged from here on (s): the check's first chance is 3 s after the track's
/// start, and the restarted filter's transient is over within a second or two.
const STEADY_FROM: f64 = 6.0;

/// One run: the estimate's RMS position error over the steady window (m), and the restarts
/// from the fit.
fn run(seed: u64, swing_check: bool) -> (f64, u64, f64) {
    let mut rng = common::Rng(seed);
    let f = (rng.uniform(0.15f64.ln(), 0.35f64.ln())).exp();
    let w = 2.0 * core::f64::consts::PI * f;
    let length = 9.80665 / (w * w);
    let arc = rng.uniform(0.05, 0.5);
    let phase = rng.uniform(0.0, 1.0 / f);
    let th = common::pendulum_angles(length, arc / length, f64::INFINITY, SECS + phase + 0.1);
    let skip = (phase * 1e3) as usize;
    let yaw = rng.uniform(0.0, core::f64::consts::TAU);
    let dir = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let pivot = Vector3::new(1.2, 0.1, 1.1 + length);
    let point = |k: usize| {
        let t = th[k + skip];
        pivot + dir * (length * t.sin()) - Vector3::z() * (length * t.cos())
    };
    let mut cfg = ControllerConfig::default().vsdc;
    cfg.swing_check = swing_check;
    let mut est = TargetEstimator::new(cfg).unwrap();
    let errs = common::camera_arrivals(&mut est, &mut rng, SECS, CAMERA, point);
    let late: Vec<f64> = errs
        .iter()
        .filter(|(t, _)| *t >= STEADY_FROM)
        .map(|e| e.1)
        .collect();
    let rms = (late.iter().map(|e| e * e).sum::<f64>() / late.len() as f64).sqrt();
    (rms, est.estimate().counters.swing_fits, length)
}

#[test]
fn a_long_ropes_small_swing_is_estimated_on_its_own_frequency() {
    let mut pairs = Vec::new();
    for seed in 1..=12 {
        let (a, fits, length) = run(seed, true);
        eprintln!("seed {seed:2}: rope {length:5.2} m, {fits} takeovers by the fit");
        pairs.push((a, run(seed, false).0));
    }
    eprintln!("RMS from {STEADY_FROM} s:");
    let [mean_on, worst_on, mean_off, _] = common::on_off("the check", &pairs);
    // The suite's steady bound is 3 mm for the tool; the estimate must be well inside it.
    assert!(worst_on < 3e-3, "worst {:.2} mm", worst_on * 1e3);
    assert!(mean_on < mean_off, "the check does not help");
}
