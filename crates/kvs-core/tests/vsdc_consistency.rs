//! The estimator judged as an estimator: Monte-Carlo consistency (Bar-Shalom, Li & Kirubarajan,
//! *Estimation with Applications to Tracking and Navigation*, §5.4) of the shipped motion models
//! on truths drawn from the models themselves (process noise of the configured PSD, measurement
//! noise of the configured variance, the shipped 30 Hz camera 33 ms late).
//!
//! Over `RUNS` independent runs, at each fused measurement after the burn-in:
//! - NIS: the run-average of the position innovation's Mahalanobis² (the gate's own statistic)
//!   times `RUNS` is χ²(3·RUNS) for a consistent filter;
//! - NEES: per axis, the run-average of `e²/σ²` of the current (33 ms predicted) estimate's
//!   position, velocity and orientation against the truth times `RUNS` is χ²(RUNS) (the
//!   estimate exposes the marginal variances, so each axis is tested on its own).
//!
//! A consistent filter has each average inside its two-sided 95 % band on 95 % of the instants;
//! the test asks for 80 % (neighbouring instants are correlated over a few frames, so of the 120
//! instants about 30 are independent, and 80 % is about the 1st percentile of a binomial's
//! fraction of 30 draws at 95 %) and the time-average within 15 % of its expectation (too confident or too
//! cautious). What fails today is listed per model and written up in `docs/estimator.md`.

mod common;

use common::Rng;
use kvs_core::controller::ControllerConfig;
use kvs_core::imaging::{rotation_exp, rotation_log};
use kvs_core::nalgebra::{Matrix3, Vector3};
use kvs_core::vsdc::{BaseObservation, Event, MotionModel, Rejection, TargetEstimator, VsdcConfig};

const DT: f64 = 1e-3;
const RUNS: usize = 48;
const SECS: f64 = 8.0;
/// After the bank's window (3 s) and the refit.
const BURN_IN: f64 = 4.0;
const LATENCY: f64 = 0.033;

/// The χ² quantile of `k` degrees of freedom at the standard normal quantile `z`
/// (Wilson–Hilferty: relative error below 1e-3 for k ≥ 40).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The two-sided 95 % band of the average of `RUNS` χ²(`dof`) draws.
fn band(dof: f64) -> [f64; 2] {
    let k = dof * RUNS as f64;
    let z = 1.959_963_984_540_054;
    [
        chi2_quantile(k, -z) / RUNS as f64,
        chi2_quantile(k, z) / RUNS as f64,
    ]
}

/// A truth that the estimator's model describes, advanced by 1 ms with process noise.
trait Truth {
    fn step(&mut self, rng: &mut Rng);
    fn position(&self) -> Vector3<f64>;
    fn velocity(&self) -> Vector3<f64>;
    fn rotation(&self) -> Matrix3<f64>;
}

/// The pendulum model's own dynamics: `θ̈ = −k sin θ − b θ̇ + w` about x and y, w white of PSD
/// `psd (ℓ₀/ℓ)²` (the model's process noise at the rope `ℓ`); the point `pivot + ℓ R_x(θx) R_y(θy) (0, 0, −1)`, `k ℓ = g`; the workpiece's rotation
/// the rope frame's times a twist driven by white angular acceleration of PSD `twist_psd`.
struct Pendulum {
    th: [f64; 2],
    rate: [f64; 2],
    k: f64,
    b: f64,
    len: f64,
    pivot: Vector3<f64>,
    psd: f64,
    twist: Matrix3<f64>,
    twist_rate: Vector3<f64>,
    twist_psd: f64,
}

/// The shipped prior's rope length (m): `g / ω²` at its ω = 3 rad/s.
const PRIOR_LENGTH: f64 = 9.80665 / 9.0;

impl Pendulum {
    fn draw(rng: &mut Rng, psd: f64, twist_psd: f64) -> Self {
        let omega = rng.uniform(2.2, 4.0);
        let amp = rng.uniform(0.15, 0.35);
        let phase = rng.uniform(0.0, core::f64::consts::TAU);
        Self {
            th: [amp * phase.cos(), 0.3 * amp * (phase + 0.9).sin()],
            rate: [
                -amp * omega * phase.sin(),
                0.3 * amp * omega * (phase + 0.9).cos(),
            ],
            k: omega * omega,
            b: 2.0 * 0.02 * omega,
            len: 9.80665 / (omega * omega),
            pivot: Vector3::new(1.2, rng.uniform(-0.1, 0.1), 2.3),
            // The model's: `psd` at the prior's rope, the same linear acceleration on this one.
            psd: psd * (PRIOR_LENGTH * omega * omega / 9.80665).powi(2),
            twist: rotation_exp(&Vector3::new(0.0, -core::f64::consts::FRAC_PI_2, 0.0)),
            twist_rate: Vector3::zeros(),
            twist_psd,
        }
    }
    fn frame(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let rx = rotation_exp(&Vector3::new(self.th[0], 0.0, 0.0));
        let ry = rotation_exp(&Vector3::new(0.0, self.th[1], 0.0));
        let w = Vector3::x() * self.rate[0] + rx * Vector3::y() * self.rate[1];
        (rx * ry, w)
    }
}

impl Truth for Pendulum {
    fn step(&mut self, rng: &mut Rng) {
        for a in 0..2 {
            let w = rng.normal() * (self.psd / DT).sqrt();
            self.rate[a] += (-self.k * self.th[a].sin() - self.b * self.rate[a] + w) * DT;
            self.th[a] += self.rate[a] * DT;
        }
        self.twist_rate += rng.normal3((self.twist_psd / DT).sqrt()) * DT;
        self.twist *= rotation_exp(&(self.twist_rate * DT));
    }
    fn position(&self) -> Vector3<f64> {
        self.pivot + self.frame().0 * Vector3::new(0.0, 0.0, -self.len)
    }
    fn velocity(&self) -> Vector3<f64> {
        let (r, w) = self.frame();
        w.cross(&(r * Vector3::new(0.0, 0.0, -self.len)))
    }
    fn rotation(&self) -> Matrix3<f64> {
        self.frame().0 * self.twist
    }
}

/// The per-axis oscillator model: `ÿ = −ω² y − 2ζω ẏ + w` about a fixed centre per axis, for
/// the position (PSD `psd`) and the rotation vector of a world chart (PSD `rot_psd`).
struct Oscillator {
    c: Vector3<f64>,
    y: Vector3<f64>,
    v: Vector3<f64>,
    omega: Vector3<f64>,
    psd: f64,
    r_ref: Matrix3<f64>,
    phi: Vector3<f64>,
    phi_rate: Vector3<f64>,
    rot_omega: f64,
    rot_psd: f64,
}

impl Oscillator {
    fn draw(rng: &mut Rng, psd: f64, rot_psd: f64) -> Self {
        let omega = Vector3::from_fn(|_, _| rng.uniform(2.2, 4.0));
        let amp = Vector3::new(0.05, 0.3, 0.02)
            .component_mul(&Vector3::from_fn(|_, _| rng.uniform(0.5, 1.0)));
        let phase = Vector3::from_fn(|_, _| rng.uniform(0.0, core::f64::consts::TAU));
        let rot_omega = rng.uniform(2.2, 4.0);
        Self {
            c: Vector3::new(1.2, 0.0, 1.2),
            y: amp.component_mul(&phase.map(f64::cos)),
            v: -amp
                .component_mul(&omega)
                .component_mul(&phase.map(f64::sin)),
            omega,
            psd,
            r_ref: rotation_exp(&Vector3::new(0.0, -core::f64::consts::FRAC_PI_2, 0.0)),
            phi: Vector3::new(0.2 * phase[1].cos(), 0.0, 0.0),
            phi_rate: Vector3::new(-0.2 * rot_omega * phase[1].sin(), 0.0, 0.0),
            rot_omega,
            rot_psd,
        }
    }
}

impl Truth for Oscillator {
    fn step(&mut self, rng: &mut Rng) {
        let zeta = 0.02;
        let w = rng.normal3((self.psd / DT).sqrt());
        let a = -self.omega.component_mul(&self.omega).component_mul(&self.y)
            - 2.0 * zeta * self.omega.component_mul(&self.v)
            + w;
        self.v += a * DT;
        self.y += self.v * DT;
        let (k, b) = (self.rot_omega * self.rot_omega, 2.0 * zeta * self.rot_omega);
        let wr = rng.normal3((self.rot_psd / DT).sqrt());
        self.phi_rate += (-self.phi * k - self.phi_rate * b + wr) * DT;
        self.phi += self.phi_rate * DT;
    }
    fn position(&self) -> Vector3<f64> {
        self.c + self.y
    }
    fn velocity(&self) -> Vector3<f64> {
        self.v
    }
    fn rotation(&self) -> Matrix3<f64> {
        rotation_exp(&self.phi) * self.r_ref
    }
}

/// Per instant (fused measurement after the burn-in), the run-averages of the statistics.
#[derive(Default)]
struct Averages {
    nis: Vec<f64>,
    /// position, velocity, orientation: per axis.
    nees: [Vec<[f64; 3]>; 3],
    /// Measurements gated out after the burn-in, of `RUNS ×` the instants.
    gated: usize,
    /// Runs whose filter restarted after the burn-in.
    lost: usize,
    /// Tracks replaced after the burn-in by the small-swing check's filter (a designed
    /// handover, not a loss: the fit found the track's rope wrong; the run goes on, judged on
    /// the new track).
    fit_takeovers: usize,
}

/// Runs `RUNS` seeded runs of `cfg` against truths from `draw`; every run's camera is the
/// shipped 30 Hz, 33 ms late, with Gaussian noise of the configured standard deviations.
/// `cov`: the position noise's covariance in the base frame (default: the configured standard
/// deviation on each axis), drawn as `L n` with `L` its Cholesky factor and handed to the
/// estimator with each measurement.
fn monte_carlo<T: Truth>(
    cfg: &VsdcConfig,
    seed0: u64,
    cov: Option<Matrix3<f64>>,
    draw: impl Fn(&mut Rng) -> T,
) -> Averages {
    let pos_std = cfg.meas_pos_std[0];
    let cov = cov.unwrap_or_else(|| Matrix3::from_diagonal_element(pos_std * pos_std));
    let chol = cov.cholesky().expect("a covariance").l();
    let rot_std = cfg.orientation.map(|o| o.meas_std);
    let frames = (SECS * 30.0) as usize;
    let judged = |k: usize| k as f64 / 30.0 >= BURN_IN;
    let n_judged = (0..frames).filter(|&k| judged(k)).count();
    let mut sums = Averages {
        nis: vec![0.0; n_judged],
        nees: core::array::from_fn(|_| vec![[0.0; 3]; n_judged]),
        gated: 0,
        lost: 0,
        fit_takeovers: 0,
    };
    for run in 0..RUNS {
        let mut rng = Rng(seed0 + run as u64);
        let mut truth = draw(&mut rng);
        let mut est = TargetEstimator::new(*cfg).unwrap();
        let mut pending: std::collections::VecDeque<BaseObservation> = Default::default();
        let mut next_frame = 0usize;
        for tick in 0..=(SECS / DT).round() as usize {
            let t = tick as f64 * DT;
            if tick > 0 {
                truth.step(&mut rng);
            }
            if next_frame < frames && (tick as f64 - next_frame as f64 * 1e3 / 30.0).abs() < 0.5 {
                pending.push_back(BaseObservation {
                    source: 0,
                    seq: next_frame as u64 + 1,
                    capture_time: t,
                    position: truth.position() + chol * rng.normal3(1.0),
                    position_cov: cov,
                    rotation: rot_std.map(|s| rotation_exp(&rng.normal3(s)) * truth.rotation()),
                });
                next_frame += 1;
            }
            // The truth at each capture is what arrives LATENCY later; the estimate at arrival is
            // its 33 ms prediction, judged against the truth now.
            est.predict(t);
            let Some(o) = pending
                .front()
                .filter(|o| o.capture_time + LATENCY <= t + 1e-9)
                .copied()
            else {
                continue;
            };
            pending.pop_front();
            let fits = est.estimate().counters.swing_fits;
            let ev = est.update(&o);
            let k = o.seq as usize - 1;
            if !judged(k) {
                continue;
            }
            let taken_over = est.estimate().counters.swing_fits > fits;
            // A gated-out measurement still has its innovation recorded (the NIS is the gate's
            // statistic before it is cut); at the shipped 99.9 % gate a consistent filter rejects
            // one in a thousand.
            match ev {
                Event::Fused => {}
                Event::Rejected(Rejection::Outlier) => sums.gated += 1,
                Event::Initialized if taken_over => {
                    eprintln!("run {run} frame {k}: taken over by the small-swing fit");
                    sums.fit_takeovers += 1;
                }
                other => {
                    eprintln!("run {run} frame {k}: {other:?} (the filter restarted)");
                    sums.lost += 1;
                    break;
                }
            }
            let i = k - (frames - n_judged);
            let e = est.estimate();
            sums.nis[i] += e.innovation.d2_position / RUNS as f64;
            let ep = truth.position() - e.position;
            let ev = truth.velocity() - e.velocity;
            let er = rotation_log(&(truth.rotation() * e.rotation.transpose()));
            for a in 0..3 {
                sums.nees[0][i][a] += ep[a] * ep[a] / e.position_var[a] / RUNS as f64;
                sums.nees[1][i][a] += ev[a] * ev[a] / e.velocity_var[a] / RUNS as f64;
                if rot_std.is_some() {
                    sums.nees[2][i][a] += er[a] * er[a] / e.orientation_var[a] / RUNS as f64;
                }
            }
        }
    }
    sums
}

/// Fraction of instants inside the band, and the time-average.
fn judge(xs: impl Iterator<Item = f64> + Clone, dof: f64) -> (f64, f64) {
    let [lo, hi] = band(dof);
    let n = xs.clone().count() as f64;
    let inside = xs.clone().filter(|&x| x >= lo && x <= hi).count() as f64;
    (inside / n, xs.sum::<f64>() / n)
}

/// Checks every statistic but those in `known` (inconsistencies measured and written up in
/// `docs/estimator.md`, each still printed; one that starts to pass must leave the list, so the
/// list cannot hide a regression nor outlive a fix). `lost`: runs whose filter restarted on its
/// own model's truth (five consecutive 99.9 % gate failures: never, for a consistent filter).
fn assert_consistent(name: &str, a: &Averages, with_rotation: bool, known: &[&str]) {
    let mut report = Vec::new();
    let (mut bad, mut fixed) = (Vec::new(), Vec::new());
    let mut check = |what: &str, xs: Vec<f64>, dof: f64| {
        let (frac, mean) = judge(xs.iter().copied(), dof);
        let ok = frac >= 0.80 && (mean / dof - 1.0).abs() <= 0.15;
        let line = format!(
            "{name} {what}: {:.0} % inside, mean {mean:.2} (dof {dof})",
            100.0 * frac
        );
        match (ok, known.contains(&what)) {
            (false, false) => bad.push(line.clone()),
            (true, true) => fixed.push(line.clone()),
            _ => {}
        }
        report.push(line);
    };
    check("NIS position", a.nis.clone(), 3.0);
    let kinds = ["position", "velocity", "orientation"];
    for (j, kind) in kinds.iter().enumerate() {
        if j == 2 && !with_rotation {
            continue;
        }
        for (ax, axis) in ["x", "y", "z"].iter().enumerate() {
            let what = format!("NEES {kind} {axis}");
            check(&what, a.nees[j].iter().map(|v| v[ax]).collect(), 1.0);
        }
    }
    let total = a.nis.len() * RUNS;
    report.push(format!(
        "{name} gated out: {} of {total} (a consistent filter: about {:.0}); runs lost: {}; \
         tracks taken over by the small-swing fit: {}",
        a.gated,
        total as f64 * 1e-3,
        a.lost,
        a.fit_takeovers
    ));
    println!("{}", report.join("\n"));
    match (a.lost > 0, known.contains(&"lost")) {
        (true, false) => bad.push(format!("{name}: {} runs lost", a.lost)),
        (false, true) => fixed.push(format!("{name}: no run lost")),
        _ => {}
    }
    assert!(bad.is_empty(), "inconsistent: {bad:#?}");
    assert!(
        fixed.is_empty(),
        "consistent now, take out of `known`: {fixed:#?}"
    );
}

fn shipped() -> VsdcConfig {
    ControllerConfig::default().vsdc
}

fn pendulum_psds(cfg: &VsdcConfig) -> (f64, f64) {
    let MotionModel::Pendulum { ang_accel_psd, .. } = cfg.model else {
        unreachable!()
    };
    (ang_accel_psd, cfg.orientation.unwrap().twist_psd)
}

#[test]
fn the_shipped_pendulum_with_its_bank_is_consistent() {
    let cfg = shipped();
    assert!(cfg.hypotheses > 1);
    let (psd, twist) = pendulum_psds(&cfg);
    let a = monte_carlo(&cfg, 10_000, None, |r| Pendulum::draw(r, psd, twist));
    assert_consistent(
        "pendulum+bank",
        &a,
        true,
        &["NEES position z", "NEES velocity z", "NEES orientation x"],
    );
}

#[test]
fn the_pendulum_without_a_bank_is_consistent() {
    let cfg = VsdcConfig {
        hypotheses: 1,
        ..shipped()
    };
    let (psd, twist) = pendulum_psds(&cfg);
    let a = monte_carlo(&cfg, 20_000, None, |r| Pendulum::draw(r, psd, twist));
    assert_consistent(
        "pendulum",
        &a,
        true,
        &[
            "NEES position y",
            "NEES position z",
            "NEES velocity y",
            "NEES velocity z",
            "NEES orientation x",
            "NEES orientation y",
            "lost",
        ],
    );
}

#[test]
fn the_oscillator_with_the_swinging_rotation_is_consistent() {
    let cfg = VsdcConfig {
        model: MotionModel::SWING_OSCILLATOR,
        ..shipped()
    };
    let MotionModel::Oscillator { accel_psd, .. } = cfg.model else {
        unreachable!()
    };
    let Some(MotionModel::Oscillator {
        accel_psd: rot_psd, ..
    }) = cfg.orientation.unwrap().swing
    else {
        unreachable!()
    };
    let a = monte_carlo(&cfg, 30_000, None, |r| {
        Oscillator::draw(r, accel_psd, rot_psd)
    });
    assert_consistent(
        "oscillator",
        &a,
        true,
        &[
            "NEES position x",
            "NEES position z",
            "NEES velocity x",
            "NEES velocity z",
            "NEES orientation y",
            "NEES orientation z",
            "lost",
        ],
    );
}

/// A tilted camera (50° down) whose depth is four times noisier than its image axes: the
/// measurement's whole covariance in the base frame, correlated across axes, is what the
/// estimator fuses (a diagonal would under-state the noise along the depth ray).
#[test]
fn a_tilted_cameras_correlated_noise_is_fused_whole() {
    let cfg = shipped();
    let (psd, twist) = pendulum_psds(&cfg);
    let tilt = rotation_exp(&Vector3::new(50f64.to_radians(), 0.0, 0.0));
    let cam = Matrix3::from_diagonal(&Vector3::new(3e-3f64, 3e-3, 12e-3).map(|s| s * s));
    let cov = tilt * cam * tilt.transpose();
    assert!(cov[(1, 2)].abs() > 0.4 * cov[(1, 1)], "correlated: {cov}");
    let a = monte_carlo(&cfg, 40_000, Some(cov), |r| Pendulum::draw(r, psd, twist));
    assert_consistent(
        "tilted camera",
        &a,
        true,
        // The weak vertical of the pendulum's EKF (see the shipped case). The height's NEES is
        // cautious here (mean 0.82): its mean was 1 only while one run in 48 (seed 40 036) held
        // a wrong rope at 6.9, which the small-swing check's vertical fit now replaces.
        &["NEES position z", "NEES velocity z", "NEES orientation x"],
    );
}
