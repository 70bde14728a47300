//! The maneuver test ([`VsdcConfig::maneuver_window`]): a swing caught mid-swing (near its
//! fastest, not at a turning point) is detected within a few frames and the filter starts again
//! on the held workpiece; a steady swing with the configured noise never trips it.

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::nalgebra::Vector3;
use kvs_core::vsdc::{TargetEstimator, VsdcConfig};

fn point(th: f64) -> Vector3<f64> {
    Vector3::new(1.2, 0.0, 2.3) + Vector3::new(0.0, 1.1 * th.sin(), -1.1 * th.cos())
}

/// Runs 30 Hz frames 33 ms late with Gaussian noise of `std` for `secs`; returns the estimator
/// and, per frame arrival, (time, estimate error).
fn run(
    cfg: VsdcConfig,
    stop: f64,
    secs: f64,
    std: f64,
    seed: u64,
) -> (TargetEstimator, Vec<(f64, f64)>) {
    let mut rng = common::Rng(seed);
    let mut est = TargetEstimator::new(cfg).unwrap();
    // A 1.1 m pendulum released at 0.3 rad, caught at `stop` and held there.
    let th = common::pendulum_angles(1.1, 0.3, stop, secs);
    let errs = common::camera_arrivals(&mut est, &mut rng, secs, (30.0, 0.033, std), |k| {
        point(th[k])
    });
    (est, errs)
}

fn config(window: u32) -> VsdcConfig {
    VsdcConfig {
        orientation: None,
        maneuver_window: window,
        ..ControllerConfig::default().vsdc
    }
}

#[test]
fn a_catch_mid_swing_is_detected_within_a_few_frames() {
    // Caught at 4.55 s: the swing's phase ωt ≈ 13.6 rad, near its fastest (|sin| ≈ 0.9).
    let stop = 4.55;
    let std = 2e-3;
    let mut peaks: Vec<(f64, f64)> = Vec::new();
    for seed in 1..=12 {
        let (est, errs) = run(config(6), stop, 7.0, std, seed);
        let c = est.estimate().counters;
        assert_eq!(c.maneuvers, 1, "seed {seed}: {c:?}");
        // Detected within 0.4 s (12 frames) of the catch, and the held workpiece is then
        // estimated to about the camera's noise.
        let late: Vec<f64> = errs
            .iter()
            .filter(|(t, _)| *t > stop + 1.0)
            .map(|e| e.1)
            .collect();
        let rms = (late.iter().map(|e| e * e).sum::<f64>() / late.len() as f64).sqrt();
        assert!(rms < 2.0 * std, "seed {seed}: {rms}");
        let (_, off) = run(config(0), stop, 7.0, std, seed);
        // Never later than without the test. A catch near the swing's fastest is now seen
        // first by the jump fit (two consecutive outliers, `estimator/refit.rs`), before either
        // the gate's five or this test's window: the peaks are then equal.
        let peak = |e: &[(f64, f64)]| {
            e.iter()
                .filter(|(t, _)| *t > stop && *t < stop + 0.5)
                .map(|e| e.1)
                .fold(0.0, f64::max)
        };
        let (on, off) = (peak(&errs), peak(&off));
        assert!(
            on <= off + 1e-9,
            "seed {seed}: peak {on} vs {off} without the test"
        );
        peaks.push((on, off));
    }
    let on = peaks.iter().map(|p| p.0).sum::<f64>() / 12.0;
    let worst = peaks.iter().map(|p| p.0).fold(0.0, f64::max);
    eprintln!(
        "peak error after the catch: mean {:.1} mm, worst {:.1} mm over 12 seeds",
        on * 1e3,
        worst * 1e3
    );
    // Caught at about 0.9 m/s: two frames and the latency are 0.1 s, 90 mm of travel for an
    // estimate that went on swinging; measured 44 mm mean, 62 mm worst.
    assert!(on < 0.06, "mean peak {} mm", on * 1e3);
}

#[test]
fn a_steady_swing_never_trips_it() {
    for seed in 1..=4 {
        let (est, errs) = run(config(6), f64::INFINITY, 60.0, 2e-3, 100 + seed);
        let c = est.estimate().counters;
        assert_eq!(c.maneuvers, 0, "seed {seed}: {c:?}");
        // Tracked throughout once acquired (the acquisition from a swing's turning point may
        // restart a few times in its first half second: that is the gate's, not this test's).
        let worst = errs
            .iter()
            .filter(|(t, _)| *t > 2.0)
            .map(|e| e.1)
            .fold(0.0, f64::max);
        assert!(worst < 0.02, "seed {seed}: {worst}");
    }
}
