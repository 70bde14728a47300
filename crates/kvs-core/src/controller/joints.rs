//! The joint sample's checks: usable or not (finite, fresh, plausible), a stale tick ridden
//! through or safe-stopped, a good sample accepted.

use super::{Controller, Fault, Input, JointCheck, Mode, Output};
use crate::vsdc::Event;

impl<const N: usize> Controller<N> {
    /// Whether the joint sample is usable, its age, and the tick's interval.
    pub(super) fn check_joints(&mut self, inp: &Input<N>) -> JointCheck {
        let finite = inp.t.is_finite()
            && inp.joint_stamp.is_finite()
            && inp.q.iter().all(|x| x.is_finite())
            && inp.qd.iter().all(|x| x.is_finite());
        let age = inp.t - inp.joint_stamp;
        let timeout = self.cfg.modes.joint_timeout;
        let fault = if !finite {
            Some(Fault::NonFiniteJoints)
        } else if !(inp.t > self.last_t && inp.joint_stamp >= self.last_stamp) {
            Some(Fault::TimeBackwards)
        } else if !(-timeout..=timeout).contains(&age) {
            Some(Fault::StaleJoints)
        } else if !self.plausible(inp) {
            Some(Fault::ImplausibleJoints)
        } else {
            None
        };
        let dt = if self.last_t.is_finite() && inp.t.is_finite() {
            (inp.t - self.last_t).clamp(0.5 * self.cfg.dt, 2.0 * self.cfg.dt)
        } else {
            self.cfg.dt
        };
        if inp.t.is_finite() && inp.t > self.last_t {
            self.last_t = inp.t;
        }
        JointCheck {
            fresh: fault.is_none(),
            fault,
            age: if finite { age } else { f64::INFINITY },
            dt,
        }
    }

    /// Whether a finite joint sample is physically plausible: within the position limits (plus
    /// a tolerance), below a multiple of the velocity limits, and not further from the last good
    /// sample than that speed allows. A sample that is not is a sensor fault, not a motion to
    /// pursue.
    fn plausible(&self, inp: &Input<N>) -> bool {
        let m = &self.cfg.modes;
        let since = inp.joint_stamp - self.last_stamp;
        (0..N).all(|i| {
            let l = self.model.joint(i).limits;
            let tol = m.joint_position_tolerance;
            let below = l.lower.is_finite() && inp.q[i] < l.lower - tol;
            let above = l.upper.is_finite() && inp.q[i] > l.upper + tol;
            let v = self.velocity_limits[i] * m.joint_velocity_tolerance;
            let bounded = v.is_finite() && v > 0.0;
            let too_fast = bounded && inp.qd[i].abs() > v;
            let jumped = self.started
                && bounded
                && since.is_finite()
                && (inp.q[i] - self.good_q[i]).abs() > v * since + tol;
            let (within, slow, no_jump) = (!(below || above), !too_fast, !jumped);
            within && slow && no_jump
        })
    }

    /// Whether a stale joint sample is ridden through: the data is only late (not non-finite,
    /// backwards or implausible), the controller is running, and the last good sample is at
    /// most `modes.stale_tolerance` old (a host stall, not a lost driver).
    pub(super) fn rides_through(&self, inp: &Input<N>, joints: &JointCheck) -> bool {
        joints.fault == Some(Fault::StaleJoints)
            && self.mode != Mode::SafeStop
            && self.last_good_t.is_finite()
            && inp.t - self.last_good_t <= self.cfg.modes.stale_tolerance
    }

    /// A stale tick ridden through: the last good tick's command again (what a drive holds
    /// through a late sample anyway), nothing stepped, the mode kept; the telemetry says so
    /// (`fault` StaleJoints, counted in `faults.stale_ridden`). A measurement is kept for the
    /// next good tick.
    pub(super) fn ride_through(
        &mut self,
        inp: &Input<N>,
        joints: &JointCheck,
        out: &mut Output<N>,
    ) {
        self.faults.stale_ridden += 1;
        let mut event = Event::None;
        if !inp.vision.is_empty() {
            self.defer(&inp.vision);
            event = Event::Deferred;
        }
        *out = self.last_out;
        let tel = &mut out.telemetry;
        tel.ticks = self.ticks;
        tel.fault = Some(Fault::StaleJoints);
        tel.faults = self.faults;
        tel.joint_age = joints.age;
        tel.vision_event = event;
        tel.vision_superseded = self.vision_superseded;
        tel.bad_joint_ticks = self.bad_joint_ticks;
    }

    /// A tick whose joint data is bad: SafeStop (latched), the safe-stop command, the estimate
    /// advanced without the sample, and this tick's measurement kept for the next good tick.
    pub(super) fn stale_tick(&mut self, inp: &Input<N>, joints: &JointCheck, out: &mut Output<N>) {
        self.bad_joint_ticks += 1;
        if let Some(f) = joints.fault {
            self.faults.count(f);
        }
        if self.mode != Mode::SafeStop {
            self.enter_hold(Mode::SafeStop);
        }
        let mut event = Event::None;
        if !inp.vision.is_empty() {
            self.defer(&inp.vision);
            event = Event::Deferred;
        }
        let est = self.vsdc.predict(inp.t);
        self.write_safe_stop(&est, joints.age, event, out);
        out.telemetry.fault = joints.fault;
    }

    pub(super) fn accept_joints(&mut self, inp: &Input<N>) {
        self.last_stamp = inp.joint_stamp;
        self.good_q = inp.q;
        self.good_qd = inp.qd;
        if !self.started {
            self.started = true;
            self.dsc.anchor(&inp.q, &inp.qd);
            self.q_hold = inp.q;
            if self.cfg.modes.auto_engage {
                self.engaged = true;
            }
        }
    }
}
