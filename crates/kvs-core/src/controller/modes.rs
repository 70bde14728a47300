//! The mode machine: the controller's modes, which law ran, the transitions, and the hold law
//! that replaces the KVS law outside Approach and Track.

use nalgebra::SVector;

use super::config::{LimitConfig, ModeConfig};
use crate::model::Model;

/// The controller's mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// Not engaged (or waiting for a valid estimate): holding.
    #[default]
    Idle,
    /// The law runs; the tool is far from the target.
    Approach,
    /// The law runs; the tool is on the target.
    Track,
    /// Vision lost: stopped and holding until the target is seen again.
    Hold,
    /// Stale or invalid joint data: stopped, latched until re-engaged.
    SafeStop,
}

impl Mode {
    /// Lower-case name, for logs.
    pub fn name(&self) -> &'static str {
        match self {
            Mode::Idle => "idle",
            Mode::Approach => "approach",
            Mode::Track => "track",
            Mode::Hold => "hold",
            Mode::SafeStop => "safe_stop",
        }
    }
}

/// Which law produced `q̇_d` this tick (`#[non_exhaustive]`: laws are added, as the pose law
/// was).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum ActiveLaw {
    /// The hold law (Idle, Hold, SafeStop with fresh data).
    #[default]
    Hold,
    /// Gravity only (SafeStop on stale data).
    Gravity,
    /// The generic law (3).
    Jacobian,
    /// The tailored law (9).
    Tailored,
    /// The pose law for any arm.
    Pose,
    /// The constrained-optimal law (J1..J3 from a QP plan, J4..J6 tailored).
    Optimal,
    /// The search (Idle or Hold while engaged without an estimate): the camera turned toward
    /// the watch point ([`super::SearchConfig`]).
    Search,
}

/// The next mode, given whether the user engaged, whether the estimate is valid, and the
/// tool-to-target distance (m). `None`: stay. SafeStop is left only by
/// [`super::Controller::engage`]; a hold is entered with a hold point ([`hold_point`]).
pub(super) fn transition(
    mode: Mode,
    engaged: bool,
    valid: bool,
    dist: f64,
    m: &ModeConfig,
) -> Option<Mode> {
    match mode {
        Mode::SafeStop => None,
        Mode::Idle | Mode::Hold => (engaged && valid).then_some(Mode::Approach),
        Mode::Approach | Mode::Track => {
            if !engaged {
                Some(Mode::Idle)
            } else if !valid {
                Some(Mode::Hold)
            } else if mode == Mode::Approach && dist < m.track_enter {
                Some(Mode::Track)
            } else if mode == Mode::Track && dist > m.track_exit {
                Some(Mode::Approach)
            } else {
                None
            }
        }
    }
}

/// Whether entering `next` from the running modes starts a hold (a hold point is placed).
pub(super) fn starts_hold(next: Mode) -> bool {
    matches!(next, Mode::Idle | Mode::Hold | Mode::SafeStop)
}

/// The hold point: `stop_time · q̇` ahead of the arm, so it decelerates instead of reversing,
/// kept `position_margin` inside the joint limits.
pub(super) fn hold_point<const N: usize>(
    model: &Model<N>,
    m: &ModeConfig,
    l: &LimitConfig,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) -> SVector<f64, N> {
    let mut q_hold = q + qd * m.stop_time;
    for i in 0..N {
        let lim = model.joint(i).limits;
        let margin = l.position_margin;
        if lim.lower.is_finite() && lim.upper.is_finite() && lim.upper - lim.lower > 2.0 * margin {
            q_hold[i] = q_hold[i].clamp(lim.lower + margin, lim.upper - margin);
        }
    }
    q_hold
}

/// A hold entered from the running laws, `since` seconds ago: the velocity references of the
/// entry `from` blended into the hold law's `hold` with a smoothstep over `2 · stop_time` — the
/// time a uniform deceleration from the entry's velocity takes to reach the hold point, which is
/// placed `stop_time · q̇` ahead ([`hold_point`]). Switching at once asked the joints to halve
/// their velocity within the DSC's time constant: the commanded torque stepped by up to 1.6 τ̄
/// in one tick when the target was lost mid-chase (the `random` family's releases).
pub(super) fn hold_blend<const N: usize>(
    m: &ModeConfig,
    since: f64,
    from: &SVector<f64, N>,
    hold: &SVector<f64, N>,
) -> SVector<f64, N> {
    engage_blend(2.0 * m.stop_time, since, hold, from)
}

/// The law's command blended in from the hold law over `ramp` seconds after engagement (or
/// re-acquisition) with a smoothstep, so the velocity reference does not step.
pub(super) fn engage_blend<const N: usize>(
    ramp: f64,
    since_engaged: f64,
    law: &SVector<f64, N>,
    hold: &SVector<f64, N>,
) -> SVector<f64, N> {
    if ramp > 0.0 && since_engaged < ramp {
        let x = (since_engaged / ramp).clamp(0.0, 1.0);
        let b = x * x * (3.0 - 2.0 * x);
        law * b + hold * (1.0 - b)
    } else {
        *law
    }
}
