//! What the estimator hands out: the current estimate, the predicted position's uncertainty
//! over a horizon, and the predicted trajectory the optimal law plans against.

use nalgebra::Vector3;

use super::super::axis::AxisKind;
use super::super::estimate::{Estimate, TargetSample};
use super::super::pendulum::{rope_frame, rope_orientation_var, PendDyn};
use super::TargetEstimator;
use crate::math::sqrt;
use crate::so3::rotation_exp;

impl TargetEstimator {
    /// The estimate at the current time.
    pub fn estimate(&self) -> Estimate {
        let s = &self.now;
        let mut e = Estimate {
            t: s.t,
            status: self.status,
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            rotation: s.orient.r,
            angular_velocity: s.orient.w,
            position_var: Vector3::zeros(),
            velocity_var: Vector3::zeros(),
            orientation_var: Vector3::new(
                s.orient.p[(0, 0)],
                s.orient.p[(1, 1)],
                s.orient.p[(2, 2)],
            ),
            angular_velocity_var: Vector3::new(
                s.orient.p[(3, 3)],
                s.orient.p[(4, 4)],
                s.orient.p[(5, 5)],
            ),
            staleness: self.st.anchor.map_or(f64::INFINITY, |a| s.t - a.t),
            oscillator: [[0.0; 2]; 3],
            innovation: self.innovation,
            event: self.event,
            counters: self.counters,
            hypotheses: self.st.bank.alive() as u32,
        };
        if self.rope_mode() {
            let (rr, wr) = rope_frame(&s.pend.x);
            e.rotation = rr * s.orient.r;
            e.angular_velocity = wr + rr * s.orient.w;
            let (ov, wv) = rope_orientation_var(&s.pend, &s.orient.p, &rr);
            e.orientation_var = ov;
            e.angular_velocity_var = wv;
            s.twin.blend_into(&mut e);
        }
        if self.pdyn.is_some() {
            let x = &s.pend.x;
            let [p, v, a] = PendDyn::kinematics(&PendDyn::as_held(x, self.held()));
            e.position = p;
            e.velocity = v;
            e.acceleration = a;
            let hx = PendDyn::h(x);
            let pp = hx * s.pend.p * hx.transpose();
            let hv = PendDyn::h_velocity(x);
            let pv = hv * s.pend.p * hv.transpose();
            let w = sqrt(x[8].max(0.0));
            for k in 0..3 {
                e.position_var[k] = pp[(k, k)];
                e.velocity_var[k] = pv[(k, k)];
                e.oscillator[k] = [w, if w > 0.0 { x[9] / (2.0 * w) } else { 0.0 }];
            }
        }
        for k in 0..3 {
            if self.pdyn.is_some() {
                break;
            }
            let ax = &s.axes[k];
            e.position[k] = ax.x[0];
            e.velocity[k] = ax.x[1];
            e.acceleration[k] = self.dynm.accel(&ax.x);
            e.position_var[k] = ax.p[(0, 0)];
            e.velocity_var[k] = ax.p[(1, 1)];
            if self.dynm.kind == AxisKind::Oscillator {
                let w = sqrt(ax.x[3].max(0.0));
                e.oscillator[k] = [w, if w > 0.0 { ax.x[4] / (2.0 * w) } else { 0.0 }];
            }
        }
        e
    }

    /// The standard deviation of the target's position predicted `horizon` s from now, per
    /// base axis (m; infinite before the first measurement): the current covariance
    /// propagated through the motion model with its process noise, so the uncertainty of the
    /// model's parameters (a pendulum's frequency and rope, an oscillator's frequency) counts
    /// as much as it will over that time. How far a plan over that horizon can trust the
    /// prediction ([`crate::optimal::OptimalConfig::settle_std`]).
    pub fn predicted_position_std(&self, horizon: f64) -> Vector3<f64> {
        if self.st.anchor.is_none() || !(horizon.is_finite() && horizon >= 0.0) {
            return Vector3::repeat(f64::INFINITY);
        }
        match &self.pdyn {
            Some(pd) => {
                let mut pend = self.now.pend;
                pd.predict_with(&mut pend, horizon, self.cfg.max_substep, self.held());
                let hx = PendDyn::h(&pend.x);
                let pp = hx * pend.p * hx.transpose();
                Vector3::from_fn(|k, _| sqrt(pp[(k, k)].max(0.0)))
            }
            None => Vector3::from_fn(|k, _| {
                let mut ax = self.now.axes[k];
                self.dynm.predict(&mut ax, horizon, self.cfg.max_substep);
                sqrt(ax.p[(0, 0)].max(0.0))
            }),
        }
    }

    /// Whether the track explains its recent frames: the last `maneuver_window` position
    /// innovations since its (re)start (an outlier counts as the gate) sum to at most the χ²
    /// quantile of `3 × maneuver_window` degrees of freedom at 95 %. False until the window has
    /// filled since the restart: a young track, or one whose target is still changing its
    /// motion (a catch under way), fails it. The pendulum model only (the χ² test needs
    /// consistent innovations; `tests/vsdc_consistency.rs`): the other models, and a
    /// `maneuver_window` of 0, always pass. What the optimal law waits for before it plans
    /// on a restarted track ([`crate::optimal::OptimalConfig::settle_measurements`]).
    pub fn innovations_consistent(&self) -> bool {
        let w = self.cfg.maneuver_window as usize;
        if self.pdyn.is_none() || w == 0 {
            return true;
        }
        self.st.nis_len == w && self.st.nis[..w].iter().sum::<f64>() <= self.consistency_threshold
    }

    /// Fills `out[i]` with the predicted target at `now + i·dt` (mean only; the blind reckoning
    /// over the next vision period the optimal law plans against). `out[0]` is the current
    /// estimate. Does nothing before the first measurement.
    pub fn predict_trajectory(&self, dt: f64, out: &mut [TargetSample]) {
        if self.st.anchor.is_none() || !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let mut x = [self.now.axes[0].x, self.now.axes[1].x, self.now.axes[2].x];
        let held = self.held();
        let mut xp = PendDyn::as_held(&self.now.pend.x, held);
        let mut orient = self.now.orient;
        let mut twin = self.now.twin;
        let step = rotation_exp(&(orient.w * dt));
        for (i, o) in out.iter_mut().enumerate() {
            if i > 0 {
                match &self.pdyn {
                    Some(pd) => xp = pd.advance(&xp, dt, self.cfg.max_substep, held),
                    None => {
                        for xk in x.iter_mut() {
                            *xk = self.dynm.advance_mean(xk, dt, self.cfg.max_substep);
                        }
                    }
                }
                match &self.odyn {
                    Some(od) => {
                        for ax in orient.chart.iter_mut() {
                            ax.x = od.advance_mean(&ax.x, dt, self.cfg.max_substep);
                        }
                        orient.sync();
                    }
                    None => orient.r = step * orient.r,
                }
                if let (Some(td), true) = (&self.tdyn, twin.in_use()) {
                    twin.advance_mean(td, dt, self.cfg.max_substep);
                }
            }
            let (r, w) = match self.rope_mode() {
                true => {
                    let (rr, wr) = rope_frame(&xp);
                    twin.blend(&(rr * orient.r), &(wr + rr * orient.w))
                }
                false => (orient.r, orient.w),
            };
            let [position, velocity, acceleration] = if self.pdyn.is_some() {
                PendDyn::kinematics(&xp)
            } else {
                [
                    Vector3::new(x[0][0], x[1][0], x[2][0]),
                    Vector3::new(x[0][1], x[1][1], x[2][1]),
                    Vector3::new(
                        self.dynm.accel(&x[0]),
                        self.dynm.accel(&x[1]),
                        self.dynm.accel(&x[2]),
                    ),
                ]
            };
            *o = TargetSample {
                t: self.now.t + i as f64 * dt,
                position,
                velocity,
                acceleration,
                rotation: r,
                angular_velocity: w,
            };
        }
    }
}
