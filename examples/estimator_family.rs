//! The estimator alone on the randomized family's truths: per seed, the draw's workpiece
//! (`kvs_sim::suite::random`) seen in the base frame by its drawn camera (rate, latency,
//! Gaussian position and orientation noise; no arm, no eye-in-hand error), fused by the shipped estimator (the
//! tailored preset's, with `--set` changes); the RMS and largest position error and the RMS
//! orientation error of the current estimate from 3 s on, the two seconds after a drawn change
//! left out; after a change, when the estimator first restarted and when its estimate was back
//! under 5 mm (for 0.5 s), with the distribution over the draws. Tells the estimator's share
//! of the family's failures from the arm's (`docs/estimator.md`).
//!
//! ```text
//! cargo run --release --example estimator_family -- --from 1001 --to 1048
//! cargo run --release --example estimator_family -- --from 1035 --to 1035 --set vsdc.model.angle_std=0.2
//! ```

use std::collections::VecDeque;

use clap::Parser;
use kvs::core::imaging::{rotation_exp, rotation_log};
use kvs::core::nalgebra::{Matrix3, Vector3};
use kvs::core::vsdc::{BaseObservation, TargetEstimator};
use kvs::sim::rng::Rng;
use kvs::sim::suite::{random, with_settings, Law};

#[derive(Parser)]
#[command(about = "The estimator alone on the randomized family's truths")]
struct Args {
    /// First seed.
    #[arg(long, default_value_t = 1001)]
    from: u64,
    /// Last seed (inclusive).
    #[arg(long, default_value_t = 1048)]
    to: u64,
    /// Change one setting of the estimator's preset: `--set vsdc.gate=25` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    settings: Vec<String>,
    /// Print every frame's event and the estimate's error from this time (s) of the run on,
    /// for one second (a change's first second: `--trace 3.7`).
    #[arg(long, value_name = "T")]
    trace: Option<f64>,
    /// No frame is captured from this time (s) on: how the estimate coasts after the view is
    /// lost (`--blind 3.9`).
    #[arg(long, value_name = "T")]
    blind: Option<f64>,
}

/// What one draw's estimate did.
struct RunStats {
    /// RMS and largest position error (m), RMS orientation error (rad), from 3 s on without
    /// the two seconds after a change.
    rms: f64,
    worst: f64,
    rot: f64,
    /// After a drawn change: the first restart's capture time from the change (s; NaN without
    /// one), and when the error is back under [`BACK`] for [`BACK_HOLD`] (s from the change;
    /// NaN if never).
    restart: f64,
    back: f64,
}

/// The estimate is back after a change when its error stays under 5 mm (the suite's threshold)
/// for 0.5 s.
const BACK: f64 = 5e-3;
const BACK_HOLD: f64 = 0.5;

/// `cfg`'s estimate on `seed`'s draw.
fn run(cfg: kvs::core::vsdc::VsdcConfig, seed: u64, args: &Args) -> Result<RunStats, String> {
    let sc = random::scenario(seed).map_err(|e| e.to_string())?;
    let d = random::draw(seed);
    let [period, latency, noise, rot] = d.camera;
    let mut target = sc.target.clone();
    let mut est = TargetEstimator::new(cfg).map_err(|e| e.to_string())?;
    let mut rng = Rng::new(seed.wrapping_mul(7).wrapping_add(3));
    let r = Matrix3::identity() * (cfg.meas_pos_std[0] * cfg.meas_pos_std[0]);
    let change = d.change.map(|c| c.at());
    let (mut pending, mut next, mut seq) = (VecDeque::new(), 0.0, 0u64);
    let (mut n, mut sum, mut worst, mut sum_rot) = (0usize, 0.0, 0.0f64, 0.0);
    let (mut restart, mut under_since, mut back) = (f64::NAN, f64::NAN, f64::NAN);
    for k in 0..(sc.duration * 1e3) as usize {
        let t = k as f64 * 1e-3;
        let truth = target.state(t);
        if t + 1e-9 >= next && args.blind.is_none_or(|b| t < b) {
            next += period;
            seq += 1;
            let e = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise;
            let dr = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * rot;
            pending.push_back(BaseObservation {
                source: 0,
                seq,
                capture_time: t,
                position: truth.pose.trans + e,
                position_cov: r,
                rotation: Some(rotation_exp(&dr) * truth.pose.rot),
            });
        }
        est.predict(t);
        while let Some(o) = pending
            .front()
            .filter(|o: &&BaseObservation| o.capture_time + latency <= t + 1e-9)
            .copied()
        {
            pending.pop_front();
            let ev = est.update(&o);
            if let Some(c) = change.filter(|&c| o.capture_time >= c && restart.is_nan()) {
                if ev == kvs::core::vsdc::Event::Initialized {
                    restart = o.capture_time - c;
                }
            }
            if args.trace.is_some_and(|a| t >= a && t < a + 1.0) {
                let what = format!("frame {:.3}: {ev:?};", o.capture_time);
                trace(t, &what, &est.estimate(), &truth);
            }
        }
        let e = est.estimate();
        if args.trace.is_some_and(|a| t >= a && t < a + 1.0) && k % 20 == 0 {
            trace(t, &format!("{:?}:", e.status), &e, &truth);
        }
        let after_change = change.is_some_and(|c| t >= c && t < c + 2.0);
        if let Some(c) = change.filter(|&c| t >= c && back.is_nan()) {
            let err = (e.position - truth.pose.trans).norm();
            if !(e.is_valid() && err < BACK) {
                under_since = f64::NAN;
            } else if under_since.is_nan() {
                under_since = t - c;
            } else if t - c - under_since >= BACK_HOLD {
                back = under_since;
            }
        }
        if e.is_valid() && t >= 3.0 && !after_change {
            let err = (e.position - truth.pose.trans).norm();
            n += 1;
            sum += err * err;
            worst = worst.max(err);
            sum_rot += rotation_log(&(e.rotation * truth.pose.rot.transpose())).norm_squared();
        }
    }
    let n = n.max(1) as f64;
    Ok(RunStats {
        rms: (sum / n).sqrt(),
        worst,
        rot: (sum_rot / n).sqrt(),
        restart,
        back,
    })
}

/// One `--trace` line: the estimate's position and velocity error against `truth`, and its σ.
fn trace(t: f64, what: &str, e: &kvs::core::vsdc::Estimate, truth: &kvs::sim::TargetState) {
    println!(
        "  {t:.3} {what} error {:.1} mm, velocity error {:.0} mm/s, std {:.1} mm",
        (e.position - truth.pose.trans).norm() * 1e3,
        (e.velocity - truth.lin_vel).norm() * 1e3,
        e.position_var.sum().sqrt() * 1e3
    );
}

fn main() -> Result<(), String> {
    let args = Args::parse();
    let cfg = with_settings(
        &Law::Tailored.config().map_err(|e| e.to_string())?,
        &args.settings,
    )?
    .vsdc;
    let mut rms = Vec::new();
    let mut backs = Vec::new();
    for seed in args.from..=args.to {
        let d = random::draw(seed);
        let r = run(cfg, seed, &args)?;
        let (e, worst, rot) = (r.rms, r.worst, r.rot);
        let change = match d.change {
            Some(_) => format!(
                "; first restart {:.0} ms, back {:.2} s after the change",
                r.restart * 1e3,
                r.back
            ),
            None => String::new(),
        };
        if d.change.is_some() {
            backs.push(r.back);
        }
        println!(
            "{seed}: {:.2} m rope, {:.2} rad, {:?}, {:.0} Hz, {:.0} ms, {:.1} mm, {:.2}°: RMS {:.2} mm, worst {:.1} mm, {:.2}°{change}",
            d.length,
            d.amplitude,
            d.kind,
            1.0 / d.camera[0],
            d.camera[1] * 1e3,
            d.camera[2] * 1e3,
            d.camera[3].to_degrees(),
            e * 1e3,
            worst * 1e3,
            rot.to_degrees()
        );
        rms.push(e);
    }
    rms.sort_by(f64::total_cmp);
    let q = |p: f64| rms[((rms.len() - 1) as f64 * p).round() as usize] * 1e3;
    println!(
        "{} draws: RMS median {:.2} mm, p90 {:.2} mm, worst {:.2} mm; over 3 mm on {}",
        rms.len(),
        q(0.5),
        q(0.9),
        q(1.0),
        rms.iter().filter(|&&e| e > 3e-3).count()
    );
    // Never back counts as the longest.
    backs.sort_by(f64::total_cmp);
    let b = |p: f64| backs[((backs.len() - 1) as f64 * p).round() as usize];
    if !backs.is_empty() {
        println!(
            "{} changes: estimate back under 5 mm (for 0.5 s) median {:.2} s, p90 {:.2} s; later than 1 s on {}, never on {}",
            backs.len(),
            b(0.5),
            b(0.9),
            backs.iter().filter(|&&x| x.is_nan() || x > 1.0).count(),
            backs.iter().filter(|x| x.is_nan()).count()
        );
    }
    Ok(())
}
