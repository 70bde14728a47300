//! The orientation filter: an error state on SO(3), or a per-axis chart filter about a
//! reference orientation.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::axis::{empty_axis, init_axis, substeps, Axis, AxisDyn, AxisKind};
use super::config::OrientationConfig;
use crate::so3::{left_jacobian, left_jacobian_inv, rotation_exp, rotation_log};

/// The orientation filter's state: an error state on SO(3) (`r`, `w`, `p`), or, with a swing
/// model, a per-axis filter of the chart coordinates `φ` of `r = exp(φ) r_ref` (`chart`), from
/// which `r`, `w` and the diagonal of `p` are derived.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Orient {
    pub(super) r: Matrix3<f64>,
    pub(super) w: Vector3<f64>,
    pub(super) p: SMatrix<f64, 6, 6>,
    pub(super) r_ref: Matrix3<f64>,
    pub(super) chart: [Axis; 3],
}

impl Orient {
    pub(super) fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            w: Vector3::zeros(),
            p: SMatrix::zeros(),
            r_ref: Matrix3::identity(),
            chart: [empty_axis(); 3],
        }
    }

    pub(super) fn start(o: &OrientationConfig, r: &Matrix3<f64>) -> Self {
        let mut p = SMatrix::<f64, 6, 6>::zeros();
        for k in 0..3 {
            p[(k, k)] = o.meas_std * o.meas_std;
            p[(k + 3, k + 3)] = o.init_ang_vel_std * o.init_ang_vel_std;
        }
        let chart = match &o.swing {
            Some(m) => [init_axis(m, 0.0, o.meas_std * o.meas_std, o.init_ang_vel_std, 1.0); 3],
            None => [empty_axis(); 3],
        };
        Self {
            r: *r,
            w: Vector3::zeros(),
            p,
            r_ref: *r,
            chart,
        }
    }

    pub(super) fn phi(&self) -> Vector3<f64> {
        Vector3::new(self.chart[0].x[0], self.chart[1].x[0], self.chart[2].x[0])
    }

    /// Chart mode: `r`, `w` and the diagonal of `p` from the chart axes.
    pub(super) fn sync(&mut self) {
        let phi = self.phi();
        let phid = Vector3::new(self.chart[0].x[1], self.chart[1].x[1], self.chart[2].x[1]);
        self.r = rotation_exp(&phi) * self.r_ref;
        self.w = left_jacobian(&phi) * phid;
        for k in 0..3 {
            self.p[(k, k)] = self.chart[k].p[(0, 0)];
            self.p[(k + 3, k + 3)] = self.chart[k].p[(1, 1)];
        }
    }

    /// Chart mode: moves the reference onto the estimated centre (oscillator) or the current
    /// orientation (other models) once it is more than 0.3 rad away. The mean is carried over
    /// exactly (`exp(φ') = exp(φ) exp(−c)`, the rates through the left Jacobians, the centre to
    /// the new reference); the per-axis covariances are kept.
    pub(super) fn recenter(&mut self, dynm: &AxisDyn) {
        let osc = dynm.kind == AxisKind::Oscillator;
        let c = if osc {
            Vector3::new(self.chart[0].x[2], self.chart[1].x[2], self.chart[2].x[2])
        } else {
            self.phi()
        };
        if c.norm() <= 0.3 {
            return;
        }
        let phi = self.phi();
        let phid = Vector3::new(self.chart[0].x[1], self.chart[1].x[1], self.chart[2].x[1]);
        let shift = rotation_exp(&(-c));
        let phi_new = rotation_log(&(rotation_exp(&phi) * shift));
        let phid_new = left_jacobian_inv(&phi_new) * (left_jacobian(&phi) * phid);
        self.r_ref = rotation_exp(&c) * self.r_ref;
        for k in 0..3 {
            self.chart[k].x[0] = phi_new[k];
            self.chart[k].x[1] = phid_new[k];
            if osc {
                self.chart[k].x[2] = 0.0;
            }
        }
        self.sync();
    }

    /// Constant angular velocity over `dt`, in substeps of at most `max_sub`. The left error
    /// `R = exp([δθ]×) R̂` obeys `δθ̇ = ω × δθ + δω`, so over a substep `h` the transition is
    /// exact in closed form: `Φ₁₁ = exp([ω h]×)`, `Φ₁₂ = h J_l(ω h)` (`∫₀ʰ exp([ω]× s) ds`); the
    /// process noise on `ω` (PSD `psd`) is its expansion to third order in `h`.
    pub(super) fn predict(&mut self, dt: f64, psd: f64, max_sub: f64) {
        if dt <= 0.0 {
            return;
        }
        let n = substeps(dt, max_sub);
        let h = dt / n as f64;
        let step = rotation_exp(&(self.w * h));
        let mut phi = SMatrix::<f64, 6, 6>::identity();
        phi.fixed_view_mut::<3, 3>(0, 0).copy_from(&step);
        phi.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(left_jacobian(&(self.w * h)) * h));
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        let (q11, q12, q22) = (psd * h * h * h / 3.0, psd * h * h * 0.5, psd * h);
        for k in 0..3 {
            q[(k, k)] = q11;
            q[(k, k + 3)] = q12;
            q[(k + 3, k)] = q12;
            q[(k + 3, k + 3)] = q22;
        }
        for _ in 0..n {
            self.r = step * self.r;
            let p = phi * self.p * phi.transpose() + q;
            self.p = (p + p.transpose()) * 0.5;
        }
    }
}
