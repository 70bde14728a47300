//! VSDC's pendulum model on swings of known truth: a large swing against the per-axis
//! oscillator, acquisition at a turning point without a restart, a long rope found by the bank,
//! the orientation in the rope frame, and the rope frame's angular velocity.

mod common;

use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{
    BaseObservation, MotionModel, OrientationConfig, Status, TargetEstimator, VsdcConfig,
};

#[test]
fn pendulum_model_follows_a_large_swing_better_than_the_per_axis_oscillator() {
    // A point 1.1 m below a pivot swinging ±0.3 rad (ω ≈ 3 rad/s) about the base x axis: its
    // horizontal motion has a 3ω harmonic and its vertical one runs at 2ω, which the per-axis
    // oscillator can only approximate. 1 mm noise, 30 Hz, 33 ms latency.
    let (g, l, pivot) = (9.80665, 1.1, Vector3::new(1.2, 0.0, 2.4));
    let wn2 = g / l;
    let mut th = [0.3, 0.0];
    let mut truth = Vec::new();
    for _ in 0..12000 {
        truth.push(th);
        swing_step(&mut th, wn2, 0.02);
    }
    let pos = |k: usize| pivot + Vector3::new(0.0, truth[k][0].sin(), -truth[k][0].cos()) * l;
    let vel =
        |k: usize| Vector3::new(0.0, truth[k][0].cos(), truth[k][0].sin()) * (l * truth[k][1]);
    let mut noise = common::Rng(11);
    let run = |model: MotionModel, noise: &mut common::Rng| {
        let mut est = TargetEstimator::new(VsdcConfig {
            model,
            orientation: None,
            ..VsdcConfig::oscillator()
        })
        .unwrap();
        let (mut ep, mut ev, mut n) = (0.0, 0.0, 0.0);
        for k in 0..truth.len() {
            let t = k as f64 * 1e-3;
            est.predict(t);
            if k >= 33 && k % 33 == 0 {
                let kc = k - 33;
                est.update(&BaseObservation {
                    source: 0,
                    seq: k as u64,
                    capture_time: kc as f64 * 1e-3,
                    position: pos(kc) + noise.vec3(1.7e-3),
                    position_cov: Matrix3::from_diagonal_element(1e-6),
                    rotation: None,
                });
            }
            if k > 6000 {
                let e = est.estimate();
                ep += (e.position - pos(k)).norm_squared();
                ev += (e.velocity - vel(k)).norm_squared();
                n += 1.0;
            }
        }
        ((ep / n).sqrt(), (ev / n).sqrt(), est.estimate())
    };
    let (p_osc, v_osc, _) = run(MotionModel::SWING_OSCILLATOR, &mut noise);
    let (p_pend, v_pend, e) = run(MotionModel::HANGING_PENDULUM, &mut noise);
    println!("oscillator {p_osc:.2e} m {v_osc:.2e} m/s; pendulum {p_pend:.2e} m {v_pend:.2e} m/s");
    assert!(p_pend < 0.7 * p_osc, "position {p_pend} vs {p_osc}");
    assert!(v_pend < 0.5 * v_osc, "velocity {v_pend} vs {v_osc}");
    assert!(p_pend < 1.5e-3, "{p_pend}");
    // The swing frequency is learnt: ω = √(g/ℓ).
    assert!(
        (e.oscillator[1][0] - wn2.sqrt()).abs() < 0.05,
        "{:?}",
        e.oscillator
    );
}

/// One RK4 step of 1 ms on `θ̈ = −ωₙ² sin θ − b θ̇`.
fn swing_step(th: &mut [f64; 2], wn2: f64, b: f64) {
    let f = |x: [f64; 2]| [x[1], -wn2 * x[0].sin() - b * x[1]];
    let h = 1e-3;
    let k1 = f(*th);
    let k2 = f([th[0] + 0.5 * h * k1[0], th[1] + 0.5 * h * k1[1]]);
    let k3 = f([th[0] + 0.5 * h * k2[0], th[1] + 0.5 * h * k2[1]]);
    let k4 = f([th[0] + h * k3[0], th[1] + h * k3[1]]);
    th[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
    th[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
}

/// A point `length` below its pivot swinging about the base x axis from rest at `theta0` (a
/// turning point), ζ = 0.01: positions at every ms for `secs`.
fn swing_truth(length: f64, theta0: f64, secs: f64) -> Vec<Vector3<f64>> {
    let (g, pivot) = (9.80665, Vector3::new(1.2, 0.0, 1.2 + length));
    let wn2 = g / length;
    let mut th = [theta0, 0.0];
    let mut out = Vec::new();
    for _ in 0..(secs / 1e-3) as usize {
        out.push(pivot + Vector3::new(0.0, th[0].sin(), -th[0].cos()) * length);
        swing_step(&mut th, wn2, 0.02 * wn2.sqrt());
    }
    out
}

/// The 30 Hz camera of the swing tests, 33 ms late: at tick `k` (1 ms), the index of the
/// capture delivered now, if one is.
fn delivered(k: usize) -> Option<usize> {
    (k >= 33 && (k - 33).is_multiple_of(33)).then(|| k - 33)
}

/// A measurement captured at tick `kc` (5 mm configured, as the eye-in-hand default).
fn frame(kc: usize, position: Vector3<f64>, rotation: Option<Matrix3<f64>>) -> BaseObservation {
    BaseObservation {
        source: 0,
        seq: kc as u64,
        capture_time: kc as f64 * 1e-3,
        position,
        position_cov: Matrix3::from_diagonal_element(25e-6),
        rotation,
    }
}

/// Runs the pendulum estimator on `truth` (30 Hz, 33 ms late, uniform noise of half-width
/// `noise`; 5 mm configured, as the eye-in-hand default) and returns the RMS error over each window
/// `[a, b)` (s) and the filter starts.
fn run_swing(
    cfg: VsdcConfig,
    truth: &[Vector3<f64>],
    noise: f64,
    seed: u64,
    windows: &[(f64, f64)],
) -> SwingRun {
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut rng = common::Rng(seed);
    let mut sums = vec![(0.0, 0usize); windows.len()];
    for (k, p) in truth.iter().enumerate() {
        let t = k as f64 * 1e-3;
        est.predict(t);
        if let Some(kc) = delivered(k) {
            est.update(&frame(kc, truth[kc] + rng.vec3(noise), None));
        }
        if est.estimate().status == Status::Uninitialized {
            continue;
        }
        let e = (est.estimate().position - p).norm_squared();
        for (w, s) in windows.iter().zip(sums.iter_mut()) {
            if t >= w.0 && t < w.1 {
                s.0 += e;
                s.1 += 1;
            }
        }
    }
    let rms = sums.iter().map(|(s, n)| (s / *n as f64).sqrt()).collect();
    (rms, est.estimate().counters.restarts)
}

fn pendulum_config() -> VsdcConfig {
    VsdcConfig {
        model: MotionModel::HANGING_PENDULUM,
        orientation: None,
        ..VsdcConfig::oscillator()
    }
}

/// What [`run_swing`] returns: the RMS error per window and the filter starts.
type SwingRun = (Vec<f64>, u64);

/// [`run_swing`] with the default pendulum configuration and with `other`, on seeds 1–6:
/// `(seed, (rms, starts), (rms_other, starts_other))`.
fn against(
    other: VsdcConfig,
    truth: &[Vector3<f64>],
    windows: &[(f64, f64)],
) -> Vec<(u64, SwingRun, SwingRun)> {
    (1..=6)
        .map(|seed| {
            let ours = run_swing(pendulum_config(), truth, 1.7e-3, seed, windows);
            let theirs = run_swing(other, truth, 1.7e-3, seed, windows);
            println!("seed {seed}: {ours:.4?}; {theirs:.4?}");
            (seed, ours, theirs)
        })
        .collect()
}

#[test]
fn a_swing_seen_first_at_its_turning_point_is_acquired_without_a_restart() {
    // From rest at the prior, a filter that first sees the swing at a turning point diverges
    // within 0.3 s (its innovations pass the gate) and restarts; the kinematic restart takes
    // the swing's phase from its first 0.167 s (fused at 0.2 s) and keeps the first track:
    // 1.8–3.1 mm RMS over 0.3–0.6 s against 48–72 mm from rest. 6 seeds.
    let old = VsdcConfig {
        kinematic_span: 0.0,
        hypotheses: 0,
        update_iterations: 1,
        ..pendulum_config()
    };
    let truth = swing_truth(1.1, 0.3, 1.5);
    for (seed, (rms, starts), (rms_old, starts_old)) in
        against(old, &truth, &[(0.3, 0.6), (0.6, 1.5)])
    {
        assert_eq!(starts, 1, "seed {seed}");
        assert!(rms[0] < 8e-3 && rms[1] < 4e-3, "seed {seed}: {rms:?}");
        // The failure it removes is real: the filter from rest restarts on every seed.
        assert!(starts_old >= 2 && rms_old[0] > 3.0 * rms[0], "seed {seed}");
    }
}

#[test]
fn a_long_rope_is_found_by_the_bank_of_frequency_hypotheses() {
    // A 2.8 m rope (0.30 Hz) against the prior's 1.1 m ± 0.5 m: a single filter needs seconds
    // to move its length that far (its length is seen only through the swing's vertical rise);
    // the hypothesis at ω ≈ 1.9 rad/s starts near it. 6 seeds, 1 mm noise.
    let single = VsdcConfig {
        hypotheses: 0,
        ..pendulum_config()
    };
    let truth = swing_truth(2.8, 0.11, 6.0);
    for (seed, (rms, _), (rms_single, _)) in against(single, &truth, &[(1.0, 3.0), (3.0, 6.0)]) {
        assert!(rms[1] < 2.5e-3, "seed {seed}: {rms:?}");
        assert!(
            rms[0] < 0.6 * rms_single[0],
            "seed {seed}: {rms:?} vs {rms_single:?}"
        );
    }
}

/// The swing of [`swing_truth`] as poses: the workpiece hangs in the rope frame `R_x(θ)` and
/// twists slowly about the rope (0.05 rad/s), its grasp frame turned −90° about y.
fn swing_pose_truth(length: f64, theta0: f64, secs: f64) -> Vec<(Vector3<f64>, Matrix3<f64>)> {
    let positions = swing_truth(length, theta0, secs);
    let grasp =
        kvs_core::imaging::rotation_exp(&Vector3::new(0.0, -core::f64::consts::FRAC_PI_2, 0.0));
    positions
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let pivot = Vector3::new(1.2, 0.0, 1.2 + length);
            let d = (p - pivot) / length;
            let theta = d.y.atan2(-d.z);
            let twist = 0.05 * k as f64 * 1e-3;
            let r = kvs_core::imaging::rotation_exp(&Vector3::new(theta, 0.0, 0.0))
                * kvs_core::imaging::rotation_exp(&Vector3::new(0.0, 0.0, twist))
                * grasp;
            (*p, r)
        })
        .collect()
}

/// Orientation RMS error (rad) of the estimator on `truth` over `[from, end)`: 30 Hz, 33 ms late,
/// 1 mm position noise and uniform rotation noise of half-width `rot_noise` per axis.
fn orientation_rms(
    cfg: VsdcConfig,
    truth: &[(Vector3<f64>, Matrix3<f64>)],
    rot_noise: f64,
    seed: u64,
    from: f64,
) -> f64 {
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut rng = common::Rng(seed);
    let (mut s, mut n) = (0.0, 0.0);
    for (k, (_, r)) in truth.iter().enumerate() {
        let t = k as f64 * 1e-3;
        est.predict(t);
        if let Some(kc) = delivered(k) {
            let (p, rc) = truth[kc];
            let p = p + rng.vec3(1.7e-3);
            let rc = kvs_core::imaging::rotation_exp(&rng.vec3(rot_noise)) * rc;
            est.update(&frame(kc, p, Some(rc)));
        }
        if t >= from {
            let e = est.estimate();
            s += kvs_core::imaging::rotation_log(&(e.rotation * r.transpose())).norm_squared();
            n += 1.0;
        }
    }
    (s / n).sqrt()
}

#[test]
fn orientation_in_the_rope_frame_beats_the_chart_oscillator_on_a_noisy_camera() {
    // 0.6° (std) rotation noise per axis: the pendulum's angles come from the position, which
    // fixes them far better; what is left to the camera's rotation is the slow twist. 6 seeds,
    // RMS from 2 s to 6 s.
    let truth = swing_pose_truth(1.1, 0.3, 6.0);
    let noise = 0.6f64.to_radians() * 3f64.sqrt();
    let rope = VsdcConfig {
        orientation: Some(OrientationConfig {
            meas_std: 0.6f64.to_radians(),
            ..OrientationConfig::default()
        }),
        ..pendulum_config()
    };
    let chart = VsdcConfig {
        orientation: Some(OrientationConfig {
            rope: false,
            ..rope.orientation.unwrap()
        }),
        ..rope
    };
    for seed in 1..=6 {
        let a = orientation_rms(rope, &truth, noise, seed, 2.0);
        let b = orientation_rms(chart, &truth, noise, seed, 2.0);
        println!(
            "seed {seed}: rope {:.3}°, chart {:.3}°",
            a.to_degrees(),
            b.to_degrees()
        );
        assert!(a < 0.75 * b, "seed {seed}: {a} vs {b}");
        assert!(a.to_degrees() < 0.5, "seed {seed}: {a}");
    }
}

#[test]
fn rope_frame_angular_velocity_is_the_rotation_derivative() {
    // Between measurements the estimate coasts: its angular velocity must be the derivative of
    // its rotation, `Ṙ Rᵀ = [ω]×` (central differences over ±1 ms).
    let truth = swing_pose_truth(1.1, 0.3, 2.0);
    let cfg = VsdcConfig {
        orientation: Some(OrientationConfig::default()),
        ..pendulum_config()
    };
    let mut est = TargetEstimator::new(cfg).unwrap();
    let mut rng = common::Rng(3);
    for k in 0..1500 {
        est.predict(k as f64 * 1e-3);
        if let Some(kc) = delivered(k) {
            est.update(&frame(kc, truth[kc].0 + rng.vec3(1e-3), Some(truth[kc].1)));
        }
    }
    let t = 1.499;
    let at = |dt: f64| {
        let mut e = est;
        e.predict(t + dt);
        e.estimate()
    };
    let (em, e0, ep) = (at(1e-3), at(2e-3), at(3e-3));
    let w = (ep.rotation - em.rotation) / 2e-3 * e0.rotation.transpose();
    let w = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
    assert!(
        (w - e0.angular_velocity).norm() < 1e-3 * e0.angular_velocity.norm().max(0.1),
        "{w} vs {}",
        e0.angular_velocity
    );
    assert!(e0.angular_velocity.norm() > 0.1, "the swing turns it");
}
