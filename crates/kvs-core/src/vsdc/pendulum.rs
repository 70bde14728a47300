//! The hanging-pendulum position model (an EKF over 10 states).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::axis::{cov_step, cov_substep, mean_substep, rk4, substeps};
use super::config::MotionModel;
use crate::math::{ln, sincos, sq, sqrt};

/// State size of the pendulum model: `θx, θ̇x, θy, θ̇y, pivot (3), ℓ, k = ω², b = 2ζω`.
pub(super) const PD: usize = super::config::PENDULUM_STATES;
pub(super) type Vp = SVector<f64, PD>;
pub(super) type Mp = SMatrix<f64, PD, PD>;

/// Shortest pivot-to-point distance the filter keeps (m).
const MIN_LENGTH: f64 = 0.05;

/// The pendulum filter's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pend {
    pub(super) x: Vp,
    pub(super) p: Mp,
}

/// The rope direction `d = R_x(θx) R_y(θy) (0, 0, −1)` and its first and second derivatives:
/// `[d, ∂x, ∂y, ∂xx, ∂xy, ∂yy]`.
pub(super) fn rope(tx: f64, ty: f64) -> [Vector3<f64>; 6] {
    let (sx, cx) = sincos(tx);
    let (sy, cy) = sincos(ty);
    [
        Vector3::new(-sy, cy * sx, -cy * cx),
        Vector3::new(0.0, cy * cx, cy * sx),
        Vector3::new(-cy, -sy * sx, sy * cx),
        Vector3::new(0.0, -cy * sx, cy * cx),
        Vector3::new(0.0, -sy * cx, -sy * sx),
        Vector3::new(sy, -cy * sx, cy * cx),
    ]
}

/// The angles `[θx, θy]` of a unit rope direction `d` (pivot to point), the inverse of
/// [`rope`]'s `d = (−sin θy, cos θy sin θx, −cos θy cos θx)`.
pub(super) fn rope_angles(d: &Vector3<f64>) -> [f64; 2] {
    [
        crate::math::atan2(d.y, -d.z),
        crate::math::asin((-d.x).clamp(-1.0, 1.0)),
    ]
}

/// The rope frame `R_x(θx) R_y(θy)` (its −z is the rope direction of [`rope`]), and its angular
/// velocity in the base frame for the rates `θ̇x, θ̇y`: `θ̇x x̂ + θ̇y R_x(θx) ŷ`.
pub(super) fn rope_frame(x: &Vp) -> (Matrix3<f64>, Vector3<f64>) {
    let (sx, cx) = sincos(x[0]);
    let (sy, cy) = sincos(x[2]);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
    let ry = Matrix3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
    (rx * ry, Vector3::new(x[1], x[3] * cx, x[3] * sx))
}

/// Pendulum dynamics constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct PendDyn {
    pub(super) qc: Vp,
    pub(super) k_range: [f64; 2],
    pub(super) b_max: f64,
    pub(super) omega: f64,
    pub(super) omega_std: f64,
    pub(super) zeta: f64,
    pub(super) zeta_std: f64,
    pub(super) length: f64,
    pub(super) length_std: f64,
    pub(super) angle_std: f64,
    gravity: f64,
}

impl PendDyn {
    pub(super) fn new(m: &MotionModel) -> Option<Self> {
        let MotionModel::Pendulum {
            ang_accel_psd,
            omega,
            omega_std,
            zeta,
            zeta_std,
            length_std,
            angle_std,
            drift,
            omega_range,
            gravity,
        } = *m
        else {
            return None;
        };
        let mut qc = Vp::zeros();
        qc[1] = ang_accel_psd;
        qc[3] = ang_accel_psd;
        for k in 4..7 {
            qc[k] = drift[0] * drift[0];
        }
        qc[7] = drift[0] * drift[0];
        qc[8] = sq(2.0 * omega * drift[1]);
        qc[9] = sq(2.0 * omega * drift[2]);
        Some(Self {
            qc,
            k_range: [sq(omega_range[0]), sq(omega_range[1])],
            b_max: 2.0 * omega_range[1],
            omega,
            omega_std,
            zeta,
            zeta_std,
            length: gravity / (omega * omega),
            length_std,
            angle_std,
            gravity,
        })
    }

    /// The gravitational acceleration the prior length is derived from (m/s²).
    pub(super) fn gravity(&self) -> f64 {
        self.gravity
    }

    #[inline]
    pub(super) fn deriv(x: &Vp) -> Vp {
        let mut d = Vp::zeros();
        d[0] = x[1];
        d[1] = -x[8] * crate::math::sin(x[0]) - x[9] * x[1];
        d[2] = x[3];
        d[3] = -x[8] * crate::math::sin(x[2]) - x[9] * x[3];
        d
    }

    pub(super) fn jacobian(x: &Vp) -> Mp {
        let mut a = Mp::zeros();
        let (sx, cx) = sincos(x[0]);
        let (sy, cy) = sincos(x[2]);
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -x[8] * cx;
        a[(1, 1)] = -x[9];
        a[(1, 8)] = -sx;
        a[(1, 9)] = -x[1];
        a[(2, 3)] = 1.0;
        a[(3, 2)] = -x[8] * cy;
        a[(3, 3)] = -x[9];
        a[(3, 8)] = -sy;
        a[(3, 9)] = -x[3];
        a
    }

    pub(super) fn clamp(&self, x: &mut Vp) {
        self.clamp_but_k(x);
        x[8] = x[8].clamp(self.k_range[0], self.k_range[1]);
    }

    /// `x` with `k = 0` when `held`: a held workpiece's dynamics (nothing pulls it toward the
    /// bottom of its swing).
    pub(super) fn as_held(x: &Vp, held: bool) -> Vp {
        let mut x = *x;
        if held {
            x[8] = 0.0;
        }
        x
    }

    /// The length's and the damping's bounds (a held prediction runs with `k = 0`, outside
    /// `k`'s).
    fn clamp_but_k(&self, x: &mut Vp) {
        x[7] = x[7].max(MIN_LENGTH);
        x[9] = x[9].clamp(0.0, self.b_max);
    }

    /// The mean advanced by `dt`; `held`: `x` is [`Self::as_held`]'s (its `k` stays 0).
    pub(super) fn advance(&self, x: &Vp, dt: f64, max_sub: f64, held: bool) -> Vp {
        let mut x = rk4(x, dt, max_sub, Self::deriv);
        match held {
            true => self.clamp_but_k(&mut x),
            false => self.clamp(&mut x),
        }
        x
    }

    /// The process noise's spectral densities at state `x`: the swing angles' is the configured
    /// `ang_accel_psd` at the prior's rope length, scaled by `(ℓ₀/ℓ)²` at the state's length
    /// `ℓ`. What the model leaves out (drag, the rope's stretch, a nudge) accelerates the
    /// workpiece, a force per mass the same on any rope; an angular density fixed in rad²/s³
    /// would let a 10 m rope's workpiece wander 80 times more, in metres, than the prior's
    /// 1.1 m (its filter then passes the camera's noise through nearly unfiltered).
    #[inline]
    pub(super) fn process_noise(&self, x: &Vp) -> Vp {
        let mut q = self.qc;
        let s = sq(self.length / x[7].max(MIN_LENGTH));
        q[1] *= s;
        q[3] *= s;
        q
    }

    /// Mean and covariance together, as [`super::axis::AxisDyn::predict`]: the covariance in
    /// intervals of at most [`cov_substep`] with the Jacobian at each interval's midpoint, the
    /// mean in RK4 substeps of [`mean_substep`] within them.
    pub(super) fn predict(&self, s: &mut Pend, dt: f64, max_sub: f64) {
        self.predict_with(s, dt, max_sub, false);
    }

    /// [`Self::predict`]; `held`: the workpiece is held (`estimator::still`), so nothing pulls
    /// it toward the bottom of its swing — the prediction runs with `k = 0` (only the damping
    /// and the process noise move the angles), and the stillness it then meets says nothing
    /// of the rope's angle. `k` itself is kept.
    pub(super) fn predict_with(&self, s: &mut Pend, dt: f64, max_sub: f64, held: bool) {
        if dt <= 0.0 {
            return;
        }
        let k = s.x[8];
        s.x = Self::as_held(&s.x, held);
        // The swing's rate: its frequency, or its damping if faster.
        let rate = sqrt(k.max(0.0)).max(s.x[9].abs());
        let n = substeps(dt, cov_substep(rate).max(max_sub));
        let h = dt / n as f64;
        let mean_sub = mean_substep(rate, max_sub);
        let advance = |x: &Vp, h: f64| self.advance(x, h, mean_sub, held);
        for _ in 0..n {
            // A control-rate step: the Jacobian at its start; a longer one: at its midpoint.
            let a = if h <= max_sub {
                let a = Self::jacobian(&s.x);
                s.x = self.advance(&s.x, h, max_sub, held);
                a
            } else {
                let mid = advance(&s.x, 0.5 * h);
                s.x = advance(&mid, 0.5 * h);
                Self::jacobian(&mid)
            };
            cov_step::<PD, 4>(&a, &self.process_noise(&s.x), h, &mut s.p);
        }
        if held {
            s.x[8] = k;
        }
    }

    /// Position, velocity, acceleration of the point.
    pub(super) fn kinematics(x: &Vp) -> [Vector3<f64>; 3] {
        let [d, dx, dy, dxx, dxy, dyy] = rope(x[0], x[2]);
        let l = x[7];
        let (wx, wy) = (x[1], x[3]);
        let ax = -x[8] * crate::math::sin(x[0]) - x[9] * wx;
        let ay = -x[8] * crate::math::sin(x[2]) - x[9] * wy;
        let c = Vector3::new(x[4], x[5], x[6]);
        [
            c + d * l,
            (dx * wx + dy * wy) * l,
            (dx * ax + dy * ay + dxx * (wx * wx) + dxy * (2.0 * wx * wy) + dyy * (wy * wy)) * l,
        ]
    }

    /// Measurement Jacobian `∂p/∂x` (3×10).
    pub(super) fn h(x: &Vp) -> SMatrix<f64, 3, PD> {
        let [d, dx, dy, ..] = rope(x[0], x[2]);
        let l = x[7];
        let mut h = SMatrix::<f64, 3, PD>::zeros();
        for r in 0..3 {
            h[(r, 0)] = dx[r] * l;
            h[(r, 2)] = dy[r] * l;
            h[(r, 4 + r)] = 1.0;
            h[(r, 7)] = d[r];
        }
        h
    }

    /// Velocity Jacobian `∂v/∂x` (3×10) of `v = ℓ (∂x θ̇x + ∂y θ̇y)`: the angles count as much
    /// as the rates (at the bottom of a swing the vertical velocity's first-order term is the
    /// angle's, `ℓ θ̇ δθ`, while its rate term vanishes), and so does the length.
    pub(super) fn h_velocity(x: &Vp) -> SMatrix<f64, 3, PD> {
        let [_, dx, dy, dxx, dxy, dyy] = rope(x[0], x[2]);
        let (l, wx, wy) = (x[7], x[1], x[3]);
        let mut j = SMatrix::<f64, 3, PD>::zeros();
        for r in 0..3 {
            j[(r, 0)] = (dxx[r] * wx + dxy[r] * wy) * l;
            j[(r, 1)] = dx[r] * l;
            j[(r, 2)] = (dxy[r] * wx + dyy[r] * wy) * l;
            j[(r, 3)] = dy[r] * l;
            j[(r, 7)] = dx[r] * wx + dy[r] * wy;
        }
        j
    }

    /// Fuses a position measurement `z` (noise covariance `r`) into `s` by an iterated EKF
    /// update: Gauss–Newton on the prior and the measurement, the measurement relinearised at
    /// each iterate (`iterations` ≥ 1; 1 is the plain EKF). The rope direction is strongly
    /// nonlinear in the angles while they are uncertain (a swing seen first at its turning
    /// point); relinearising keeps the pivot, the angles and the length consistent with what was
    /// measured. Covariance in Joseph form at the last linearisation.
    pub(super) fn fuse(&self, s: &mut Pend, z: &Vector3<f64>, r: &Matrix3<f64>, iterations: u32) {
        let prior = s.x;
        let mut x = prior;
        let mut last = None;
        for _ in 0..iterations.max(1) {
            let hx = Self::h(&x);
            let ph = s.p * hx.transpose();
            let Some(si) = (hx * ph + r).try_inverse() else {
                break;
            };
            let gain = ph * si;
            let nu = z - Self::kinematics(&x)[0] - hx * (prior - x);
            x = prior + gain * nu;
            self.clamp(&mut x);
            last = Some((gain, hx));
        }
        let Some((gain, hx)) = last else {
            return;
        };
        s.x = x;
        let ikh = Mp::identity() - gain * hx;
        let p = ikh * s.p * ikh.transpose() + gain * r * gain.transpose();
        s.p = (p + p.transpose()) * 0.5;
    }

    /// The prior at a first measurement `p0` (variance `var`): hanging straight down at rest
    /// from a pivot `ℓ₀` above, with the angles' and the distance's uncertainty carried into the
    /// pivot so that the prior predicts `p0` exactly (correlated).
    pub(super) fn start(&self, p0: &Vector3<f64>, var: &Vector3<f64>, vel_std: f64) -> Pend {
        let seen = Seen::at_rest(*p0, *var, self.angle_std, vel_std);
        self.start_at(
            &seen,
            self.omega,
            self.omega_std,
            self.length,
            self.length_std,
        )
    }

    /// The prior for what was `seen` of the point, with a prior frequency and rope length (a
    /// bank's hypothesis, or the configured ones): the rope along the seen direction, its
    /// rates from the seen velocity, the pivot `ℓ` up the rope from the point. The angles',
    /// rates' and length's uncertainties are carried into the pivot (linearised at the seen
    /// angles) so that the prior predicts the seen position exactly.
    pub(super) fn start_at(
        &self,
        seen: &Seen,
        omega: f64,
        omega_std: f64,
        length: f64,
        length_std: f64,
    ) -> Pend {
        let l = length;
        let [d, ddx, ddy, ..] = rope(seen.angles[0], seen.angles[1]);
        let mut x = Vp::zeros();
        x[0] = seen.angles[0];
        x[2] = seen.angles[1];
        // v = ℓ (∂x d ω_x + ∂y d ω_y); the two tangents are orthogonal.
        x[1] = seen.velocity.dot(&ddx) / (l * ddx.norm_squared().max(1e-6));
        x[3] = seen.velocity.dot(&ddy) / (l * ddy.norm_squared().max(1e-6));
        let pivot = seen.position - d * l;
        x[4] = pivot.x;
        x[5] = pivot.y;
        x[6] = pivot.z;
        x[7] = l;
        x[8] = omega * omega;
        x[9] = 2.0 * self.zeta * omega;
        // Free variables: θx, θ̇x, θy, θ̇y, ℓ, k, b, and the position noise; the pivot is
        // p − ℓ d(θ), linearised at the seen angles.
        let mut j = SMatrix::<f64, PD, 10>::zeros();
        let mut sig = SVector::<f64, 10>::zeros();
        let w_std = seen.velocity_std / l;
        j[(0, 0)] = 1.0;
        sig[0] = seen.angle_std[0];
        j[(1, 1)] = 1.0;
        sig[1] = w_std;
        j[(2, 2)] = 1.0;
        sig[2] = seen.angle_std[1];
        j[(3, 3)] = 1.0;
        sig[3] = w_std;
        j[(7, 4)] = 1.0;
        sig[4] = length_std;
        j[(8, 5)] = 1.0;
        sig[5] = 2.0 * omega * omega_std;
        j[(9, 6)] = 1.0;
        sig[6] = 2.0 * omega * self.zeta_std;
        for r in 0..3 {
            j[(4 + r, 0)] = -l * ddx[r];
            j[(4 + r, 2)] = -l * ddy[r];
            j[(4 + r, 4)] = -d[r];
            j[(4 + r, 7 + r)] = 1.0;
            sig[7 + r] = sqrt(seen.position_var[r]);
        }
        let js = j * SMatrix::<f64, 10, 10>::from_diagonal(&sig);
        Pend {
            x,
            p: js * js.transpose(),
        }
    }
}

/// A position measurement's innovation against a pendulum filter's prediction: what the gate,
/// the hypothesis bank, the jump fit's rivals and the still point each judge a frame by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct PendInnovation {
    /// The predicted position.
    pub(super) predicted: Vector3<f64>,
    /// Measured − predicted.
    pub(super) nu: Vector3<f64>,
    /// The innovation covariance's inverse and determinant.
    pub(super) s_inv: Matrix3<f64>,
    pub(super) det: f64,
    /// Mahalanobis² of `nu`.
    pub(super) d2: f64,
}

impl PendInnovation {
    /// `z` (noise covariance `r`) against `pend`'s prediction; `None` when the innovation
    /// covariance cannot be inverted.
    pub(super) fn of(pend: &Pend, z: &Vector3<f64>, r: &Matrix3<f64>) -> Option<Self> {
        let hx = PendDyn::h(&pend.x);
        let predicted = PendDyn::kinematics(&pend.x)[0];
        let nu = z - predicted;
        let s = hx * pend.p * hx.transpose() + r;
        let s_inv = s.try_inverse()?;
        Some(Self {
            predicted,
            nu,
            s_inv,
            det: s.determinant(),
            d2: (nu.transpose() * s_inv * nu)[0],
        })
    }

    /// The Gaussian log-likelihood (nats, the constant left out), `d2` capped at `gate` so
    /// that one outlier cannot decide between hypotheses; `None` when it is not finite.
    pub(super) fn log_likelihood(&self, gate: f64) -> Option<f64> {
        (self.d2.is_finite() && self.det > 0.0).then(|| -0.5 * (self.d2.min(gate) + ln(self.det)))
    }
}

/// What is known of the measured point when a filter starts: its position, velocity and the
/// rope's angles, with their uncertainties.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Seen {
    pub(super) position: Vector3<f64>,
    pub(super) position_var: Vector3<f64>,
    pub(super) velocity: Vector3<f64>,
    pub(super) velocity_std: f64,
    pub(super) angles: [f64; 2],
    pub(super) angle_std: [f64; 2],
}

impl Seen {
    /// One measurement: hanging straight down, at rest within `vel_std`.
    pub(super) fn at_rest(
        position: Vector3<f64>,
        position_var: Vector3<f64>,
        angle_std: f64,
        vel_std: f64,
    ) -> Self {
        Self {
            position,
            position_var,
            velocity: Vector3::zeros(),
            velocity_std: vel_std,
            angles: [0.0; 2],
            angle_std: [angle_std; 2],
        }
    }

    /// The first few measurements `(t, p)` (equal variance `var` per axis), fitted by a
    /// quadratic in time per axis about their mean time `t̄`: position, velocity and
    /// acceleration at `t̄`. A hanging point accelerates as gravity and the rope's pull along
    /// it, `a = g + f d`, so the rope direction is `d ∝ a − g` whatever the rope's length;
    /// that fixes the phase of the swing, which a prior at rest does not (seen first at a
    /// turning point, the filter from rest diverges within 0.3 s and restarts). Returns
    /// `(t̄, seen)`, or `None` with fewer than 4 measurements, a degenerate spread of times, or
    /// residuals the fit cannot explain (an outlier among them: χ² over `gate`).
    pub(super) fn fit(
        samples: &[(f64, Vector3<f64>)],
        var: &Vector3<f64>,
        gravity: f64,
        gate: f64,
    ) -> Option<(f64, Self)> {
        let n = samples.len();
        if n < 4 {
            return None;
        }
        let tm = samples.iter().map(|s| s.0).sum::<f64>() / n as f64;
        // Normal equations of p(τ) = c0 + c1 τ + c2 τ²/2, τ = t − t̄.
        let mut ata = Matrix3::zeros();
        let mut atb = SMatrix::<f64, 3, 3>::zeros();
        for (t, p) in samples {
            let tau = t - tm;
            let row = Vector3::new(1.0, tau, 0.5 * tau * tau);
            ata += row * row.transpose();
            atb += row * p.transpose();
        }
        let inv = ata.try_inverse()?;
        if !inv.iter().all(|v| v.is_finite()) || inv[(2, 2)] <= 0.0 {
            return None;
        }
        let c = inv * atb; // rows: c0, c1, c2; columns: axes
        let mut chi2 = 0.0;
        for (t, p) in samples {
            let tau = t - tm;
            for k in 0..3 {
                let fit = c[(0, k)] + c[(1, k)] * tau + c[(2, k)] * 0.5 * tau * tau;
                chi2 += sq(p[k] - fit) / var[k];
            }
        }
        let dof = (3 * (n - 3)) as f64;
        if chi2.is_nan() || chi2 > gate.max(1.0) * dof.max(1.0) {
            return None;
        }
        let row = |r: usize| Vector3::new(c[(r, 0)], c[(r, 1)], c[(r, 2)]);
        let (position, velocity, accel) = (row(0), row(1), row(2));
        let var_max = var.max();
        let pull = Vector3::new(0.0, 0.0, -gravity) - accel;
        let f = pull.norm();
        if f.is_nan() || f <= 0.2 * gravity {
            return None;
        }
        let d = pull / f;
        let [tx, ty] = rope_angles(&d);
        let a_std = sqrt(inv[(2, 2)] * var_max);
        let angle = a_std / f;
        Some((
            tm,
            Self {
                position,
                position_var: var * inv[(0, 0)],
                velocity,
                velocity_std: sqrt(inv[(1, 1)] * var_max),
                angles: [tx, ty],
                angle_std: [angle; 2],
            },
        ))
    }
}

/// The world-frame variances (per base axis) of the orientation and angular velocity of the rope
/// model's `R = R_rope R_o`, `ω = ω_rope + R_rope ω_o`: the rope frame's error `G δθ` (`G = [x̂,
/// R_x ŷ]`, the angles' axes) and the workpiece's left error in the rope frame, `R_rope δ_o`
/// (the two filters are independent); for `ω_rope = θ̇x x̂ + θ̇y R_x ŷ`, the rates' and θx's
/// (`∂(R_x ŷ)/∂θx = R_x ẑ`) terms. First order, with every covariance term.
pub(super) fn rope_orientation_var(
    pend: &Pend,
    orient_p: &SMatrix<f64, 6, 6>,
    rr: &Matrix3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (sx, cx) = crate::math::sincos(pend.x[0]);
    let (ay, az) = (Vector3::new(0.0, cx, sx), Vector3::new(0.0, -sx, cx));
    // Over (θx, θ̇x, θy, θ̇y): the orientation's Jacobian and the angular velocity's.
    let mut g = SMatrix::<f64, 3, 4>::zeros();
    g.set_column(0, &Vector3::x());
    g.set_column(2, &ay);
    let mut gw = SMatrix::<f64, 3, 4>::zeros();
    gw.set_column(0, &(az * pend.x[3]));
    gw.set_column(1, &Vector3::x());
    gw.set_column(3, &ay);
    let pa = pend.p.fixed_view::<4, 4>(0, 0).into_owned();
    let po = orient_p.fixed_view::<3, 3>(0, 0).into_owned();
    let pw = orient_p.fixed_view::<3, 3>(3, 3).into_owned();
    let so = g * pa * g.transpose() + rr * po * rr.transpose();
    let sw = gw * pa * gw.transpose() + rr * pw * rr.transpose();
    (so.diagonal(), sw.diagonal())
}

#[cfg(test)]
mod tests {
    use super::super::axis::discretize_dense;
    use super::*;

    pub(super) fn pendulum_state() -> (PendDyn, Pend) {
        let pd = PendDyn::new(&MotionModel::HANGING_PENDULUM).unwrap();
        let mut s = pd.start(&Vector3::new(1.2, 0.1, 1.2), &Vector3::repeat(1e-6), 1.0);
        s.x[0] = 0.25;
        s.x[1] = -0.4;
        s.x[2] = -0.1;
        s.x[3] = 0.2;
        (pd, s)
    }

    #[test]
    pub(super) fn pendulum_covariance_step_matches_the_dense_one() {
        // A control-rate step and a rewind's 5 ms substep (the fourth-order series).
        for (dt, tol) in [(1e-3, 1e-6), (5e-3, 1e-12)] {
            let (pd, s) = pendulum_state();
            let a = PendDyn::jacobian(&s.x);
            let (phi, q) = discretize_dense(&a, &pd.qc, dt);
            let dense = phi * s.p * phi.transpose() + q;
            let mut p = s.p;
            cov_step::<PD, 4>(&a, &pd.qc, dt, &mut p);
            let err = (p - dense).amax() / dense.amax();
            assert!(err < tol, "dt {dt}: relative difference {err:e}");
        }
    }

    #[test]
    pub(super) fn pendulum_kinematics_are_the_derivatives_of_the_motion() {
        // Velocity and acceleration of the measured point against central differences of the
        // position along the model's own motion, and the measurement Jacobian against
        // differences of the position in each state.
        let (_, s) = pendulum_state();
        let h = 1e-4;
        // Forwards and backwards along the model's own motion (one RK4 step of ±h).
        let at = |dt: f64| PendDyn::kinematics(&rk4(&s.x, dt, 1.0, PendDyn::deriv));
        let [p0, v0, a0] = PendDyn::kinematics(&s.x);
        let (pp, pm) = (at(h), at(-h));
        let v_fd = (pp[0] - pm[0]) / (2.0 * h);
        let a_fd = (pp[0] - p0 * 2.0 + pm[0]) / (h * h);
        assert!((v_fd - v0).norm() < 1e-6, "{v_fd} vs {v0}");
        assert!((a_fd - a0).norm() < 1e-4, "{a_fd} vs {a0}");
        assert!(((pp[1] - pm[1]) / (2.0 * h) - a0).norm() < 1e-6);
        let hx = PendDyn::h(&s.x);
        for k in 0..PD {
            let mut xp = s.x;
            let mut xm = s.x;
            xp[k] += 1e-6;
            xm[k] -= 1e-6;
            let d = (PendDyn::kinematics(&xp)[0] - PendDyn::kinematics(&xm)[0]) / 2e-6;
            for r in 0..3 {
                assert!(
                    (d[r] - hx[(r, k)]).abs() < 1e-7,
                    "∂p{r}/∂x{k}: {} vs {}",
                    d[r],
                    hx[(r, k)]
                );
            }
        }
    }

    #[test]
    fn a_fit_of_five_measurements_finds_the_rope_direction_and_refuses_an_outlier() {
        // The model's own swing with k ℓ = g (a point pendulum: a − g is along the rope), seen
        // at 30 Hz without noise: the fitted angles are the model's at the fit's mean time.
        let (pd, mut s) = pendulum_state();
        s.x[7] = 1.1;
        s.x[8] = 9.80665 / 1.1;
        s.x[9] = 0.0;
        let mut samples = [(0.0, Vector3::zeros()); 5];
        let mut x = s.x;
        for (i, smp) in samples.iter_mut().enumerate() {
            *smp = (i as f64 / 30.0, PendDyn::kinematics(&x)[0]);
            x = pd.advance(&x, 1.0 / 30.0, 0.005, false);
        }
        let var = Vector3::repeat(1e-6);
        let (tm, seen) = Seen::fit(&samples, &var, 9.80665, 16.27).unwrap();
        let mid = rk4(&s.x, tm, 0.005, PendDyn::deriv);
        let [p, v, _] = PendDyn::kinematics(&mid);
        assert!(
            (seen.angles[0] - mid[0]).abs() < 0.02,
            "{:?} vs {}",
            seen.angles,
            mid[0]
        );
        assert!(
            (seen.angles[1] - mid[2]).abs() < 0.02,
            "{:?} vs {}",
            seen.angles,
            mid[2]
        );
        assert!(
            (seen.position - p).norm() < 2e-3,
            "{} vs {p}",
            seen.position
        );
        assert!(
            (seen.velocity - v).norm() < 0.02 * v.norm(),
            "{} vs {v}",
            seen.velocity
        );
        // The prior started there predicts the fitted position exactly.
        let start = pd.start_at(&seen, 3.0, 0.3, 1.1, 0.2);
        assert!((PendDyn::kinematics(&start.x)[0] - seen.position).norm() < 1e-12);
        // One measurement 5 cm off (50 σ): the fit is refused.
        samples[2].1.y += 0.05;
        assert!(Seen::fit(&samples, &var, 9.80665, 16.27).is_none());
    }
}
