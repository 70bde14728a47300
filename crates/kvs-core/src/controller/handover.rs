//! Bumpless estimate jumps: when the estimator restarts while the law runs, its new
//! estimate can be centimetres and tens of cm/s away from the one the law was following (a
//! target that stopped, a burst of outliers). Fed straight to the law, that jump steps the
//! velocity command and, through DSC and RDC, the torque. Instead the law follows the new
//! estimate plus the difference at the restart, faded out with a smoothstep over
//! [`super::ModeConfig::handover`] seconds — the reference stays continuous in pose and
//! velocity, and the fade's own rate is in the velocity feedforward. Each fused measurement's
//! correction is faded the same way over [`super::ModeConfig::fusion_fade`]: a 30 Hz filter
//! corrects its velocity in steps, which through the velocity feedforward and DSC would step
//! the acceleration reference.

use nalgebra::Vector3;

use super::ModeConfig;
use crate::kvs::TargetMotion;
use crate::so3::{rotation_exp, rotation_log};
use crate::vsdc::TargetSample;
use crate::vsdc::{Estimate, Event};

/// The difference being faded out: what the controller adds to the estimate the laws follow
/// (and the optimal law's predicted targets) while a restart's or a fused measurement's jump
/// fades.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Handover {
    /// When the fade started (s).
    start: f64,
    /// Old − new at the start: position (m), velocity (m/s), acceleration (m/s²).
    dp: Vector3<f64>,
    dv: Vector3<f64>,
    da: Vector3<f64>,
    /// `log(R_old R_newᵀ)` (rad, base axes) and the angular velocity difference (rad/s).
    phi: Vector3<f64>,
    dw: Vector3<f64>,
    /// How long the fade lasts (s).
    duration: f64,
    /// The fade's own rate is added to the velocity feedforward.
    with_rate: bool,
    /// A fade is running.
    active: bool,
}

impl Handover {
    /// Starts a fade over `duration` s at `t` from `old` (what the law followed last tick,
    /// advanced to `t`) to `new`; `with_rate`: the fade's rate is part of the velocity
    /// feedforward (for a restart's large jump; a fused measurement's few millimetres of noise
    /// would put `1.5 Δp / duration` of noise into it).
    pub(super) fn start(
        &mut self,
        t: f64,
        duration: f64,
        with_rate: bool,
        old: &TargetMotion,
        new: &TargetMotion,
    ) {
        let phi = rotation_log(&(old.pose.rot * new.pose.rot.transpose()));
        *self = Self {
            start: t,
            dp: old.pose.trans - new.pose.trans,
            dv: old.velocity - new.velocity,
            da: old.acceleration - new.acceleration,
            phi,
            dw: old.angular_velocity - new.angular_velocity,
            duration,
            with_rate,
            active: duration > 0.0
                && phi
                    .iter()
                    .chain(old.pose.trans.iter())
                    .all(|x| x.is_finite()),
        };
    }

    /// Stops any fade.
    pub(super) fn clear(&mut self) {
        self.active = false;
    }

    /// The remaining weight `w = 1 − smoothstep` and its rate at `t`; `None` outside the fade.
    fn weight(&self, t: f64) -> Option<(f64, f64)> {
        let duration = self.duration;
        let x = (t - self.start) / duration;
        if !(self.active && x < 1.0 && duration > 0.0) {
            return None;
        }
        let x = x.max(0.0);
        let w = 1.0 - x * x * (3.0 - 2.0 * x);
        let w_rate = if self.with_rate {
            -6.0 * x * (1.0 - x) / duration
        } else {
            0.0
        };
        Some((w, w_rate))
    }

    /// `m` with what remains of the difference at `t`.
    pub(super) fn apply(&mut self, t: f64, m: &TargetMotion) -> TargetMotion {
        let Some((w, w_rate)) = self.weight(t) else {
            self.active = false;
            return *m;
        };
        let mut out = *m;
        out.pose.trans += self.dp * w;
        out.velocity += self.dv * w + self.dp * w_rate;
        out.acceleration += self.da * w;
        out.pose.rot = rotation_exp(&(self.phi * w)) * m.pose.rot;
        out.angular_velocity += self.dw * w + self.phi * w_rate;
        out
    }

    /// A predicted target sample (at its own time) with what will remain of the difference
    /// then: the optimal law plans against the same continuous target the other laws follow.
    pub fn apply_sample(&self, s: &mut TargetSample) {
        let Some((w, w_rate)) = self.weight(s.t) else {
            return;
        };
        s.position += self.dp * w;
        s.velocity += self.dv * w + self.dp * w_rate;
        s.acceleration += self.da * w;
        s.rotation = rotation_exp(&(self.phi * w)) * s.rotation;
        s.angular_velocity += self.dw * w + self.phi * w_rate;
    }
}

/// `m` advanced by `dt` at its velocity and acceleration (the pose only; the orientation at
/// its angular velocity).
pub(super) fn advance(m: &TargetMotion, dt: f64) -> TargetMotion {
    let mut out = *m;
    out.pose.trans += m.velocity * dt + m.acceleration * (0.5 * dt * dt);
    out.velocity += m.acceleration * dt;
    out.pose.rot = rotation_exp(&(m.angular_velocity * dt)) * m.pose.rot;
    out
}

/// The target the laws follow: the estimate, with its jumps faded while a law runs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Follower {
    /// The running fade.
    pub(super) fade: Handover,
    /// The target followed last tick (before the lead), and when.
    last: Option<(f64, TargetMotion)>,
}

impl Follower {
    /// Forgets the fade and the last target.
    pub(super) fn clear(&mut self) {
        self.fade.clear();
        self.last = None;
    }

    /// The target to follow at `t` from this tick's estimate; `running`: a law runs (Approach
    /// or Track). A restart's jump fades over `modes.handover`, a fused measurement's over
    /// `modes.fusion_fade`.
    pub(super) fn follow(
        &mut self,
        t: f64,
        est: &Estimate,
        running: bool,
        modes: &ModeConfig,
    ) -> TargetMotion {
        let raw = TargetMotion {
            pose: est.pose(),
            velocity: est.velocity,
            angular_velocity: est.angular_velocity,
            acceleration: est.acceleration,
        };
        if !(running && est.is_valid()) {
            self.clear();
            return raw;
        }
        let duration = match est.event {
            Event::Initialized => modes.handover,
            Event::Fused => modes.fusion_fade,
            _ => 0.0,
        };
        if duration > 0.0 {
            // Only from a target followed moments ago (not across a hold).
            if let Some((t0, old)) = self.last.filter(|(t0, _)| t - t0 <= 0.05) {
                let restart = est.event == Event::Initialized;
                let old = advance(&old, t - t0);
                self.fade.start(t, duration, restart, &old, &raw);
            }
        }
        let followed = self.fade.apply(t, &raw);
        self.last = Some((t, followed));
        followed
    }
}
