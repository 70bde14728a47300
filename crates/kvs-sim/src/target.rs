//! Moving targets with exact ground truth: pose, velocity and acceleration of the grasp frame at
//! any time.
//!
//! The paper's task is [`Pendulum`]: a workpiece on a hanging conveyor swinging as a damped
//! pendulum in the y–z plane in front of the robot, slowly turning about its hanging axis. The
//! grasp frame is fixed in the workpiece frame, so every point of the workpiece moves as one rigid
//! body about the pivot.

use kvs_core::nalgebra::Vector3;
use kvs_core::spatial::axis_angle;
use kvs_core::Transform;

use crate::SimError;

pub use crate::target_paths::{HandHeld, Tabulated, TargetState, HANDHELD_COMPONENTS};

/// The damped pendulum of the paper's hanging conveyor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PendulumConfig {
    /// Pivot in the base frame (m).
    pub pivot: Vector3<f64>,
    /// Rope length, pivot to the workpiece-frame origin (m), > 0.
    pub length: f64,
    /// Initial swing angle about the base x axis (rad); positive swings towards +y.
    pub theta0: f64,
    /// Initial swing rate (rad/s).
    pub theta_dot0: f64,
    /// Damping ratio ζ of the swing (`θ̈ = −(g/L) sin θ − 2 ζ ω_n θ̇`), ≥ 0.
    pub damping_ratio: f64,
    /// Gravitational acceleration (m/s²), > 0.
    pub gravity: f64,
    /// Rate of the slow rotation of the workpiece about its hanging axis (rad/s).
    pub spin_rate: f64,
    /// Grasp frame in the workpiece frame. The workpiece frame hangs at the rope end with z up
    /// along the rope and x along the base x axis at rest.
    pub grasp: Transform,
    /// From this time on (s), the swing is stopped at its next turning point (where θ̇ changes
    /// sign) and stays there: a workpiece that is caught and held. `None`: swings on.
    pub stop_after: Option<f64>,
    /// A change of the swing's motion at a set time, whatever its phase (see [`MotionChange`]).
    pub change: Option<MotionChange>,
}

/// A change of a swing's motion at time `at`, at whatever phase the swing is in, over `duration`
/// (a hand's catch or push takes a moment): the velocity stays continuous and the acceleration
/// bounded, so a rigid arm could follow the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotionChange {
    /// Caught: the rate falls linearly to zero over `duration` (s), then the workpiece is held
    /// where it came to rest.
    Stop {
        /// Start of the catch (s).
        at: f64,
        /// How long the catch takes (s), > 0.
        duration: f64,
    },
    /// Pushed: a constant extra angular acceleration `delta_rate / duration` on top of the
    /// swing's own over `duration` (s): the rate ends `delta_rate` (rad/s) above the free swing's.
    Push {
        /// Start of the push (s).
        at: f64,
        /// Change of the swing rate (rad/s).
        delta_rate: f64,
        /// How long the push takes (s), > 0.
        duration: f64,
    },
    /// Held at `theta0` until `at` (s), then let go (from rest).
    Release {
        /// When it is let go (s).
        at: f64,
    },
}

impl MotionChange {
    /// When the change starts (s).
    pub fn at(&self) -> f64 {
        match *self {
            MotionChange::Stop { at, .. }
            | MotionChange::Push { at, .. }
            | MotionChange::Release { at } => at,
        }
    }

    fn is_valid(&self) -> bool {
        let d = match *self {
            MotionChange::Stop { duration, .. } => duration,
            MotionChange::Push {
                duration,
                delta_rate,
                ..
            } => {
                if !delta_rate.is_finite() {
                    return false;
                }
                duration
            }
            MotionChange::Release { .. } => 1.0,
        };
        self.at().is_finite() && self.at() >= 0.0 && d.is_finite() && d > 0.0
    }
}

impl Default for PendulumConfig {
    /// The paper-like task: pivot 1.2 m in front of the robot and 2.3 m up, 1.0 m rope, 0.3 rad
    /// initial swing, ζ = 0.01, spin 0.05 rad/s; grasp point 0.1 m below the rope end, approach
    /// axis (grasp z) pointing at the robot (−x).
    fn default() -> Self {
        Self {
            pivot: Vector3::new(1.2, 0.0, 2.3),
            length: 1.0,
            theta0: 0.3,
            theta_dot0: 0.0,
            damping_ratio: 0.01,
            gravity: 9.80665,
            spin_rate: 0.05,
            grasp: Transform {
                rot: kvs_core::spatial::rpy_to_matrix([0.0, -core::f64::consts::FRAC_PI_2, 0.0]),
                trans: Vector3::new(0.0, 0.0, -0.1),
            },
            stop_after: None,
            change: None,
        }
    }
}

/// A damped-pendulum target (integrated exactly enough: RK4 at ≤ 1 ms on the nonlinear swing, error ~1e-14 rad).
#[derive(Clone, Debug)]
pub struct Pendulum {
    cfg: PendulumConfig,
    t: f64,
    theta: f64,
    theta_dot: f64,
    /// Stopped at a turning point ([`PendulumConfig::stop_after`]).
    stopped: bool,
    /// When it stopped (s; infinite while swinging): the spin stops with the swing.
    stop_time: f64,
    /// The change's extra angular acceleration while it acts (rad/s²), fixed at its start.
    change_accel: f64,
}

const PENDULUM_STEP: f64 = 1e-3;

impl Pendulum {
    /// A pendulum at its initial condition at t = 0.
    pub fn new(cfg: PendulumConfig) -> Result<Self, SimError> {
        let finite = cfg.pivot.iter().all(|x| x.is_finite())
            && [
                cfg.length,
                cfg.theta0,
                cfg.theta_dot0,
                cfg.damping_ratio,
                cfg.gravity,
                cfg.spin_rate,
            ]
            .iter()
            .all(|x| x.is_finite())
            && cfg.grasp.is_finite()
            && cfg.stop_after.is_none_or(f64::is_finite)
            && cfg.change.is_none_or(|c| c.is_valid());
        if !finite {
            return Err(SimError::NonFinite {
                what: "pendulum config",
            });
        }
        if cfg.length <= 0.0 || cfg.gravity <= 0.0 || cfg.damping_ratio < 0.0 {
            return Err(SimError::Config {
                field: "pendulum",
                reason: "length and gravity must be > 0, damping_ratio >= 0",
                index: None,
            });
        }
        let mut p = Self {
            cfg,
            t: 0.0,
            theta: cfg.theta0,
            theta_dot: cfg.theta_dot0,
            stopped: false,
            stop_time: f64::INFINITY,
            change_accel: 0.0,
        };
        p.restart();
        Ok(p)
    }

    fn restart(&mut self) {
        self.t = 0.0;
        self.theta = self.cfg.theta0;
        self.theta_dot = self.cfg.theta_dot0;
        self.stopped = false;
        self.stop_time = f64::INFINITY;
        self.change_accel = 0.0;
        if matches!(self.cfg.change, Some(MotionChange::Release { at }) if at > 0.0) {
            // Held until let go.
            self.theta_dot = 0.0;
            self.stopped = true;
        }
    }

    /// The change's window `[at, at + duration)` (s), for a stop or a push.
    fn change_window(&self) -> Option<(f64, f64)> {
        match self.cfg.change? {
            MotionChange::Stop { at, duration } | MotionChange::Push { at, duration, .. } => {
                Some((at, at + duration))
            }
            MotionChange::Release { .. } => None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &PendulumConfig {
        &self.cfg
    }

    /// Natural frequency of small swings `√(g/L)` (rad/s).
    pub fn natural_frequency(&self) -> f64 {
        (self.cfg.gravity / self.cfg.length).sqrt()
    }

    fn accel(&self, theta: f64, theta_dot: f64) -> f64 {
        if self.stopped {
            return 0.0;
        }
        let wn = self.natural_frequency();
        let free = -wn * wn * theta.sin() - 2.0 * self.cfg.damping_ratio * wn * theta_dot;
        match (self.cfg.change, self.change_window()) {
            // A catch: the hand sets the deceleration (the rate falls linearly to zero).
            (Some(MotionChange::Stop { .. }), Some((a, b))) if self.t >= a && self.t < b => {
                self.change_accel
            }
            // A push: the hand's force on top of the swing's own dynamics.
            (_, Some((a, b))) if self.t >= a && self.t < b => free + self.change_accel,
            _ => free,
        }
    }

    /// Starts or ends the configured change when the integration reaches its times. Steps are
    /// cut at these times (see `advance_to`), so the change acts over exactly its window.
    fn apply_change(&mut self) {
        let Some(c) = self.cfg.change else { return };
        let eps = 1e-12;
        match c {
            MotionChange::Release { at } => {
                if self.stopped && self.stop_time.is_infinite() && self.t + eps >= at {
                    self.stopped = false;
                }
            }
            MotionChange::Stop { at, duration } | MotionChange::Push { at, duration, .. } => {
                if (self.t - at).abs() < eps {
                    self.change_accel = match c {
                        MotionChange::Push { delta_rate, .. } => delta_rate / duration,
                        _ => -self.theta_dot / duration,
                    };
                }
                if matches!(c, MotionChange::Stop { .. })
                    && (self.t - (at + duration)).abs() < eps
                    && !self.stopped
                {
                    self.stopped = true;
                    self.stop_time = self.t;
                    self.theta_dot = 0.0;
                }
            }
        }
    }

    /// The next time after `self.t` at which the change starts or ends (s; infinite if none).
    fn next_change_time(&self) -> f64 {
        let ts: [f64; 2] = match self.cfg.change {
            Some(MotionChange::Release { at }) => [at, f64::INFINITY],
            Some(MotionChange::Stop { at, duration } | MotionChange::Push { at, duration, .. }) => {
                [at, at + duration]
            }
            None => [f64::INFINITY; 2],
        };
        ts.into_iter()
            .filter(|&x| x > self.t + 1e-12)
            .fold(f64::INFINITY, f64::min)
    }

    fn advance_to(&mut self, t: f64) {
        if t < self.t {
            self.restart();
        }
        self.apply_change();
        while self.t < t {
            let next = self.next_change_time();
            if self.stopped {
                if next <= t {
                    // Held until the change (a release) and on from there.
                    self.t = next;
                    self.apply_change();
                    continue;
                }
                self.t = t;
                break;
            }
            let h = (t - self.t).min(PENDULUM_STEP).min(next - self.t);
            let (x, v) = (self.theta, self.theta_dot);
            let (k1x, k1v) = (v, self.accel(x, v));
            let (k2x, k2v) = (
                v + 0.5 * h * k1v,
                self.accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v),
            );
            let (k3x, k3v) = (
                v + 0.5 * h * k2v,
                self.accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v),
            );
            let (k4x, k4v) = (v + h * k3v, self.accel(x + h * k3x, v + h * k3v));
            self.theta = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            self.theta_dot = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            self.t += h;
            if (self.t - next).abs() < 1e-9 {
                self.t = next;
            }
            self.apply_change();
            if self
                .cfg
                .stop_after
                .is_some_and(|ts| self.t >= ts && v * self.theta_dot <= 0.0)
            {
                // At the turning point (θ̇ crossed zero within this step): held there.
                self.stopped = true;
                self.stop_time = self.t;
                self.theta_dot = 0.0;
            }
        }
    }

    /// Swing angle and rate at `t` (rad, rad/s).
    pub fn swing(&mut self, t: f64) -> (f64, f64) {
        self.advance_to(t);
        (self.theta, self.theta_dot)
    }

    /// When its motion changed — the stop of [`PendulumConfig::stop_after`], or the end of a
    /// [`MotionChange`] (a catch's or push's end, a release) — if it has by the last queried time.
    pub fn event_time(&self) -> Option<f64> {
        match self.cfg.change {
            Some(MotionChange::Stop { at, duration } | MotionChange::Push { at, duration, .. }) => {
                (self.t >= at + duration).then_some(at + duration)
            }
            Some(MotionChange::Release { at }) => (self.t >= at).then_some(at),
            None => self.stop_time.is_finite().then_some(self.stop_time),
        }
    }

    /// [`Pendulum::event_time`] with the change's start.
    fn change_window_seen(&self) -> Option<(f64, f64)> {
        let start = match (self.cfg.change, self.cfg.stop_after) {
            (Some(c), _) => c.at(),
            (None, Some(a)) => a,
            (None, None) => return None,
        };
        self.event_time().map(|end| (start, end))
    }

    /// Ground truth at time `t` (s). Queries are cheapest when time increases.
    pub fn state(&mut self, t: f64) -> TargetState {
        self.advance_to(t);
        let c = &self.cfg;
        let (th, thd) = (self.theta, self.theta_dot);
        let thdd = self.accel(th, thd);
        let x = Vector3::x();
        let rx = axis_angle(&x, th);
        let rz = axis_angle(&Vector3::z(), c.spin_rate * t.min(self.stop_time));
        // The spin stops with a stop (not while held before a release).
        let spin_rate = if t >= self.stop_time {
            0.0
        } else {
            c.spin_rate
        };
        let r = rx * rz;
        // Grasp point relative to the pivot, base axes.
        let r_local = Vector3::new(0.0, 0.0, -c.length) + c.grasp.trans;
        let rel = r * r_local;
        let spin_axis = rx * Vector3::z();
        let w = x * thd + spin_axis * spin_rate;
        let alpha = x * thdd + (x * thd).cross(&(spin_axis * spin_rate));
        TargetState {
            pose: Transform {
                rot: r * c.grasp.rot,
                trans: c.pivot + rel,
            },
            lin_vel: w.cross(&rel),
            ang_vel: w,
            lin_acc: alpha.cross(&rel) + w.cross(&w.cross(&rel)),
            ang_acc: alpha,
        }
    }
}

/// Any target the scenarios use.
#[derive(Clone, Debug)]
pub enum Target {
    /// Not moving.
    Static(Transform),
    /// Constant velocity from `start` (a straight conveyor), orientation fixed.
    Conveyor {
        /// Pose at t = 0.
        start: Transform,
        /// Velocity (m/s), base frame.
        velocity: Vector3<f64>,
    },
    /// The swinging workpiece.
    Pendulum(Pendulum),
    /// Recorded samples.
    Tabulated(Tabulated),
    /// Moved by hand (a smooth random path).
    HandHeld(HandHeld),
}

impl Target {
    /// When the target's motion changed (a pendulum stopped), if it has by the last queried
    /// time: what a judge measures recovery from.
    pub fn event_time(&self) -> Option<f64> {
        self.change_window().map(|(_, end)| end)
    }

    /// When the target's motion changed, from the change's start to its end (s), if it has by
    /// the last queried time: a pendulum's stop ([`PendulumConfig::stop_after`] to the turning
    /// point where it stopped) or [`MotionChange`].
    pub fn change_window(&self) -> Option<(f64, f64)> {
        match self {
            Target::Pendulum(p) => p.change_window_seen(),
            _ => None,
        }
    }

    /// Where a user would say the workpiece is found (base frame, m): a pendulum's grasp
    /// frame hanging at rest below its pivot (the middle of every swing), a conveyor's or a
    /// recording's start, a static or hand-held target's pose at t = 0. What a search looks at
    /// before the target has been seen ([`kvs_core::controller::SearchConfig::watch_point`]).
    pub fn rest_point(&self) -> Vector3<f64> {
        match self {
            Self::Pendulum(p) => {
                let c = p.config();
                c.pivot - Vector3::new(0.0, 0.0, c.length) + c.grasp.trans
            }
            _ => self.clone().state(0.0).pose.trans,
        }
    }

    /// The paper's swinging workpiece with [`PendulumConfig::default`].
    pub fn swinging() -> Self {
        match Pendulum::new(PendulumConfig::default()) {
            Ok(p) => Self::Pendulum(p),
            Err(_) => unreachable!("the default pendulum is valid"),
        }
    }

    /// Ground truth at `t` (s).
    pub fn state(&mut self, t: f64) -> TargetState {
        match self {
            Self::Static(p) => TargetState::at_rest(*p),
            Self::Conveyor { start, velocity } => TargetState {
                pose: Transform {
                    rot: start.rot,
                    trans: start.trans + *velocity * t,
                },
                lin_vel: *velocity,
                ..TargetState::at_rest(*start)
            },
            Self::Pendulum(p) => p.state(t),
            Self::Tabulated(tab) => tab.state(t),
            Self::HandHeld(h) => h.state(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_log(r: &kvs_core::nalgebra::Matrix3<f64>) -> Vector3<f64> {
        kvs_core::nalgebra::Rotation3::from_matrix_unchecked(*r).scaled_axis()
    }

    /// Velocities and accelerations against central differences of the poses.
    fn check_derivatives(target: &mut Target, ts: &[f64], tol: f64) {
        let h = 1e-5;
        for &t in ts {
            let s = target.state(t);
            let (a, b) = (target.state(t - h), target.state(t + h));
            let v_fd = (b.pose.trans - a.pose.trans) / (2.0 * h);
            let a_fd = (b.lin_vel - a.lin_vel) / (2.0 * h);
            let w_fd = rot_log(&(b.pose.rot * a.pose.rot.transpose())) / (2.0 * h);
            let al_fd = (b.ang_vel - a.ang_vel) / (2.0 * h);
            assert!(
                (v_fd - s.lin_vel).norm() < tol,
                "v at {t}: {v_fd} vs {}",
                s.lin_vel
            );
            assert!((a_fd - s.lin_acc).norm() < tol, "a at {t}");
            assert!((w_fd - s.ang_vel).norm() < tol, "w at {t}");
            assert!((al_fd - s.ang_acc).norm() < tol, "alpha at {t}");
        }
    }

    #[test]
    fn pendulum_derivatives_match_finite_differences() {
        let mut t = Target::swinging();
        check_derivatives(&mut t, &[0.1, 0.77, 2.5, 6.0], 1e-5);
    }

    /// A catch, a push and a release at whatever phase: before the change the swing is the free
    /// one; a catch ends at rest and stays; a push ends `delta_rate` above the free swing (to the
    /// window's second order); a release holds, then swings from rest; the velocity is continuous
    /// through every change and the derivatives are those of the pose.
    #[test]
    fn motion_changes_at_any_phase() {
        let base = PendulumConfig::default();
        let mut free = Pendulum::new(base).unwrap();
        let (at, d) = (2.2, 0.2);
        let mut stop = Pendulum::new(PendulumConfig {
            change: Some(MotionChange::Stop { at, duration: d }),
            ..base
        })
        .unwrap();
        assert_eq!(stop.swing(2.0), free.swing(2.0));
        let (_, rate_at) = free.swing(at);
        assert!(
            rate_at.abs() > 0.3,
            "mid-swing, not a turning point: {rate_at}"
        );
        let (th_end, rate_end) = stop.swing(at + d);
        assert_eq!(rate_end, 0.0);
        assert_eq!(stop.event_time(), Some(at + d));
        assert_eq!(stop.swing(6.0), (th_end, 0.0));
        // Continuous rate through the catch: just inside its end it is nearly zero already.
        let (_, r) = stop.swing(at + d - 1e-3);
        assert!(r.abs() <= rate_at.abs() * 1e-3 / d + 1e-9, "{r}");

        let delta = 0.4;
        let mut push = Pendulum::new(PendulumConfig {
            change: Some(MotionChange::Push {
                at,
                delta_rate: delta,
                duration: d,
            }),
            ..base
        })
        .unwrap();
        let (_, r_push) = push.swing(at + d);
        let (_, r_free) = free.swing(at + d);
        let wn2 = free.natural_frequency().powi(2);
        // The push moves the angle too (by about delta·d/2), which the restoring term feels.
        assert!(
            (r_push - r_free - delta).abs() < wn2 * delta * d * d,
            "{}",
            r_push - r_free
        );
        assert!(push.event_time().is_some());

        let mut rel = Pendulum::new(PendulumConfig {
            change: Some(MotionChange::Release { at }),
            theta_dot0: 0.7,
            ..base
        })
        .unwrap();
        assert_eq!(rel.swing(1.0), (base.theta0, 0.0));
        assert_eq!(rel.event_time(), None);
        let (th, r) = rel.swing(at + 0.3);
        assert!(
            th < base.theta0 && r < 0.0,
            "swinging back from rest: {th} {r}"
        );
        assert_eq!(rel.event_time(), Some(at));

        for c in [
            MotionChange::Stop { at, duration: d },
            MotionChange::Push {
                at,
                delta_rate: delta,
                duration: d,
            },
            MotionChange::Release { at },
        ] {
            let mut t = Target::Pendulum(
                Pendulum::new(PendulumConfig {
                    change: Some(c),
                    ..base
                })
                .unwrap(),
            );
            check_derivatives(
                &mut t,
                &[1.0, at + 0.05, at + 0.15, at + d + 0.3, 6.0],
                1e-4,
            );
        }
        for bad in [
            MotionChange::Stop { at, duration: 0.0 },
            MotionChange::Push {
                at: f64::NAN,
                delta_rate: 1.0,
                duration: d,
            },
            MotionChange::Release { at: -1.0 },
        ] {
            assert!(Pendulum::new(PendulumConfig {
                change: Some(bad),
                ..base
            })
            .is_err());
        }
    }

    #[test]
    fn small_swing_matches_the_linear_closed_form() {
        let cfg = PendulumConfig {
            theta0: 1e-3,
            damping_ratio: 0.05,
            ..PendulumConfig::default()
        };
        let mut p = Pendulum::new(cfg).unwrap();
        let wn = p.natural_frequency();
        let z = cfg.damping_ratio;
        let wd = wn * (1.0 - z * z).sqrt();
        for k in 1..50 {
            let t = k as f64 * 0.1;
            let (th, _) = p.swing(t);
            let exact =
                cfg.theta0 * (-z * wn * t).exp() * ((wd * t).cos() + z * wn / wd * (wd * t).sin());
            // Nonlinearity at 1 mrad: relative θ²/16 ~ 6e-8 of the amplitude.
            assert!((th - exact).abs() < 1e-9, "t {t}: {th} vs {exact}");
        }
        // Querying backwards restarts and gives the same answer.
        let fwd = p.swing(2.0);
        let _ = p.swing(4.0);
        assert_eq!(p.swing(2.0), fwd);
    }

    #[test]
    fn tabulated_interpolates_and_differentiates() {
        let mut samples = Vec::new();
        for k in 0..=40 {
            let t = k as f64 * 0.05;
            let rot = axis_angle(&Vector3::new(0.3, 0.2, 0.9).normalize(), 0.4 * t);
            samples.push((
                t,
                Transform {
                    rot,
                    trans: Vector3::new(t.sin(), 0.5 * t * t, 1.0),
                },
            ));
        }
        let tab = Tabulated::new(&samples).unwrap();
        let s = tab.state(0.05);
        assert!((s.pose.trans - samples[1].1.trans).norm() < 1e-12);
        // Constant rotation rate is reproduced exactly.
        let s = tab.state(0.73);
        let w = Vector3::new(0.3, 0.2, 0.9).normalize() * 0.4;
        assert!((s.ang_vel - w).norm() < 1e-9);
        assert!((s.pose.trans.x - 0.73f64.sin()).abs() < 1e-4);
        let mut t = Target::Tabulated(tab);
        check_derivatives(&mut t, &[0.33, 1.01], 2e-3);
        assert!(Tabulated::new(&samples[..1]).is_err());
        let mut bad = samples.clone();
        bad[3].0 = bad[2].0;
        assert!(matches!(
            Tabulated::new(&bad),
            Err(SimError::Config { index: Some(3), .. })
        ));
        bad = samples.clone();
        bad[5].1.trans.x = f64::NAN;
        assert!(Tabulated::new(&bad).is_err());
    }

    #[test]
    fn hand_held_path_is_smooth_bounded_and_differentiates() {
        let centre = Transform::from_translation(Vector3::new(0.4, 0.2, 0.0));
        let amp = Vector3::new(0.1, 0.08, 0.0);
        let h = HandHeld::random(centre, amp, 0.5, 0.15, 7).unwrap();
        let mut t = Target::HandHeld(h.clone());
        check_derivatives(&mut t, &[0.0, 0.4, 3.3, 9.1], 1e-5);
        let s0 = h.state(0.0);
        assert!((s0.pose.trans - centre.trans).norm() < 1e-12);
        for k in 0..2000 {
            let s = h.state(k as f64 * 0.01);
            for axis in 0..3 {
                let d = (s.pose.trans - centre.trans)[axis].abs();
                // x(t) = Σ A (sin(ωt+φ) − sin φ): at most twice the amplitude sum.
                assert!(d <= 2.0 * amp[axis] + 1e-12);
                assert!(s.lin_vel[axis].abs() <= 0.15 + 1e-12);
            }
        }
        assert_eq!(h, HandHeld::random(centre, amp, 0.5, 0.15, 7).unwrap());
        assert_ne!(h, HandHeld::random(centre, amp, 0.5, 0.15, 8).unwrap());
        assert!(HandHeld::random(centre, amp, 0.0, 0.15, 7).is_err());
        assert!(HandHeld::random(centre, -amp, 0.5, 0.15, 7).is_err());
    }

    #[test]
    fn conveyor_and_static() {
        let start = Transform::from_translation(Vector3::new(1.0, -0.5, 0.8));
        let mut c = Target::Conveyor {
            start,
            velocity: Vector3::new(0.0, 0.2, 0.0),
        };
        let s = c.state(2.0);
        assert!((s.pose.trans - Vector3::new(1.0, -0.1, 0.8)).norm() < 1e-12);
        check_derivatives(&mut c, &[0.5], 1e-6);
        let mut st = Target::Static(start);
        assert_eq!(st.state(3.0).lin_vel, Vector3::zeros());
    }
}
