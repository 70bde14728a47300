//! The orientation filter: an error state on SO(3), or a per-axis chart filter about a
//! reference orientation.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::axis::{empty_axis, init_axis, Axis, AxisDyn, AxisKind};
use super::config::OrientationConfig;
use crate::so3::{left_jacobian, rotation_exp, skew};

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
    /// orientation (other models) once it is more than 0.3 rad away, shifting the coordinates to
    /// first order.
    pub(super) fn recenter(&mut self, dynm: &AxisDyn) {
        let c = if dynm.kind == AxisKind::Oscillator {
            Vector3::new(self.chart[0].x[2], self.chart[1].x[2], self.chart[2].x[2])
        } else {
            self.phi()
        };
        if c.norm() <= 0.3 {
            return;
        }
        self.r_ref = rotation_exp(&c) * self.r_ref;
        for k in 0..3 {
            self.chart[k].x[0] -= c[k];
            if dynm.kind == AxisKind::Oscillator {
                self.chart[k].x[2] -= c[k];
            }
        }
        self.sync();
    }

    pub(super) fn predict(&mut self, dt: f64, psd: f64) {
        if dt <= 0.0 {
            return;
        }
        self.r = rotation_exp(&(self.w * dt)) * self.r;
        let mut a = SMatrix::<f64, 6, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&self.w));
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        let ad = a * dt;
        let phi = SMatrix::<f64, 6, 6>::identity() + ad + ad * ad * 0.5;
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        let (q11, q12, q22) = (psd * dt * dt * dt / 3.0, psd * dt * dt * 0.5, psd * dt);
        for k in 0..3 {
            q[(k, k)] = q11;
            q[(k, k + 3)] = q12;
            q[(k + 3, k)] = q12;
            q[(k + 3, k + 3)] = q22;
        }
        let p = phi * self.p * phi.transpose() + q;
        self.p = (p + p.transpose()) * 0.5;
    }
}
