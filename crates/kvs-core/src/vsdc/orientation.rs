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

    /// Constant angular velocity over `dt`. The left error `R = exp([δθ]×) R̂` obeys
    /// `δθ̇ = W δθ + δω` with `W = [ω]×`, so over an interval `h` the transition is exact in
    /// closed form: `Φ₁₁ = exp(W h)`, `Φ₁₂ = h J_l(ω h)` (`∫₀ʰ exp(W s) ds`). The process noise
    /// on `ω` (PSD `psd`) is `Q = psd ∫₀ʰ [[B Bᵀ, B], [Bᵀ, I]] ds` with `B(s) = ∫₀ˢ exp(W u) du`:
    /// `Q₁₁ = psd (h³/3 I + h⁵/60 W²)`, `Q₁₂ = psd (h²/2 I + h³/6 W + h⁴/24 W²)`, `Q₂₂ = psd h I`,
    /// exact to `(|ω| h)³/20` relative. The interval is split so that `|ω| h ≤` [`MAX_TURN`]
    /// (but into no more than 1 ms steps): one step for a frame's 33 ms at up to 3 rad/s, where
    /// the configured substeps took seven.
    pub(super) fn predict(&mut self, dt: f64, psd: f64) {
        if dt <= 0.0 {
            return;
        }
        let n = steps(dt, &self.w);
        let h = dt / n as f64;
        let wh = self.w * h;
        let step = rotation_exp(&wh);
        let mut phi = SMatrix::<f64, 6, 6>::identity();
        phi.fixed_view_mut::<3, 3>(0, 0).copy_from(&step);
        phi.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(left_jacobian(&wh) * h));
        let w = crate::so3::skew(&self.w);
        let w2 = w * w;
        let (h2, h3) = (h * h, h * h * h);
        let q11 = (Matrix3::identity() * (h3 / 3.0) + w2 * (h3 * h2 / 60.0)) * psd;
        let q12 = (Matrix3::identity() * (h2 * 0.5) + w * (h3 / 6.0) + w2 * (h2 * h2 / 24.0)) * psd;
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        q.fixed_view_mut::<3, 3>(0, 0).copy_from(&q11);
        q.fixed_view_mut::<3, 3>(0, 3).copy_from(&q12);
        q.fixed_view_mut::<3, 3>(3, 0).copy_from(&q12.transpose());
        q.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * (psd * h)));
        for _ in 0..n {
            self.r = step * self.r;
            let p = phi * self.p * phi.transpose() + q;
            self.p = (p + p.transpose()) * 0.5;
        }
    }
}

/// How many steps [`Orient::predict`] takes over `dt` at the rate `w`: at most [`MAX_TURN`] of
/// turn each, but never finer than control-rate (1 ms) steps, so that a runaway or non-finite
/// rate cannot stall the tick.
fn steps(dt: f64, w: &Vector3<f64>) -> usize {
    substeps(dt * w.norm(), MAX_TURN).min(substeps(dt, 1e-3))
}

/// Largest turn of one orientation prediction step (rad): `Q`'s series is exact to
/// `MAX_TURN³/20` (5e-5) relative.
const MAX_TURN: f64 = 0.1;

#[cfg(test)]
mod tests {
    use super::*;

    /// One closed-form step over a frame's interval, and a long prediction in its few
    /// `MAX_TURN` steps, against 0.1 ms steps (which converge on the exact `Φ P Φᵀ + Q`).
    #[test]
    fn a_long_step_matches_fine_steps() {
        for (w, dt) in [
            (Vector3::new(1.0, -2.0, 0.5), 0.033),
            (Vector3::new(1.0, -2.0, 0.5), 0.5),
            (Vector3::new(0.0, 0.0, 8.0), 0.2),
            (Vector3::zeros(), 1.0),
        ] {
            let mut a = Orient::identity();
            a.w = w;
            let l = SMatrix::<f64, 6, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 * 0.01);
            a.p = l * l.transpose() + SMatrix::<f64, 6, 6>::identity() * 1e-4;
            let mut b = a;
            a.predict(dt, 0.05);
            let n = (dt / 1e-4).round() as usize;
            for _ in 0..n {
                b.predict(dt / n as f64, 0.05);
            }
            let rel = (a.p - b.p).amax() / b.p.amax();
            assert!(
                rel < 1e-6,
                "w {w:?}, dt {dt}: P differs by {rel:e} relative"
            );
            assert!(
                (a.r - b.r).amax() < 1e-9,
                "w {w:?}, dt {dt}: the rotation differs"
            );
        }
    }

    /// A frame is one step up to 3 rad/s, a second's blackout a few; a runaway or non-finite
    /// rate is bounded by control-rate steps.
    #[test]
    fn the_steps_follow_the_turn_and_stay_bounded() {
        assert_eq!(steps(0.033, &Vector3::new(0.0, 3.0, 0.0)), 1);
        assert_eq!(steps(1.0, &Vector3::new(0.0, 3.0, 0.0)), 30);
        assert_eq!(steps(1.0, &Vector3::zeros()), 1);
        assert_eq!(steps(1.0, &Vector3::new(1e9, 0.0, 0.0)), 1000);
        assert_eq!(steps(1.0, &Vector3::new(f64::NAN, 0.0, 0.0)), 1000);
    }
}
