//! The hanging-pendulum position model (an EKF over 10 states).

use nalgebra::{SMatrix, SVector, Vector3};

use super::axis::{cov_step, rk4};
use super::config::MotionModel;
use crate::math::{sincos, sq, sqrt};

/// State size of the pendulum model: `θx, θ̇x, θy, θ̇y, pivot (3), ℓ, k = ω², b = 2ζω`.
pub(super) const PD: usize = super::config::PENDULUM_STATES;
pub(super) type Vp = SVector<f64, PD>;
pub(super) type Mp = SMatrix<f64, PD, PD>;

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
        })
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
        x[7] = x[7].max(0.05);
        x[8] = x[8].clamp(self.k_range[0], self.k_range[1]);
        x[9] = x[9].clamp(0.0, self.b_max);
    }

    pub(super) fn advance_mean(&self, x: &Vp, dt: f64, max_sub: f64) -> Vp {
        let mut x = rk4(x, dt, max_sub, Self::deriv);
        self.clamp(&mut x);
        x
    }

    pub(super) fn predict(&self, s: &mut Pend, dt: f64, max_sub: f64) {
        if dt <= 0.0 {
            return;
        }
        let a = Self::jacobian(&s.x);
        s.x = self.advance_mean(&s.x, dt, max_sub);
        cov_step::<PD, 4>(&a, &self.qc, dt, &mut s.p);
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

    /// The prior at a first measurement `p0` (variance `var`): hanging straight down at rest
    /// from a pivot `ℓ₀` above, with the angles' and the distance's uncertainty carried into the
    /// pivot so that the prior predicts `p0` exactly (correlated).
    pub(super) fn start(&self, p0: &Vector3<f64>, var: &Vector3<f64>, vel_std: f64) -> Pend {
        let l = self.length;
        let mut x = Vp::zeros();
        x[4] = p0.x;
        x[5] = p0.y;
        x[6] = p0.z + l;
        x[7] = l;
        x[8] = self.omega * self.omega;
        x[9] = 2.0 * self.zeta * self.omega;
        // Free variables: θx, θ̇x, θy, θ̇y, ℓ, k, b, and the measurement noise; the pivot is
        // p0 − ℓ d(θ) + noise, linearised at θ = 0 (d = −z, ∂d/∂θx = y, ∂d/∂θy = −x).
        let mut j = SMatrix::<f64, PD, 10>::zeros();
        let mut sig = SVector::<f64, 10>::zeros();
        let w_std = vel_std / l;
        let (as_, ls) = (self.angle_std, self.length_std);
        j[(0, 0)] = 1.0;
        sig[0] = as_;
        j[(1, 1)] = 1.0;
        sig[1] = w_std;
        j[(2, 2)] = 1.0;
        sig[2] = as_;
        j[(3, 3)] = 1.0;
        sig[3] = w_std;
        j[(7, 4)] = 1.0;
        sig[4] = ls;
        j[(8, 5)] = 1.0;
        sig[5] = 2.0 * self.omega * self.omega_std;
        j[(9, 6)] = 1.0;
        sig[6] = 2.0 * self.omega * self.zeta_std;
        // pivot = p0 − ℓ d(θ): ∂/∂θx = −ℓ (0, 1, 0), ∂/∂θy = −ℓ (−1, 0, 0), ∂/∂ℓ = −d = (0, 0, 1).
        j[(5, 0)] = -l;
        j[(4, 2)] = l;
        j[(6, 4)] = 1.0;
        for r in 0..3 {
            j[(4 + r, 7 + r)] = 1.0;
            sig[7 + r] = sqrt(var[r]);
        }
        let js = j * SMatrix::<f64, 10, 10>::from_diagonal(&sig);
        Pend {
            x,
            p: js * js.transpose(),
        }
    }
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
        let (pd, mut s) = pendulum_state();
        let dt = 1e-3;
        let a = PendDyn::jacobian(&s.x);
        let (phi, q) = discretize_dense(&a, &pd.qc, dt);
        let dense = phi * s.p * phi.transpose() + q;
        pd.predict(&mut s, dt, 0.005);
        let err = (s.p - dense).amax() / dense.amax();
        assert!(err < 1e-6, "relative difference {err:e}");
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
}
