//! The per-axis filter of the position (and the orientation chart): the constant-velocity,
//! Singer and oscillator models, their discretisation and the scalar measurement update.

use nalgebra::{SMatrix, SVector};

use super::config::MotionModel;
use crate::math::{sq, sqrt};

/// Maximum state dimension of the per-axis filter.
pub(super) const D: usize = 5;
pub(super) type Vd = SVector<f64, D>;
pub(super) type Md = SMatrix<f64, D, D>;

/// One axis's filter: state and covariance, only the first `dim` entries used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Axis {
    pub(super) x: Vd,
    pub(super) p: Md,
}

/// An axis with zero state and covariance.
pub(super) fn empty_axis() -> Axis {
    Axis {
        x: Vd::zeros(),
        p: Md::zeros(),
    }
}

/// An axis started at `x0` (variance `var0`) with the priors of `model`.
pub(super) fn init_axis(
    model: &MotionModel,
    x0: f64,
    var0: f64,
    vel_std: f64,
    accel_std: f64,
) -> Axis {
    let mut ax = empty_axis();
    ax.x[0] = x0;
    ax.p[(0, 0)] = var0;
    ax.p[(1, 1)] = vel_std * vel_std;
    match *model {
        MotionModel::ConstantVelocity { .. } | MotionModel::Pendulum { .. } => {}
        MotionModel::Singer { .. } => ax.p[(2, 2)] = accel_std * accel_std,
        MotionModel::Oscillator {
            omega,
            zeta,
            omega_std,
            zeta_std,
            center_std,
            ..
        } => {
            ax.x[2] = x0;
            ax.p[(2, 2)] = center_std * center_std;
            ax.x[3] = omega * omega;
            ax.p[(3, 3)] = sq(2.0 * omega * omega_std);
            ax.x[4] = 2.0 * zeta * omega;
            ax.p[(4, 4)] = sq(2.0 * omega * zeta_std);
        }
    }
    ax
}

/// Scalar measurement `z = x[0] + noise(var)` fused into one axis (`n` used states).
pub(super) fn fuse_axis(ax: &mut Axis, nu: f64, var: f64, n: usize, dynm: &AxisDyn) {
    let sk = ax.p[(0, 0)] + var;
    let gain: Vd = ax.p.column(0) / sk;
    ax.x += gain * nu;
    let p0 = ax.p.row(0).into_owned();
    ax.p -= gain * p0;
    ax.p = (ax.p + ax.p.transpose()) * 0.5;
    for i in n..D {
        ax.x[i] = 0.0;
    }
    dynm.clamp(&mut ax.x);
}

/// Which per-axis model an [`AxisDyn`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum AxisKind {
    /// White-noise acceleration, state `(p, v)`.
    ConstantVelocity,
    /// Exponentially correlated acceleration, state `(p, v, a)`.
    Singer,
    /// Damped oscillator with estimated centre, `ω²` and `2ζω`, state `(p, v, c, k, b)`.
    Oscillator,
    /// The pendulum model has its own state; the per-axis filters are unused.
    Unused,
}

/// Per-axis model constants resolved once from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct AxisDyn {
    pub(super) dim: usize,
    pub(super) kind: AxisKind,
    pub(super) alpha: f64,
    pub(super) qc: Vd,
    pub(super) k_range: [f64; 2],
    pub(super) b_max: f64,
}

impl AxisDyn {
    pub(super) fn new(m: &MotionModel) -> Self {
        let mut qc = Vd::zeros();
        match *m {
            // The pendulum has its own state ([`Pend`]); the per-axis filters are unused.
            MotionModel::Pendulum { .. } => Self {
                dim: 2,
                kind: AxisKind::Unused,
                alpha: 0.0,
                qc,
                k_range: [0.0; 2],
                b_max: 0.0,
            },
            MotionModel::ConstantVelocity { accel_psd } => {
                qc[1] = accel_psd;
                Self {
                    dim: 2,
                    kind: AxisKind::ConstantVelocity,
                    alpha: 0.0,
                    qc,
                    k_range: [0.0; 2],
                    b_max: 0.0,
                }
            }
            MotionModel::Singer { accel_std, tau } => {
                qc[2] = 2.0 * accel_std * accel_std / tau;
                Self {
                    dim: 3,
                    kind: AxisKind::Singer,
                    alpha: 1.0 / tau,
                    qc,
                    k_range: [0.0; 2],
                    b_max: 0.0,
                }
            }
            MotionModel::Oscillator {
                accel_psd,
                omega,
                drift,
                omega_range,
                ..
            } => {
                qc[1] = accel_psd;
                qc[2] = drift[2] * drift[2];
                qc[3] = sq(2.0 * omega * drift[0]);
                qc[4] = sq(2.0 * omega * drift[1]);
                Self {
                    dim: 5,
                    kind: AxisKind::Oscillator,
                    alpha: 0.0,
                    qc,
                    k_range: [
                        omega_range[0] * omega_range[0],
                        omega_range[1] * omega_range[1],
                    ],
                    b_max: 2.0 * omega_range[1],
                }
            }
        }
    }

    #[inline]
    pub(super) fn deriv(&self, x: &Vd) -> Vd {
        let mut d = Vd::zeros();
        d[0] = x[1];
        match self.kind {
            AxisKind::ConstantVelocity | AxisKind::Unused => {}
            AxisKind::Singer => {
                d[1] = x[2];
                d[2] = -self.alpha * x[2];
            }
            AxisKind::Oscillator => d[1] = -x[3] * (x[0] - x[2]) - x[4] * x[1],
        }
        d
    }

    /// The fastest rate of the axis's motion (rad/s): an oscillator's `√k` (its damping's
    /// `b`, if faster), a Singer's decay `1/τ`; zero for constant velocity.
    #[inline]
    fn rate(&self, x: &Vd) -> f64 {
        match self.kind {
            AxisKind::ConstantVelocity | AxisKind::Unused => 0.0,
            AxisKind::Singer => self.alpha,
            AxisKind::Oscillator => sqrt(x[3].max(0.0)).max(x[4].abs()),
        }
    }

    #[inline]
    pub(super) fn accel(&self, x: &Vd) -> f64 {
        match self.kind {
            AxisKind::ConstantVelocity | AxisKind::Unused => 0.0,
            AxisKind::Singer => x[2],
            AxisKind::Oscillator => -x[3] * (x[0] - x[2]) - x[4] * x[1],
        }
    }

    #[inline]
    pub(super) fn jacobian(&self, x: &Vd) -> Md {
        let mut a = Md::zeros();
        a[(0, 1)] = 1.0;
        match self.kind {
            AxisKind::ConstantVelocity | AxisKind::Unused => {}
            AxisKind::Singer => {
                a[(1, 2)] = 1.0;
                a[(2, 2)] = -self.alpha;
            }
            AxisKind::Oscillator => {
                a[(1, 0)] = -x[3];
                a[(1, 1)] = -x[4];
                a[(1, 2)] = x[3];
                a[(1, 3)] = -(x[0] - x[2]);
                a[(1, 4)] = -x[1];
            }
        }
        a
    }

    pub(super) fn clamp(&self, x: &mut Vd) {
        if self.kind == AxisKind::Oscillator {
            x[3] = x[3].clamp(self.k_range[0], self.k_range[1]);
            x[4] = x[4].clamp(0.0, self.b_max);
        }
    }

    /// The mean after `dt`: RK4 in substeps of at most `max_sub` (exact for the linear models up
    /// to round-off), parameters clamped to their bounds.
    pub(super) fn advance_mean(&self, x: &Vd, dt: f64, max_sub: f64) -> Vd {
        let mut x = rk4(x, dt, max_sub, |x| self.deriv(x));
        self.clamp(&mut x);
        x
    }

    /// Propagates one axis by `dt ≥ 0`: mean and covariance together, the covariance in
    /// intervals of at most [`cov_substep`] (its Jacobian at each interval's midpoint, at a
    /// control-rate step's start), the mean in RK4 substeps of [`mean_substep`] within them, so
    /// a long interval — a rewind, a blackout, a prediction horizon — is as accurate as
    /// control-rate stepping.
    pub(super) fn predict(&self, ax: &mut Axis, dt: f64, max_sub: f64) {
        if dt <= 0.0 {
            return;
        }
        let rate = self.rate(&ax.x);
        let n = substeps(dt, cov_substep(rate).max(max_sub));
        let h = dt / n as f64;
        let mean_sub = mean_substep(rate, max_sub);
        for _ in 0..n {
            // A control-rate step: the Jacobian at its start; a longer one: at its midpoint.
            let a = if h <= max_sub {
                let a = self.jacobian(&ax.x);
                ax.x = self.advance_mean(&ax.x, h, max_sub);
                a
            } else {
                let mid = self.advance_mean(&ax.x, 0.5 * h, mean_sub);
                ax.x = self.advance_mean(&mid, 0.5 * h, mean_sub);
                self.jacobian(&mid)
            };
            cov_step::<D, 3>(&a, &self.qc, h, &mut ax.p);
        }
    }

    /// Covariance discretisation over `dt`: `Φ = exp(AΔ)` by its 4th-order series and
    /// `Q = Q_c Δ + (A Q_c + Q_c Aᵀ) Δ²/2 + A Q_c Aᵀ Δ³/3` for diagonal `Q_c = diag(qc)`.
    #[cfg(any(feature = "std", test))]
    pub(super) fn discretize(a: &Md, qc: &Vd, dt: f64) -> (Md, Md) {
        discretize_dense(a, qc, dt)
    }
}

/// `Φ = exp(AΔ)` (series: second order where ‖AΔ‖ < 1e-2, fourth otherwise) and
/// `Q = Σ Aᵐ Q_c Aⁿᵀ Δᵐ⁺ⁿ⁺¹ / (m! n! (m + n + 1))` for diagonal `Q_c = diag(qc)`, over `m, n ≤ 1`
/// at control-rate steps and `m, n ≤ 2` beyond: the dense reference [`cov_step`] is checked
/// against.
#[cfg(any(feature = "std", test))]
pub(super) fn discretize_dense<const N: usize>(
    a: &SMatrix<f64, N, N>,
    qc: &SVector<f64, N>,
    dt: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    type M<const N: usize> = SMatrix<f64, N, N>;
    {
        let ad = a * dt;
        let ad2 = ad * ad;
        // At control-rate steps ‖AΔ‖ is ~1e-2: the second-order series is then exact to ~1e-7
        // relative per step; longer steps (rewinds, gaps) take the fourth-order one.
        let phi = if ad.amax() < 1e-2 {
            M::<N>::identity() + ad + ad2 * 0.5
        } else {
            M::<N>::identity() + ad + ad2 * 0.5 + ad2 * ad * (1.0 / 6.0) + ad2 * ad2 * (1.0 / 24.0)
        };
        let qc = M::<N>::from_diagonal(qc);
        let aq = a * qc;
        let mut q = qc * dt
            + (aq + aq.transpose()) * (0.5 * dt * dt)
            + aq * a.transpose() * (dt * dt * dt / 3.0);
        if ad.amax() >= 1e-2 {
            // The second-order terms in A of `∫ Φ Q_c Φᵀ`: what a chain of integrators (noise
            // on the acceleration seen in the position) needs over a long step.
            let a2q = a * aq;
            let (d4, d5) = (dt.powi(4), dt.powi(5));
            q += (a2q + a2q.transpose()) * (dt * dt * dt / 6.0)
                + (a2q * a.transpose() + a * a2q.transpose()) * (d4 / 8.0)
                + a2q * (a * a).transpose() * (d5 / 20.0);
        }
        (phi, q)
    }
}

/// The mean after `dt` by RK4 in substeps of at most `max_sub` (exact for the linear models up
/// to round-off).
pub(super) fn rk4<const N: usize>(
    x: &SVector<f64, N>,
    dt: f64,
    max_sub: f64,
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    let n = substeps(dt, max_sub);
    let h = dt / n as f64;
    let mut x = *x;
    for _ in 0..n {
        let k1 = f(&x);
        let k2 = f(&(x + k1 * (0.5 * h)));
        let k3 = f(&(x + k2 * (0.5 * h)));
        let k4 = f(&(x + k3 * h));
        x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
    }
    x
}

/// `P ← Φ P Φᵀ + Q` over `dt` for a model whose `A` has non-zero rows only in `0..K`: then so
/// has every power of `A`, the first `K` rows of `(AΔ)ⁿ` being `Bⁿ⁻¹ (AΔ)₀..K` with `B` their
/// leading `K×K` block, and `Φ − I = E` is `(I + B/2 + B²/6 + B³/24) (AΔ)₀..K` (the series of
/// [`discretize_dense`]: second order at control-rate steps, ‖AΔ‖ < 1e-2, where it is exact to
/// ~1e-7, fourth order beyond). `Φ P Φᵀ = P + [EP; 0] + [EP; 0]ᵀ + [[E P Eᵀ, 0], [0, 0]]` is a
/// fraction of the dense products; `Q` likewise, the same terms as the dense one's.
pub(super) fn cov_step<const N: usize, const K: usize>(
    a: &SMatrix<f64, N, N>,
    qc: &SVector<f64, N>,
    dt: f64,
    p: &mut SMatrix<f64, N, N>,
) {
    // Plain arrays, row-major over the K rows: the products are a few hundred flops, where
    // the generic small-matrix products spent more on their loop structure than on them.
    let mut ak = [[0.0; N]; K];
    let mut amax = 0.0f64;
    for (r, row) in ak.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = a[(r, c)] * dt;
            amax = amax.max(v.abs());
        }
    }
    // Only the first K rows of AΔ are not zero; their size picks the series' order (the
    // transition's and Q's).
    let small = amax < 1e-2;
    let b: [[f64; K]; K] = core::array::from_fn(|r| core::array::from_fn(|c| ak[r][c]));
    let kk = |x: &[[f64; K]; K], y: &[[f64; K]; K]| -> [[f64; K]; K] {
        core::array::from_fn(|r| core::array::from_fn(|c| (0..K).map(|j| x[r][j] * y[j][c]).sum()))
    };
    let kn = |x: &[[f64; K]; K], y: &[[f64; N]; K]| -> [[f64; N]; K] {
        core::array::from_fn(|r| core::array::from_fn(|c| (0..K).map(|j| x[r][j] * y[j][c]).sum()))
    };
    // E = Φ − I over the K rows: (I + B/2 [+ B²/6 + B³/24]) (AΔ)₀..K.
    let mut poly = [[0.0; K]; K];
    let (b2, b3) = if small {
        ([[0.0; K]; K], [[0.0; K]; K])
    } else {
        let b2 = kk(&b, &b);
        (b2, kk(&b2, &b))
    };
    for r in 0..K {
        for c in 0..K {
            poly[r][c] = 0.5 * b[r][c] + b2[r][c] * (1.0 / 6.0) + b3[r][c] * (1.0 / 24.0);
        }
        poly[r][r] += 1.0;
    }
    let e = kn(&poly, &ak);
    // W = E P (K×N), P column-major: each entry a contiguous column.
    let ps = p.as_slice();
    let mut w = [[0.0; N]; K];
    for c in 0..N {
        let col = &ps[c * N..c * N + N];
        for r in 0..K {
            w[r][c] = e[r].iter().zip(col).map(|(x, y)| x * y).sum();
        }
    }
    let mut aqc = ak;
    for row in aqc.iter_mut() {
        for (v, q) in row.iter_mut().zip(qc.iter()) {
            *v *= q;
        }
    }
    let dot = |x: &[f64; N], y: &[f64; N]| -> f64 { x.iter().zip(y).map(|(a, b)| a * b).sum() };
    let mut top = [[0.0; N]; K];
    let mut corner = [[0.0; K]; K];
    for r in 0..K {
        for c in 0..N {
            top[r][c] = w[r][c] + aqc[r][c] * (0.5 * dt);
        }
        for c in 0..K {
            corner[r][c] = dot(&w[r], &e[c]) + dot(&aqc[r], &ak[c]) * (dt / 3.0);
        }
    }
    if !small {
        // Q's second-order terms in A (as the dense series'): (AΔ)² Q_c over the K rows.
        let aq2 = kn(&b, &aqc);
        let bak = kn(&b, &ak);
        for r in 0..K {
            for c in 0..N {
                top[r][c] += aq2[r][c] * (dt / 6.0);
            }
        }
        for r in 0..K {
            for c in 0..K {
                let c21 = dot(&aq2[r], &ak[c]);
                let c12 = dot(&aq2[c], &ak[r]);
                corner[r][c] += (c21 + c12) * (dt / 8.0) + dot(&aq2[r], &bak[c]) * (dt / 20.0);
            }
        }
    }
    for c in 0..N {
        p[(c, c)] += qc[c] * dt;
    }
    for r in 0..K {
        for c in 0..N {
            p[(r, c)] += top[r][c];
            p[(c, r)] += top[r][c];
        }
        for c in 0..K {
            p[(r, c)] += corner[r][c];
        }
    }
    *p = (*p + p.transpose()) * 0.5;
}

/// Longest interval over which the covariance is propagated with one Jacobian (s), whatever
/// the swing: a held or slow target's linearisation still follows its mean.
pub(super) const COV_SUBSTEP: f64 = 0.04;

/// Largest phase of the swing (rad, `ω Δ`) one covariance interval spans: there the
/// transition's fourth-order series and `Q`'s second-order one are exact to ~1e-5 (the
/// powers of `AΔ` shrink as `(ωΔ)ⁿ`), and the Jacobian, taken at the interval's midpoint,
/// follows the mean (the 1 s prediction's std within 2 % of 1 ms steps,
/// `tests/vsdc_uncertainty.rs`). A frame's 33 ms is one interval for swings to 1.7 Hz, two
/// to 3.4 Hz.
pub(super) const COV_PHASE: f64 = 0.35;

/// Largest phase of the swing (rad) one RK4 step of the mean spans within a long interval:
/// RK4's error per step is `(ωh)⁵/120` of the motion, 2e-10 here.
pub(super) const MEAN_PHASE: f64 = 0.03;

/// The longest step (s) that spans at most `phase` (rad) of a motion of natural frequency (or
/// decay rate) `omega` (rad/s), at most [`COV_SUBSTEP`].
#[inline]
fn phase_step(omega: f64, phase: f64) -> f64 {
    if omega * COV_SUBSTEP > phase {
        phase / omega
    } else {
        COV_SUBSTEP
    }
}

/// The RK4 substep of the mean within a long interval: [`MEAN_PHASE`] of the motion, at least
/// the configured `max_sub`.
#[inline]
pub(super) fn mean_substep(omega: f64, max_sub: f64) -> f64 {
    phase_step(omega, MEAN_PHASE).max(max_sub)
}

/// The longest covariance interval: [`COV_PHASE`] of the motion.
#[inline]
pub(super) fn cov_substep(omega: f64) -> f64 {
    phase_step(omega, COV_PHASE)
}

/// How many substeps of at most `max_sub` cover `dt`.
#[inline]
pub(super) fn substeps(dt: f64, max_sub: f64) -> usize {
    let r = (dt / max_sub).min(1.0e6);
    let n = r as usize;
    if (n as f64) < r {
        n + 1
    } else {
        n.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The structured control-rate covariance step equals the dense `Φ P Φᵀ + Q` for every
    /// model (to the truncation of the series at ‖AΔ‖ < 1e-2).
    #[test]
    pub(super) fn structured_covariance_step_matches_the_dense_one() {
        for m in [
            MotionModel::ConstantVelocity { accel_psd: 0.3 },
            MotionModel::Singer {
                accel_std: 2.0,
                tau: 0.4,
            },
            MotionModel::SWING_OSCILLATOR,
        ] {
            let d = AxisDyn::new(&m);
            let mut ax = init_axis(&m, 0.2, 1e-4, 0.5, 2.0);
            ax.x[1] = 0.3;
            if d.kind == AxisKind::Oscillator {
                ax.x[2] = 0.1;
            }
            for i in 0..D {
                for j in 0..D {
                    ax.p[(i, j)] +=
                        1e-5 * ((i * 3 + j * 5) % 7) as f64 * if i == j { 3.0 } else { 0.1 };
                }
            }
            ax.p = (ax.p + ax.p.transpose()) * 0.5;
            // A control-rate step (second-order series) and a rewind's substep (fourth order).
            for dt in [1e-3, 5e-3] {
                let a = d.jacobian(&ax.x);
                let (phi, q) = AxisDyn::discretize(&a, &d.qc, dt);
                let dense = phi * ax.p * phi.transpose() + q;
                let mut fast = ax;
                cov_step::<D, 3>(&a, &d.qc, dt, &mut fast.p);
                let err = (fast.p - dense).amax() / dense.amax();
                let tol = if (a * dt).amax() < 1e-2 { 1e-6 } else { 1e-12 };
                assert!(err < tol, "{m:?} dt {dt}: relative difference {err:e}");
            }
        }
    }
}
