//! A push on a long rope: a workpiece swinging 0.1 rad on a 3.8 m rope (0.26 Hz) is pushed at
//! 6 s (its rate changed by 0.3 of its peak over 0.3 s: no frame leaves the gate, the maneuver
//! test restarts the track), seen by a 30 Hz camera 50 ms late with
//! 1.5 mm noise, from a random phase. The push changes the swing, not the rope: with the rope
//! remembered (`VsdcConfig::rope_memory`) the restarted track's bank hangs a hypothesis from the
//! pivot, length and frequency it knew; without, it relearns a long rope from the prior.
//!
//! `cargo test --release -p kvs-core --test vsdc_rope_memory -- --nocapture` prints the figures.

mod common;

use kvs_core::controller::ControllerConfig;
use kvs_core::nalgebra::Vector3;
use kvs_core::vsdc::TargetEstimator;

const LENGTH: f64 = 3.8;
const THETA0: f64 = 0.1;
const PUSH_AT: f64 = 6.0;
const PUSH_FOR: f64 = 0.3;
const SECS: f64 = 11.0;
const G: f64 = 9.80665;

/// The swing's angle per millisecond from `phase` (s into a free swing from `THETA0` at rest),
/// the push adding `push` (rad/s) to the rate over `PUSH_FOR` from `PUSH_AT`.
fn angles(phase: f64, push: f64) -> Vec<f64> {
    let dt = 1e-3;
    let w2 = G / LENGTH;
    let (mut th, mut w) = (THETA0, 0.0f64);
    let mut t = -phase;
    let mut out = Vec::new();
    while t < SECS + 0.1 {
        if t >= 0.0 {
            out.push(th);
        }
        let extra = if (PUSH_AT..PUSH_AT + PUSH_FOR).contains(&t) {
            push / PUSH_FOR
        } else {
            0.0
        };
        (th, w) = common::rk4_step(th, w, dt, |th| -w2 * th.sin() + extra);
        t += dt;
    }
    out
}

/// RMS estimate error (m) from 1 s to 5 s after the push.
fn run(seed: u64, rope_memory: bool) -> f64 {
    let mut rng = common::Rng(seed);
    let w0 = (G / LENGTH).sqrt();
    let phase = rng.uniform(0.0, 2.0 * core::f64::consts::PI / w0);
    let sign = if rng.uniform(0.0, 1.0) < 0.5 {
        -1.0
    } else {
        1.0
    };
    let th = angles(phase, sign * 0.3 * THETA0 * w0);
    let pivot = Vector3::new(1.2, 0.0, 1.1 + LENGTH);
    let point = |k: usize| pivot + Vector3::new(0.0, LENGTH * th[k].sin(), -LENGTH * th[k].cos());
    let mut cfg = ControllerConfig::default().vsdc;
    cfg.rope_memory = rope_memory;
    let mut est = TargetEstimator::new(cfg).unwrap();
    let errs = common::camera_arrivals(&mut est, &mut rng, SECS, (30.0, 0.05, 1.5e-3), point);
    let late: Vec<f64> = errs
        .iter()
        .filter(|(t, _)| *t >= PUSH_AT + 1.0 && *t < PUSH_AT + 5.0)
        .map(|e| e.1)
        .collect();
    (late.iter().map(|e| e * e).sum::<f64>() / late.len() as f64).sqrt()
}

#[test]
fn a_push_on_a_long_rope_keeps_the_rope() {
    let pairs: Vec<(f64, f64)> = (1..=12)
        .map(|seed| (run(seed, true), run(seed, false)))
        .collect();
    eprintln!("RMS from 1 s after the push:");
    let [mean_on, worst_on, mean_off, _] = common::on_off("the rope remembered", &pairs);
    // Measured: 1.91 mm mean, 3.43 worst remembered; 2.37 and 4.71 without.
    assert!(worst_on < 4e-3, "worst {:.2} mm", worst_on * 1e3);
    assert!(
        mean_on < 0.9 * mean_off,
        "remembering the rope does not help"
    );
}
