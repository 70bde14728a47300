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

/// One run, from the tick at [`STEADY_FROM`] on.
fn run(seed: u64, swing_check: bool) -> Run {
    run_stated(seed, swing_check, CAMERA.2)
}

/// [`run`] with the frames' noise stated as `stated` (m per axis).
fn run_stated(seed: u64, swing_check: bool, stated: f64) -> Run {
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
    let (mut n, mut se, mut sz) = (0usize, 0.0, 0.0);
    common::camera_run_stated(
        &mut est,
        &mut rng,
        SECS,
        CAMERA,
        stated,
        point,
        |tick, t, est| {
            if t >= STEADY_FROM {
                let d = est.estimate().position - point(tick);
                n += 1;
                se += d.norm_squared();
                sz += d.z * d.z;
            }
        },
    );
    let rms = |s: f64| (s / n as f64).sqrt();
    Run {
        rms: rms(se),
        vertical: rms(sz),
        fits: est.estimate().counters.swing_fits,
        length,
    }
}

/// What [`run`] measured over the steady window: the estimate's RMS error (m) and that of its
/// height alone, the takeovers by the fit, the rope (m).
struct Run {
    rms: f64,
    vertical: f64,
    fits: u64,
    length: f64,
}

#[test]
fn a_long_ropes_small_swing_is_estimated_on_its_own_frequency() {
    let mut pairs = Vec::new();
    for seed in 1..=12 {
        let on = run(seed, true);
        eprintln!(
            "seed {seed:2}: rope {:5.2} m, {} takeovers by the fit, height {:.2} mm RMS",
            on.length,
            on.fits,
            on.vertical * 1e3
        );
        pairs.push((on.rms, run(seed, false).rms));
    }
    eprintln!("RMS from {STEADY_FROM} s:");
    let [mean_on, worst_on, mean_off, _] = common::on_off("the check", &pairs);
    // The suite's steady bound is 3 mm for the tool; the estimate must be well inside it.
    assert!(worst_on < 3e-3, "worst {:.2} mm", worst_on * 1e3);
    assert!(mean_on < mean_off, "the check does not help");
}

/// The height: seen only through the rope's curvature (a rise of `|u|²/2ℓ` at a displacement
/// `u`), which the filter meets through its linearisation. Started on a wrong rope it used to
/// hold its length with a variance the frames do not support, and the height was off by a
/// fraction of the curvature twice a period (seed 12003 of the `random` family: 3.3 ± 0.08 m
/// on a 2.3 m rope, ±5 mm). The small-swing check fits the heights against the fitted
/// displacement and hands the filter the length from them: the estimate's height is then
/// better than a single frame's.
#[test]
fn the_height_follows_the_ropes_curvature() {
    // The frames' noise stated as it is, and as the eye-in-hand default's cautious 5 mm.
    for stated in [CAMERA.2, kvs_core::controller::EYE_IN_HAND_POS_STD] {
        let mut worst = 0.0f64;
        for seed in 1..=12 {
            let on = run_stated(seed, true, stated);
            eprintln!(
                "stated {:.1} mm, seed {seed:2}: rope {:5.2} m, height {:.2} mm RMS",
                stated * 1e3,
                on.length,
                on.vertical * 1e3
            );
            worst = worst.max(on.vertical);
        }
        assert!(
            worst < CAMERA.2,
            "stated {:.1} mm: worst height RMS {:.2} mm against a frame's {:.2}",
            stated * 1e3,
            worst * 1e3,
            CAMERA.2 * 1e3
        );
    }
}
