//! Fitting the estimator's noise (and the oscillator's frequency and damping) to a logged
//! measurement sequence by expectation–maximisation, the approach of the paper's ref. \[3\].
//! Feature `std` (it allocates per sample).
//!
//! Per base axis the position model is the linear Gaussian state-space model the estimator
//! uses, with the oscillator's `ω`, `ζ` frozen during an EM pass:
//! `x_{k+1} = Φ_k x_k + w_k`, `w_k ~ N(0, q U_k)`, `z_k = x_k[0] + v_k`, `v_k ~ N(0, r)`,
//! where `U_k` is the process covariance of unit acceleration PSD over the (irregular) interval
//! `Δ_k`. EM alternates a Kalman filter + Rauch–Tung–Striebel smoother (E-step) with the closed
//! forms `r = mean[(z − x̂₀)² + P₀₀]` and `q = mean[tr(U⁻¹ E[w wᵀ])]/m` (M-step); `q` and `r` are
//! shared by the three axes. For the oscillator, each EM round starts with a search of `ω`
//! (log grid, then golden section) and `ζ` (grid) maximising the innovation likelihood at the
//! current noise (an expectation–conditional-maximisation step), so the likelihood never
//! decreases from round to round. The search comes first because EM, run with a wrong `ω`,
//! inflates `q` to explain the mismatch and flattens the likelihood in `ω`.

use std::vec;
use std::vec::Vec;

use nalgebra::DMatrix;

use super::axis::{AxisDyn, AxisKind, Md, Vd};
use super::{BaseObservation, MotionModel, VsdcConfig};
use crate::math::sq;
use crate::FieldError;

/// What the fit found.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// Fitted measurement standard deviation (m), base frame, pooled over axes.
    pub meas_std: f64,
    /// Fitted acceleration PSD (m²/s³) (CV, oscillator) or acceleration std (m/s², Singer).
    pub accel: f64,
    /// Fitted ω (rad/s) and ζ, oscillator only.
    pub omega_zeta: Option<[f64; 2]>,
    /// Log-likelihood of the measurements after each EM round.
    pub log_likelihood: Vec<f64>,
}

/// Settings of [`fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// EM rounds.
    pub rounds: usize,
    /// EM iterations per round (between oscillator searches).
    pub iterations: usize,
    /// Which base axes to fit on (e.g. only the swing axis).
    pub axes: [bool; 3],
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            rounds: 4,
            iterations: 10,
            axes: [true; 3],
        }
    }
}

/// Per-axis smoother output.
struct Pass {
    ll: f64,
    /// Σ over samples of (z − x̂)² + P₀₀.
    r_sum: f64,
    /// Σ over transitions of tr(U⁻¹ E[w wᵀ]) (active block).
    q_sum: f64,
    n: usize,
}

/// The active state block: position model without the frozen oscillator parameters.
fn active(d: &AxisDyn) -> usize {
    match d.kind {
        AxisKind::ConstantVelocity | AxisKind::Unused => 2,
        AxisKind::Singer | AxisKind::Oscillator => 3,
    }
}

fn block(m: &Md, n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| m[(i, j)])
}

/// Kalman filter + RTS smoother over one axis. `q`, `r`: current noise. `x0` holds the frozen
/// oscillator parameters in entries 3, 4.
fn smooth(
    d: &AxisDyn,
    unit_qc: &Vd,
    init: &(Vd, Md),
    z: &[(f64, f64)],
    q: f64,
    r: f64,
    want_stats: bool,
) -> Pass {
    let n = active(d);
    let len = z.len();
    let (mut xs, mut ps) = (Vec::with_capacity(len), Vec::with_capacity(len));
    let (mut xp, mut pp, mut phis, mut us) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut x = init.0;
    x[0] = z[0].1;
    if d.kind == AxisKind::Oscillator {
        x[2] = z[0].1;
    }
    let mut p = init.1;
    p[(0, 0)] = r;
    let mut ll = 0.0;
    for k in 0..len {
        if k > 0 {
            let dt = (z[k].0 - z[k - 1].0).max(1e-6);
            // With ω, ζ frozen the model is linear in (p, v, c): drop the parameter columns of
            // the Jacobian so that Φ x is the exact mean map.
            let mut a = d.jacobian(&x);
            a[(1, 3)] = 0.0;
            a[(1, 4)] = 0.0;
            let (phi, u) = AxisDyn::discretize(&a, unit_qc, dt);
            x = phi * x;
            // Keep the frozen parameters exactly.
            if d.kind == AxisKind::Oscillator {
                x[3] = init.0[3];
                x[4] = init.0[4];
            }
            p = phi * p * phi.transpose() + u * q;
            p = (p + p.transpose()) * 0.5;
            xp.push(x);
            pp.push(p);
            phis.push(phi);
            us.push(u);
        }
        let s = p[(0, 0)] + r;
        let nu = z[k].1 - x[0];
        ll -= 0.5 * ((2.0 * core::f64::consts::PI * s).ln() + nu * nu / s);
        let g: Vd = p.column(0) / s;
        x += g * nu;
        let row = p.row(0).into_owned();
        p -= g * row;
        p = (p + p.transpose()) * 0.5;
        xs.push(x);
        ps.push(p);
    }
    if !want_stats {
        return Pass {
            ll,
            r_sum: 0.0,
            q_sum: 0.0,
            n: len,
        };
    }
    // RTS smoother on the active block.
    let to_d = |v: &Vd| nalgebra::DVector::from_fn(n, |i, _| v[i]);
    let mut xsm: Vec<nalgebra::DVector<f64>> = xs.iter().map(to_d).collect();
    let mut psm: Vec<DMatrix<f64>> = ps.iter().map(|m| block(m, n)).collect();
    let mut lag: Vec<DMatrix<f64>> = vec![DMatrix::zeros(n, n); len];
    for k in (0..len.saturating_sub(1)).rev() {
        let phi = block(&phis[k], n);
        let ppk = block(&pp[k], n);
        let Some(ppi) = ppk.clone().try_inverse() else {
            continue;
        };
        let pf = block(&ps[k], n);
        let j = &pf * phi.transpose() * &ppi;
        let xpk = to_d(&xp[k]);
        let xn = &xsm[k] + &j * (&xsm[k + 1] - &xpk);
        let pn = &pf + &j * (&psm[k + 1] - &ppk) * j.transpose();
        lag[k + 1] = &psm[k + 1] * j.transpose(); // Cov(x_{k+1}, x_k | all)
        xsm[k] = xn;
        psm[k] = pn;
    }
    let mut r_sum = 0.0;
    for k in 0..len {
        let e = z[k].1 - xsm[k][0];
        r_sum += e * e + psm[k][(0, 0)];
    }
    let mut q_sum = 0.0;
    for k in 1..len {
        let phi = block(&phis[k - 1], n);
        let u = block(&us[k - 1], n);
        let Some(ui) = u.try_inverse() else { continue };
        let w = &xsm[k] - &phi * &xsm[k - 1];
        let ew =
            &w * w.transpose() + &psm[k] - &phi * lag[k].transpose() - &lag[k] * phi.transpose()
                + &phi * &psm[k - 1] * phi.transpose();
        q_sum += (ui * ew).trace() / n as f64;
    }
    Pass {
        ll,
        r_sum,
        q_sum,
        n: len,
    }
}

/// Model pieces for a candidate `(ω, ζ)` (oscillator) or the configured linear model, with unit
/// acceleration noise.
fn setup(cfg: &VsdcConfig, omega_zeta: Option<[f64; 2]>) -> (AxisDyn, Vd, (Vd, Md)) {
    let mut model = cfg.model;
    if let (MotionModel::Oscillator { omega, zeta, .. }, Some([w, z])) = (&mut model, omega_zeta) {
        *omega = w;
        *zeta = z;
    }
    let d = AxisDyn::new(&model);
    let mut unit = Vd::zeros();
    let mut x0 = Vd::zeros();
    let mut p0 = Md::zeros();
    p0[(1, 1)] = cfg.init_vel_std * cfg.init_vel_std;
    match model {
        MotionModel::ConstantVelocity { .. } | MotionModel::Pendulum { .. } => unit[1] = 1.0,
        MotionModel::Singer { tau, .. } => {
            unit[2] = 2.0 / tau; // per unit accel variance
            p0[(2, 2)] = cfg.init_accel_std * cfg.init_accel_std;
        }
        MotionModel::Oscillator {
            accel_psd,
            omega,
            zeta,
            center_std,
            drift,
            ..
        } => {
            unit[1] = 1.0;
            // The centre drift keeps its configured ratio to the acceleration PSD.
            unit[2] = if accel_psd > 0.0 {
                (drift[2] * drift[2] / accel_psd).max(1e-9)
            } else {
                1e-6
            };
            x0[3] = omega * omega;
            x0[4] = 2.0 * zeta * omega;
            p0[(2, 2)] = center_std * center_std;
        }
    }
    (d, unit, (x0, p0))
}

fn total(
    cfg: &VsdcConfig,
    oz: Option<[f64; 2]>,
    axes: &[Vec<(f64, f64)>],
    q: f64,
    r: f64,
    stats: bool,
) -> (f64, f64, f64, usize, usize) {
    let (d, unit, init) = setup(cfg, oz);
    let (mut ll, mut rs, mut qs, mut nr, mut nq) = (0.0, 0.0, 0.0, 0usize, 0usize);
    for z in axes {
        let p = smooth(&d, &unit, &init, z, q, r, stats);
        ll += p.ll;
        rs += p.r_sum;
        qs += p.q_sum;
        nr += p.n;
        nq += p.n.saturating_sub(1);
    }
    (ll, rs, qs, nr, nq)
}

/// Fits the noise (and oscillator ω, ζ) of `cfg` to `log` (base-frame measurements in capture
/// order, e.g. from [`super::Vsdc::to_base`]). Returns the fitted configuration (measurement
/// std set isotropically) and a report.
pub fn fit(
    cfg: &VsdcConfig,
    log: &[BaseObservation],
    opts: &FitOptions,
) -> Result<(VsdcConfig, FitReport), FieldError> {
    cfg.validate()?;
    let err = |field, reason| FieldError { field, reason };
    if matches!(cfg.model, MotionModel::Pendulum { .. }) {
        return Err(err(
            "model",
            "the EM fit supports the per-axis models (constant velocity, Singer, oscillator)",
        ));
    }
    if log.len() < 10 {
        return Err(err("log", "needs at least 10 measurements"));
    }
    if log
        .iter()
        .any(|o| !o.capture_time.is_finite() || o.position.iter().any(|v| !v.is_finite()))
    {
        return Err(err("log", "contains a non-finite measurement"));
    }
    if log
        .windows(2)
        .any(|w| w[1].capture_time <= w[0].capture_time)
    {
        return Err(err("log", "capture times must be strictly increasing"));
    }
    if opts.rounds == 0 || opts.iterations == 0 || !opts.axes.iter().any(|&a| a) {
        return Err(err(
            "opts",
            "rounds, iterations and at least one axis are required",
        ));
    }
    let axes: Vec<Vec<(f64, f64)>> = (0..3)
        .filter(|&k| opts.axes[k])
        .map(|k| {
            log.iter()
                .map(|o| (o.capture_time, o.position[k]))
                .collect()
        })
        .collect();
    let mut r = cfg.meas_pos_std.iter().map(|s| s * s).sum::<f64>() / 3.0;
    let (mut q, mut oz) = match cfg.model {
        MotionModel::ConstantVelocity { accel_psd } => (accel_psd.max(1e-9), None),
        // Refused above.
        MotionModel::Pendulum { ang_accel_psd, .. } => (ang_accel_psd.max(1e-9), None),
        MotionModel::Singer { accel_std, .. } => (sq(accel_std).max(1e-9), None),
        MotionModel::Oscillator {
            accel_psd,
            omega,
            zeta,
            ..
        } => (accel_psd.max(1e-9), Some([omega, zeta])),
    };
    let mut lls = Vec::new();
    for _ in 0..opts.rounds {
        if let (Some([w0, z0]), MotionModel::Oscillator { omega_range, .. }) = (oz, cfg.model) {
            let ll_at = |w: f64, z: f64| total(cfg, Some([w, z]), &axes, q, r, false).0;
            // Log grid on ω at the current ζ, then golden section around the best cell.
            let (lo, hi) = (omega_range[0].ln(), omega_range[1].ln());
            let grid = 48;
            let mut best = (ll_at(w0, z0), w0);
            for i in 0..=grid {
                let w = (lo + (hi - lo) * i as f64 / grid as f64).exp();
                let l = ll_at(w, z0);
                if l > best.0 {
                    best = (l, w);
                }
            }
            let step = ((hi - lo) / grid as f64).exp();
            let (mut a, mut b) = (
                (best.1 / step).max(omega_range[0]),
                (best.1 * step).min(omega_range[1]),
            );
            let g = 0.5 * (5f64.sqrt() - 1.0);
            for _ in 0..30 {
                let (c, d) = (b - g * (b - a), a + g * (b - a));
                if ll_at(c, z0) > ll_at(d, z0) {
                    b = d;
                } else {
                    a = c;
                }
            }
            let wm = 0.5 * (a + b);
            let w = if ll_at(wm, z0) > best.0 { wm } else { best.1 };
            let mut zb = (ll_at(w, z0), z0);
            for z in [0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4] {
                let l = ll_at(w, z);
                if l > zb.0 {
                    zb = (l, z);
                }
            }
            oz = Some([w, zb.1]);
        }
        for _ in 0..opts.iterations {
            let (_, rs, qs, nr, nq) = total(cfg, oz, &axes, q, r, true);
            r = (rs / nr as f64).max(1e-12);
            q = (qs / nq.max(1) as f64).max(1e-12);
        }
        lls.push(total(cfg, oz, &axes, q, r, false).0);
    }
    let mut out = *cfg;
    let s = r.sqrt();
    out.meas_pos_std = [s; 3];
    let accel = match &mut out.model {
        MotionModel::ConstantVelocity { accel_psd }
        | MotionModel::Pendulum {
            ang_accel_psd: accel_psd,
            ..
        } => {
            *accel_psd = q;
            q
        }
        MotionModel::Singer { accel_std, .. } => {
            *accel_std = q.sqrt();
            q.sqrt()
        }
        MotionModel::Oscillator {
            accel_psd,
            omega,
            zeta,
            ..
        } => {
            *accel_psd = q;
            if let Some([w, z]) = oz {
                *omega = w;
                *zeta = z;
            }
            q
        }
    };
    out.validate()?;
    Ok((
        out,
        FitReport {
            meas_std: s,
            accel,
            omega_zeta: oz,
            log_likelihood: lls,
        },
    ))
}
