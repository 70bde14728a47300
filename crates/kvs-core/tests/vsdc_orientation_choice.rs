//! The orientation of a workpiece on a rope, estimated two ways and the estimate taking the one
//! the rotation measurements favour (`OrientationConfig::choose`, `estimator/twin.rs`). On a
//! short rope with noisy positions the rope frame's angles (positions over the rope's length)
//! are the noisier, and the direct filter of the measured rotation wins; on a long rope with
//! precise positions the rope frame wins and the choice must not cost it.
//!
//! Truth: a point pendulum swinging in a vertical plane of random azimuth, the workpiece turning
//! with its rope; frames of its position and rotation with Gaussian noise at a random rate and
//! latency. 12 seeds per kind, the estimate's RMS orientation error from 5 s to 12 s with the
//! choice on and off (the rope frame alone).
//!
//! `cargo test --release -p kvs-core --test vsdc_orientation_choice -- --nocapture` prints the
//! figures.

mod common;

use std::collections::VecDeque;

use kvs_core::controller::ControllerConfig;
use kvs_core::imaging::{rotation_exp, rotation_log};
use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{BaseObservation, TargetEstimator};

const SECS: f64 = 12.0;
const STEADY_FROM: f64 = 5.0;

/// The draw's ranges: rope length (m), swing angle (rad), position and rotation noise (m, rad).
struct Kind {
    length: [f64; 2],
    angle: [f64; 2],
    position_noise: [f64; 2],
    rotation_noise: [f64; 2],
}

const SHORT: Kind = Kind {
    length: [0.2, 0.35],
    angle: [0.3, 0.6],
    position_noise: [2e-3, 3e-3],
    rotation_noise: [0.3 * DEG, 0.5 * DEG],
};

const LONG: Kind = Kind {
    length: [1.5, 3.0],
    angle: [0.1, 0.2],
    position_noise: [0.7e-3, 1.5e-3],
    rotation_noise: [0.4 * DEG, 0.6 * DEG],
};

const DEG: f64 = core::f64::consts::PI / 180.0;

/// The estimate's RMS orientation error (rad) over the steady window.
fn run(kind: &Kind, seed: u64, choose: bool) -> f64 {
    let mut rng = common::Rng(seed);
    let u = |rng: &mut common::Rng, r: [f64; 2]| rng.uniform(r[0], r[1]);
    let length = u(&mut rng, kind.length);
    let angle = u(&mut rng, kind.angle);
    let noise = u(&mut rng, kind.position_noise);
    let rot_noise = u(&mut rng, kind.rotation_noise);
    let hz = rng.uniform(30.0, 45.0);
    let latency = rng.uniform(0.03, 0.06);
    let phase = rng.uniform(0.0, 2.0);
    let yaw = rng.uniform(0.0, core::f64::consts::TAU);
    let th = common::pendulum_angles(length, angle, f64::INFINITY, SECS + phase + 0.1);
    let skip = (phase * 1e3) as usize;
    let dir = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    // The workpiece turns with its rope: `−ẑ` onto the rope's direction, about `dir × ẑ`.
    let axis = dir.cross(&Vector3::z());
    let pivot = Vector3::new(1.2, 0.1, 1.1 + length);
    let hang = rotation_exp(&Vector3::new(0.0, -core::f64::consts::FRAC_PI_2, 0.0));
    let truth = |k: usize| {
        let t = th[k + skip];
        let p = pivot + dir * (length * t.sin()) - Vector3::z() * (length * t.cos());
        (p, rotation_exp(&(axis * t)) * hang)
    };
    let mut cfg = ControllerConfig::default().vsdc;
    cfg.orientation.as_mut().unwrap().choose = choose;
    let mut est = TargetEstimator::new(cfg).unwrap();
    let r = Matrix3::identity() * (cfg.meas_pos_std[0] * cfg.meas_pos_std[0]);
    let (mut pending, mut next, mut seq) = (VecDeque::new(), 0.0, 0u64);
    let (mut n, mut sum) = (0usize, 0.0);
    for k in 0..(SECS * 1e3) as usize {
        let t = k as f64 * 1e-3;
        let (p, rot) = truth(k);
        if t + 1e-9 >= next {
            next += 1.0 / hz;
            seq += 1;
            pending.push_back(BaseObservation {
                source: 0,
                seq,
                capture_time: t,
                position: p + rng.normal3(noise),
                position_cov: r,
                rotation: Some(rotation_exp(&rng.normal3(rot_noise)) * rot),
            });
        }
        est.predict(t);
        while let Some(o) = pending
            .front()
            .filter(|o: &&BaseObservation| o.capture_time + latency <= t + 1e-9)
            .copied()
        {
            pending.pop_front();
            est.update(&o);
        }
        let e = est.estimate();
        if t >= STEADY_FROM && e.is_valid() {
            sum += rotation_log(&(e.rotation * rot.transpose())).norm_squared();
            n += 1;
        }
    }
    (sum / n as f64).sqrt()
}

/// The mean RMS over 12 seeds with the choice on and off, and the worst with it on (rad).
fn means(kind: &Kind, what: &str) -> (f64, f64, f64) {
    let (mut on, mut off, mut worst) = (0.0, 0.0, 0.0f64);
    for seed in 1..=12u64 {
        let (a, b) = (run(kind, seed, true), run(kind, seed, false));
        eprintln!(
            "{what} {seed:2}: {:.2}° chosen, {:.2}° rope frame",
            a.to_degrees(),
            b.to_degrees()
        );
        on += a / 12.0;
        off += b / 12.0;
        worst = worst.max(a);
    }
    eprintln!(
        "{what}: mean {:.2}° chosen, {:.2}° rope frame",
        on.to_degrees(),
        off.to_degrees()
    );
    (on, off, worst)
}

#[test]
fn on_a_short_rope_the_direct_filter_is_taken() {
    let (on, off, worst) = means(&SHORT, "short rope");
    assert!(
        on < 0.4 * off,
        "{:.2}° against {:.2}°",
        on.to_degrees(),
        off.to_degrees()
    );
    assert!(
        worst < 1f64.to_radians(),
        "worst {:.2}°",
        worst.to_degrees()
    );
}

#[test]
fn on_a_long_rope_the_choice_costs_the_rope_frame_nothing() {
    let (on, off, _) = means(&LONG, "long rope");
    assert!(
        on <= 1.1 * off,
        "{:.2}° against {:.2}°",
        on.to_degrees(),
        off.to_degrees()
    );
}
