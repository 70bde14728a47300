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

/// The window's χ² test of the track's recent innovations
/// ([`TargetEstimator::innovations_consistent`], what the optimal law waits for before it plans
/// on a restarted track): a steady swing seen with the noise the camera states passes it on
/// about the test's 95 % of its frames; a catch fails it from the frames that see the catch
/// until the restarted track's window has filled with frames the held workpiece explains.
#[test]
fn the_innovation_window_passes_a_steady_swing_and_waits_after_a_catch() {
    let std = 5e-3;
    let (mut pass, mut frames) = (0usize, 0usize);
    let mut after_catch = Vec::new();
    for seed in 1..=12 {
        let stop = 6.55;
        let mut rng = common::Rng(200 + seed);
        let mut est = TargetEstimator::new(config(6)).unwrap();
        let th = common::pendulum_angles(1.1, 0.3, stop, 9.0);
        let mut seen = 0;
        let (mut restarted, mut failed_since_catch, mut passed_again) = (None, false, None);
        let mut restarts_before = 0;
        common::camera_run(
            &mut est,
            &mut rng,
            9.0,
            (30.0, 0.033, std),
            |k| point(th[k]),
            |_, t, est| {
                let e = est.estimate();
                let n = e.counters.fused + e.counters.rejected.iter().sum::<u64>();
                if n == seen {
                    return;
                }
                seen = n;
                let ok = est.innovations_consistent();
                // The steady swing: from the bank's close (3 s) to the catch.
                if t > 3.5 && t < stop {
                    frames += 1;
                    pass += usize::from(ok);
                }
                if t < stop {
                    restarts_before = e.counters.restarts;
                } else {
                    if e.counters.restarts > restarts_before && restarted.is_none() {
                        restarted = Some(t);
                    }
                    failed_since_catch |= !ok;
                    if restarted.is_some() && ok && passed_again.is_none() {
                        passed_again = Some(t);
                    }
                }
            },
        );
        assert!(
            failed_since_catch,
            "seed {seed}: the catch never failed the test"
        );
        let (r, p) = (
            restarted.expect("restarted"),
            passed_again.expect("passed again"),
        );
        // Not before the restarted track's window of 6 frames has filled.
        assert!(
            p - r >= 5.0 / 30.0 - 1e-9,
            "seed {seed}: passed {p} after the restart at {r}"
        );
        after_catch.push(p - stop);
    }
    let rate = pass as f64 / frames as f64;
    eprintln!(
        "steady swing: {pass} of {frames} frames pass ({rate:.3}); after a catch the test passes again {:.2}-{:.2} s later",
        after_catch.iter().copied().fold(f64::INFINITY, f64::min),
        after_catch.iter().copied().fold(0.0, f64::max)
    );
    // 95 % on a consistent filter; the windows overlap, so the frames are not independent: a
    // band of ±5 % about it.
    assert!((0.90..=1.0).contains(&rate), "pass rate {rate}");
}
