//! The workpiece's orientation filtered twice under the pendulum model, and the estimate taking
//! the one the rotation measurements favour.
//!
//! In the rope mode ([`crate::vsdc::OrientationConfig::rope`]) the orientation is the rope
//! frame's, from the pendulum's angles, times a slow twist in it: on a rope whose angles the
//! positions fix well the rotation inherits their precision. But the angles of a short rope
//! come from the positions divided by its length, and there a direct filter of the measured
//! rotation ([`crate::vsdc::OrientationConfig::swing`], a chart in the base frame) does better:
//! on the randomized family's draws the two failed on different seeds (tailored law, seeds
//! 9001–9100: 16 and 18 runs over the 1° bound, 8 passing with one only; a 0.52 m rope with
//! 2.8 mm frames, 1.96° RMS in the rope frame against 0.50° directly).
//!
//! Both filters see every rotation measurement. Each one's innovation log-likelihood,
//! `−½ (min(d², gate) + ln det S)` (capped at the gate as the bank's hypotheses are, so one bad
//! frame does not decide), is summed as their difference with a forgetting factor
//! `exp(−Δt / τ)`, `τ` the bank's evidence window ([`crate::vsdc::VsdcConfig::hypothesis_window`]):
//! a sequential likelihood-ratio test that keeps weighing the recent frames; on an established
//! track only (the bank closed): while it acquires, the rope frame's. The estimate moves over
//! to the direct filter (over [`BLEND_TIME`]) once it leads by the bank's switch margin
//! ([`super::super::bank::SWITCH_NATS`]), and the rope frame again once that leads by as much.
//! A restart of the track (any kind) forgets the evidence and returns to the rope frame, which
//! follows the restarted swing; the direct filter still carries the old motion.

use nalgebra::{Matrix3, Vector3};

use super::super::axis::{fuse_axis, AxisDyn};
use super::super::bank::SWITCH_NATS;
use super::super::config::OrientationConfig;
use super::super::orientation::Orient;
use crate::math::{exp, ln};
use crate::so3::{rotation_exp, rotation_log};

/// The direct orientation filter beside the rope frame's, and the evidence between them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Twin {
    /// The workpiece's orientation in the base frame, filtered on a chart.
    pub(in crate::vsdc) orient: Orient,
    /// The discounted log-likelihood ratio, direct over rope frame (nats).
    pub(in crate::vsdc) score: f64,
    /// Capture time of the last scored measurement (s).
    t: f64,
    /// The evidence favours the direct filter.
    pub(in crate::vsdc) direct: bool,
    /// Consecutive rotations the direct filter's own gate rejected.
    outliers: u32,
    /// The direct filter's share of the estimate, in [0, 1]: it moves toward `direct` over
    /// [`BLEND_TIME`], so a change of side does not step the orientation the laws track.
    pub(in crate::vsdc) share: f64,
}

/// How long the estimate takes to move from one filter's orientation to the other's (s): the
/// time the controller fades an estimator restart's jump over by default
/// ([`crate::controller::ModeConfig::handover`]). Switched at once, the 1–2° between them
/// stepped the optimal law's wrist torque by over half its limit (`flex_8hz`, 14 of 48 seeds).
pub(in crate::vsdc) const BLEND_TIME: f64 = 0.3;

impl Twin {
    /// Neither filter favoured, the direct one started at the measured rotation `r` (base
    /// frame) at `t`.
    pub(in crate::vsdc) fn start(o: &OrientationConfig, r: &Matrix3<f64>, t: f64) -> Self {
        Self {
            orient: Orient::start(o, r),
            score: 0.0,
            t,
            direct: false,
            outliers: 0,
            share: 0.0,
        }
    }

    /// An unused twin (no orientation, or not the rope mode).
    pub(in crate::vsdc) fn idle() -> Self {
        Self {
            orient: Orient::identity(),
            score: 0.0,
            t: f64::NEG_INFINITY,
            direct: false,
            outliers: 0,
            share: 0.0,
        }
    }

    /// The evidence forgotten and the estimate back on the rope frame (the track restarted).
    pub(in crate::vsdc) fn favour_rope(&mut self) {
        self.score = 0.0;
        self.direct = false;
        self.share = 0.0;
    }

    /// The estimate has a share of the direct filter, or is moving toward it.
    pub(in crate::vsdc) fn in_use(&self) -> bool {
        self.direct || self.share > 0.0
    }

    /// Moves the direct filter on by `dt` (s).
    pub(in crate::vsdc) fn predict(&mut self, od: &AxisDyn, dt: f64, max_sub: f64) {
        for ax in self.orient.chart.iter_mut() {
            od.predict(ax, dt, max_sub);
        }
        self.orient.sync();
        self.ramp(dt);
    }

    /// [`Self::predict`]'s mean only (a predicted trajectory's samples).
    pub(in crate::vsdc) fn advance_mean(&mut self, od: &AxisDyn, dt: f64, max_sub: f64) {
        for ax in self.orient.chart.iter_mut() {
            ax.x = od.advance_mean(&ax.x, dt, max_sub);
        }
        self.orient.sync();
        self.ramp(dt);
    }

    fn ramp(&mut self, dt: f64) {
        let goal = if self.direct { 1.0 } else { 0.0 };
        let step = dt.max(0.0) / BLEND_TIME;
        self.share += (goal - self.share).clamp(-step, step);
    }

    /// The estimate's orientation and angular velocity (base frame) from the rope frame's
    /// `(r, w)` and the direct filter's, by the direct one's share: `exp(s log(R_d Rᵀ)) R`.
    pub(in crate::vsdc) fn blend(
        &self,
        r: &Matrix3<f64>,
        w: &Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let s = self.share;
        if s <= 0.0 {
            return (*r, *w);
        }
        let d = rotation_log(&(self.orient.r * r.transpose()));
        (
            rotation_exp(&(d * s)) * r,
            w * (1.0 - s) + self.orient.w * s,
        )
    }

    /// [`Self::blend`] on an estimate, its variances mixed by the same share.
    pub(in crate::vsdc) fn blend_into(&self, e: &mut crate::vsdc::Estimate) {
        let s = self.share;
        if s <= 0.0 {
            return;
        }
        (e.rotation, e.angular_velocity) = self.blend(&e.rotation, &e.angular_velocity);
        let p = &self.orient.p;
        let (ov, wv) = (
            Vector3::new(p[(0, 0)], p[(1, 1)], p[(2, 2)]),
            Vector3::new(p[(3, 3)], p[(4, 4)], p[(5, 5)]),
        );
        e.orientation_var = e.orientation_var * (1.0 - s) + ov * s;
        e.angular_velocity_var = e.angular_velocity_var * (1.0 - s) + wv * s;
    }

    /// Scores the measured rotation `rm` (base frame, captured at `t`) under the direct filter
    /// against the rope frame's log-likelihood `rope_ll` of it, and fuses it in the direct
    /// filter unless its own gate rejects it; `max_outliers` rejected in a row start it again
    /// at the measurement, as the rope frame's filter is (and its evidence over). `tau`: the
    /// evidence's forgetting time (s).
    #[allow(clippy::too_many_arguments)]
    pub(in crate::vsdc) fn observe(
        &mut self,
        od: &AxisDyn,
        o: &OrientationConfig,
        rm: &Matrix3<f64>,
        t: f64,
        rope_ll: f64,
        tau: f64,
        max_outliers: u32,
    ) {
        let r2 = o.meas_std * o.meas_std;
        let nu: Vector3<f64> =
            rotation_log(&(rm * self.orient.r_ref.transpose())) - self.orient.phi();
        let (mut d2, mut ln_det) = (0.0, 0.0);
        for k in 0..3 {
            let s = self.orient.chart[k].p[(0, 0)] + r2;
            d2 += nu[k] * nu[k] / s;
            ln_det += ln(s);
        }
        let ll = -0.5 * (d2.min(o.gate) + ln_det);
        let forget = if t > self.t && tau > 0.0 {
            exp(-(t - self.t) / tau)
        } else {
            1.0
        };
        if ll.is_finite() && rope_ll.is_finite() {
            self.score = self.score * forget + (ll - rope_ll);
            self.t = t;
        } else if rope_ll.is_nan() {
            self.favour_rope();
        }
        self.direct = if self.direct {
            self.score > -SWITCH_NATS
        } else {
            self.score > SWITCH_NATS
        };
        if d2 <= o.gate {
            self.outliers = 0;
            for (k, ax) in self.orient.chart.iter_mut().enumerate() {
                fuse_axis(ax, nu[k], r2, od.dim, od);
            }
            self.orient.sync();
            self.orient.recenter(od);
        } else {
            self.outliers += 1;
            if self.outliers >= max_outliers {
                *self = Self::start(o, rm, t);
            }
        }
    }
}

/// The rope-frame filter's log-likelihood of the rotation innovation `nu` (rope frame), capped
/// at `gate` as [`Twin::observe`] caps its own. Its predictive covariance: the twist's `p_twist`,
/// the measurement's `r2`, and the rope angles' covariance `p_angles` (of `θx, θy`) through the
/// rope frame `R = R_x(θx) R_y(θy)`: `R(θ + δ) ≈ R exp([J δ]×)` with `J = [Rᵀ x̂, ŷ]`.
pub(in crate::vsdc) fn rope_log_likelihood(
    nu: &Vector3<f64>,
    p_twist: &Matrix3<f64>,
    p_angles: &nalgebra::Matrix2<f64>,
    rope: &Matrix3<f64>,
    r2: f64,
    gate: f64,
) -> f64 {
    let j = nalgebra::Matrix3x2::from_columns(&[rope.transpose() * Vector3::x(), Vector3::y()]);
    let s = p_twist + j * p_angles * j.transpose() + Matrix3::identity() * r2;
    let det = s.determinant();
    match s.try_inverse() {
        Some(inv) if det > 0.0 => -0.5 * ((nu.transpose() * inv * nu)[0].min(gate) + ln(det)),
        _ => f64::NEG_INFINITY,
    }
}
