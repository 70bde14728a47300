//! Changes of motion on an established track: a slow swing caught at a turning point and held
//! (the swing model cannot stand still off its vertical: the still point must win), and a
//! workpiece held at 40° and let go (6 m/s² at once: the jump fit must follow within a few
//! frames, not the gate's restart from a prior at rest), and one let go from 7° on
//! a long rope (too slow for any frame to leave the gate: the hold's let-go, against it off).
//! Judged over 12 seeds each.

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::nalgebra::Vector3;
use kvs_core::vsdc::{TargetEstimator, VsdcConfig};

const DT: f64 = 1e-3;
const CAMERA_HZ: f64 = 30.0;
const LATENCY: f64 = 0.033;

/// Per tick: time, position error (m), estimated and true velocity (m/s).
type Sample = (f64, f64, Vector3<f64>, Vector3<f64>);

/// Runs the point `truth(tick)` (and its velocity) through 30 Hz frames 33 ms late with noise
/// `std`; returns the estimator and, per tick from the first estimate, its [`Sample`].
fn run(
    seed: u64,
    secs: f64,
    std: f64,
    truth: impl Fn(usize) -> (Vector3<f64>, Vector3<f64>),
) -> (TargetEstimator, Vec<Sample>) {
    run_with(ControllerConfig::default().vsdc, seed, secs, std, truth)
}

/// [`run`] with the estimator's configuration `cfg`.
fn run_with(
    cfg: VsdcConfig,
    seed: u64,
    secs: f64,
    std: f64,
    truth: impl Fn(usize) -> (Vector3<f64>, Vector3<f64>),
) -> (TargetEstimator, Vec<Sample>) {
    let mut rng = common::Rng(seed);
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut out = Vec::new();
    let cam = (CAMERA_HZ, LATENCY, std);
    common::camera_run(
        &mut est,
        &mut rng,
        secs,
        cam,
        |k| truth(k).0,
        |tick, t, est| {
            let e = est.estimate();
            if e.is_valid() {
                let (p, v) = truth(tick);
                out.push((t, (e.position - p).norm(), e.velocity, v));
            }
        },
    );
    (est, out)
}

/// The point of a pendulum of `length` from the pivot (1.2, 0, 2.3) at angle `th` and rate
/// `w`.
fn point(length: f64, th: f64, w: f64) -> (Vector3<f64>, Vector3<f64>) {
    let pivot = Vector3::new(1.2, 0.0, 2.3);
    (
        pivot + Vector3::new(0.0, length * th.sin(), -length * th.cos()),
        Vector3::new(0.0, length * th.cos(), length * th.sin()) * w,
    )
}

#[test]
fn a_slow_swing_caught_at_its_turning_point_and_held_is_estimated_still() {
    // A 1.8 m rope (0.37 Hz) swinging 0.05 rad, caught at its third turning point (4.04 s) and
    // held there, 5 cm off the vertical: the swing's prediction falls back at 0.5 m/s², which
    // the frames pull up again — each within the gate.
    let (length, theta0) = (1.8, 0.05);
    let period = 2.0 * core::f64::consts::PI * (length / 9.80665f64).sqrt();
    let stop = 1.5 * period;
    let th = common::pendulum_angles(length, theta0, stop, 8.0);
    let truth = |tick: usize| {
        let w = if tick as f64 * DT >= stop {
            0.0
        } else {
            (th[tick + 1] - th[tick]) / DT
        };
        point(length, th[tick], w)
    };
    let mut speeds = Vec::new();
    for seed in 1..=12 {
        let (est, out) = run(seed, 8.0, 1e-3, truth);
        // From 1 s after the catch: the estimated speed of the held workpiece.
        let late: Vec<f64> = out
            .iter()
            .filter(|x| x.0 > stop + 1.0)
            .map(|x| x.2.norm())
            .collect();
        let mean = late.iter().sum::<f64>() / late.len() as f64;
        let pos = out
            .iter()
            .filter(|x| x.0 > stop + 1.0)
            .map(|x| x.1)
            .fold(0.0, f64::max);
        // Measured: 7.3 mm/s mean (the filter's velocity noise at 1 mm), 8.0 worst; before the
        // still point, 32 mm/s on seed 1 and no restart.
        assert!(
            mean < 0.01 && pos < 0.005,
            "seed {seed}: held workpiece estimated at {:.1} mm/s, {:.1} mm off ({:?})",
            mean * 1e3,
            pos * 1e3,
            est.estimate().counters
        );
        speeds.push(mean);
    }
    eprintln!(
        "held workpiece's estimated speed from 1 s after the catch: mean {:.1} mm/s, worst {:.1}",
        speeds.iter().sum::<f64>() / 12.0 * 1e3,
        speeds.iter().copied().fold(0.0, f64::max) * 1e3
    );
}

/// The point (and its velocity) per tick of a workpiece held at `theta0` on a rope of `length`
/// until `release` (s), then let go from rest.
fn let_go(
    length: f64,
    theta0: f64,
    release: f64,
) -> impl Fn(usize) -> (Vector3<f64>, Vector3<f64>) {
    let free = common::pendulum_angles(length, theta0, f64::INFINITY, 4.0);
    move |tick: usize| {
        let k = tick.saturating_sub((release / DT) as usize);
        let w = if tick as f64 * DT < release {
            0.0
        } else {
            (free[k + 1] - free[k]) / DT
        };
        point(length, if k == 0 { theta0 } else { free[k] }, w)
    }
}

#[test]
fn a_workpiece_let_go_from_a_hold_is_followed_within_a_few_frames() {
    // Held at 0.7 rad on a 41 cm rope until 4 s, then let go: 6.3 m/s² from rest.
    let (length, theta0, release) = (0.41, 0.7, 4.0);
    let truth = let_go(length, theta0, release);
    let mut peaks = Vec::new();
    for seed in 1..=12 {
        let (est, out) = run(seed, 7.0, 1.5e-3, &truth);
        let peak = out
            .iter()
            .filter(|x| x.0 > release && x.0 < release + 1.0)
            .map(|x| x.1)
            .fold(0.0, f64::max);
        let late = out
            .iter()
            .filter(|x| x.0 > release + 1.0)
            .map(|x| x.1)
            .fold(0.0, f64::max);
        assert!(
            late < 0.01,
            "seed {seed}: {:.1} mm after the first second ({:?})",
            late * 1e3,
            est.estimate().counters
        );
        peaks.push(peak);
    }
    let mean = peaks.iter().sum::<f64>() / 12.0;
    eprintln!(
        "estimate error in the second after the release: mean peak {:.1} mm, worst {:.1}",
        mean * 1e3,
        peaks.iter().copied().fold(0.0, f64::max) * 1e3
    );
    // Measured: 77 mm mean, 251 mm worst (a seed whose fit was refused once more) with the
    // let-go's restart from the speed the frame shows (`still::let_go`); 86 mm when it
    // restarted at rest there; 77 mm before the hold's let-go restart; before the jump fit, the
    // gate's restart after five outliers from the prior at rest: 278 mm mean, 290 mm worst. An
    // onset test tried instead (docs/estimator.md): 91 mm mean.
    assert!(mean < 0.10, "mean peak {:.1} mm", mean * 1e3);
}

#[test]
fn a_workpiece_let_go_from_a_small_angle_on_a_long_rope_is_followed() {
    // Held at 0.12 rad on a 2.8 m rope until 4 s, then let go: 1.2 m/s² from rest, so slow that
    // no frame falls outside the gate. While held, the swing model grows sure its rope hangs
    // straight down (nothing accelerates); the still point, held for `hold_time`, sees the
    // let-go as the frame that leaves it, and the swing starts again at rest there. Without
    // it the filter absorbs the let-go until the maneuver test sees its innovations' sum. While
    // held, the swing is predicted without gravity's pull (a held workpiece does not fall).
    let (length, theta0, release) = (2.8, 0.12, 4.0);
    let truth = let_go(length, theta0, release);
    let rms_after = |cfg: VsdcConfig, seed: u64| {
        let (est, out) = run_with(cfg, seed, 8.0, 1.5e-3, &truth);
        // RMS error from 0.5 s after the release (the change seen, the bank deciding the rope).
        let late: Vec<f64> = out
            .iter()
            .filter(|x| x.0 > release + 0.5)
            .map(|x| x.1)
            .collect();
        let rms = (late.iter().map(|e| e * e).sum::<f64>() / late.len() as f64).sqrt();
        (rms, est.estimate().counters)
    };
    let shipped = ControllerConfig::default().vsdc;
    let off = VsdcConfig {
        hold_time: 0.0,
        ..shipped
    };
    let mut pairs = Vec::new();
    for seed in 1..=12 {
        let (rms, counters) = rms_after(shipped, seed);
        assert!(
            rms < 0.012,
            "seed {seed}: {:.1} mm RMS from 0.5 s after the release ({counters:?})",
            rms * 1e3,
        );
        pairs.push((rms, rms_after(off, seed).0));
    }
    let [mean, worst, mean_off, _] = common::on_off("the hold", &pairs);
    // Measured: 3.5 mm mean, 9.2 worst; 5.3 and 9.1 without the hold (before the rope memory
    // and the small-swing check 5.0 and 10.1, and 5.6 and 11.1 with the onset test tried
    // instead, docs/estimator.md). Two seeds lose: their let-go restarts at rest where the
    // gate's jump fit, which knows the speed reached, restarted them without the hold (9.2
    // and 7.2 mm against 2.6 and 2.4).
    assert!(mean < 0.0045, "mean RMS {:.1} mm", mean * 1e3);
    assert!(worst < 0.011, "worst RMS {:.1} mm", worst * 1e3);
    assert!(
        mean < 0.75 * mean_off,
        "{mean} against {mean_off} without the hold"
    );
}
