//! One tick's input and output, and the telemetry the output carries.

use nalgebra::{SVector, Vector3};

use super::modes::{ActiveLaw, Mode};
use crate::kvs::LawReport;
use crate::rdc::Clipping;
use crate::vsdc::{CameraObservation, Estimate, Event, Status};

type V<const N: usize> = SVector<f64, N>;

/// One tick's input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Input<const N: usize> {
    /// Controller time now (s), monotonic.
    pub t: f64,
    /// Measured joint positions (rad, link side).
    pub q: V<N>,
    /// Measured joint velocities (rad/s).
    pub qd: V<N>,
    /// Time the joint sample was taken (s, same clock); `t` for a driver-clocked loop.
    pub joint_stamp: f64,
    /// The vision measurements that arrived since the last tick (several cameras, or a burst
    /// after a late delivery), fused in the order given.
    pub vision: Vision,
}

/// Most vision measurements one tick carries ([`Vision`]).
pub const MAX_VISION: usize = 4;

/// The vision measurements of one tick: a fixed-capacity list (no allocation), empty by
/// default. `Vision::from(Some(obs))` or `Vision::from(obs)` for one camera.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vision {
    items: [Option<CameraObservation>; MAX_VISION],
    len: usize,
}

impl Vision {
    /// No measurement.
    pub const NONE: Self = Self {
        items: [None; MAX_VISION],
        len: 0,
    };

    /// Adds a measurement; when [`MAX_VISION`] are held already, the oldest is dropped and
    /// returned.
    pub fn push(&mut self, obs: CameraObservation) -> Option<CameraObservation> {
        let mut dropped = None;
        if self.len == MAX_VISION {
            dropped = self.items[0];
            self.items.copy_within(1.., 0);
            self.len -= 1;
        }
        self.items[self.len] = Some(obs);
        self.len += 1;
        dropped
    }

    /// The measurements, in the order given.
    pub fn iter(&self) -> impl Iterator<Item = &CameraObservation> {
        self.items[..self.len].iter().flatten()
    }

    /// The measurements, to change in place.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut CameraObservation> {
        self.items[..self.len].iter_mut().flatten()
    }

    /// How many.
    pub fn len(&self) -> usize {
        self.len
    }

    /// None at all.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl From<Option<CameraObservation>> for Vision {
    fn from(o: Option<CameraObservation>) -> Self {
        let mut v = Self::NONE;
        if let Some(o) = o {
            v.push(o);
        }
        v
    }
}

impl From<CameraObservation> for Vision {
    fn from(o: CameraObservation) -> Self {
        Some(o).into()
    }
}

/// Why the controller safe-stopped this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The joint sample is older than `modes.joint_timeout` (or from the future).
    StaleJoints,
    /// A joint value or a time is NaN or infinite.
    NonFiniteJoints,
    /// The controller time or the joint stamp went back.
    TimeBackwards,
    /// A joint beyond its position limit by more than `modes.joint_position_tolerance`, faster
    /// than `modes.joint_velocity_tolerance` × its velocity limit, or jumped further than that
    /// speed allows since the last good sample.
    ImplausibleJoints,
    /// The computed torque was NaN or infinite (what is sent is the safe-stop torque).
    NonFiniteTorque,
}

/// Faults counted by kind since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// [`Fault::StaleJoints`].
    pub stale_joints: u64,
    /// [`Fault::NonFiniteJoints`].
    pub non_finite_joints: u64,
    /// [`Fault::TimeBackwards`].
    pub time_backwards: u64,
    /// [`Fault::ImplausibleJoints`].
    pub implausible_joints: u64,
    /// [`Fault::NonFiniteTorque`].
    pub non_finite_torque: u64,
    /// Stale ticks ridden through within `modes.stale_tolerance` (not faults: not latched).
    pub stale_ridden: u64,
}

impl FaultCounts {
    pub(super) fn count(&mut self, f: Fault) {
        let c = match f {
            Fault::StaleJoints => &mut self.stale_joints,
            Fault::NonFiniteJoints => &mut self.non_finite_joints,
            Fault::TimeBackwards => &mut self.time_backwards,
            Fault::ImplausibleJoints => &mut self.implausible_joints,
            Fault::NonFiniteTorque => &mut self.non_finite_torque,
        };
        *c += 1;
    }
}

/// Per-tick telemetry.
///
/// `#[non_exhaustive]`: the `qp` feature adds the optimal law's fields, so it is built only
/// here (read its fields, or start from `Telemetry::default()`); code that compiles without
/// the feature compiles with it (`scripts/test.sh` runs this example both ways):
///
/// ```
/// use kvs_core::controller::{ActiveLaw, Telemetry};
/// fn law_name<const N: usize>(t: &Telemetry<N>) -> &'static str {
///     match t.law {
///         ActiveLaw::Tailored => "tailored",
///         _ => "another",
///     }
/// }
/// let t = Telemetry::<6>::default();
/// assert_eq!((t.ticks, law_name(&t)), (0, "another"));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Telemetry<const N: usize> {
    /// Mode after this tick.
    pub mode: Mode,
    /// Law that produced `q̇_d`.
    pub law: ActiveLaw,
    /// Engaged by the user (or auto-engage).
    pub engaged: bool,
    /// Estimated target − tool position, base frame (m) (zero without an estimate).
    pub position_error: Vector3<f64>,
    /// Estimated orientation error angle (rad).
    pub orientation_error: f64,
    /// The law's own report (errors it regulates, Jacobian damping, wrist flags).
    pub kvs: LawReport,
    /// The raw KVS output before limits (rad/s).
    pub qd_kvs: V<N>,
    /// The factor `q̇_d` was scaled by for the velocity limits (1: not scaled).
    pub velocity_scale: f64,
    /// The factor the tick's change of `q̇_d` was scaled by to keep the references' torque
    /// within [`super::LimitConfig::reference_torque_fraction`] (1: not scaled).
    pub reference_scale: f64,
    /// Bit i set: joint i's reference was slowed by its position limit.
    pub position_limited: u32,
    /// Torque clipping and margins.
    pub clipping: Clipping<N>,
    /// Estimator status.
    pub estimator: Status,
    /// Time since the last fused capture (s).
    pub staleness: f64,
    /// What happened to this tick's vision measurement.
    pub vision_event: Event,
    /// Age of the joint sample (s).
    pub joint_age: f64,
    /// Ticks whose joint data was rejected (stale, non-finite, backwards, implausible), since
    /// construction.
    pub bad_joint_ticks: u64,
    /// The fault that safe-stopped the controller this tick (`None`: no fault this tick; a
    /// latched SafeStop from an earlier fault reports `None`).
    pub fault: Option<Fault>,
    /// Faults by kind since construction.
    pub faults: FaultCounts,
    /// Ticks since construction.
    pub ticks: u64,
    /// Vision measurements that arrived on ticks with bad joint data and were dropped, while
    /// waiting for good joint data, for newer ones (since construction). The measurements of
    /// such a tick are kept for the next good tick ([`Event::Deferred`]), up to [`MAX_VISION`].
    pub vision_superseded: u64,
    /// The optimal law's plan this tick.
    #[cfg(feature = "qp")]
    pub plan: crate::optimal::PlanState,
    /// Fused measurements that made no request: the predicted target's wrist point out of the
    /// arm's reach (inverse kinematics) or at a singular `J_p`.
    #[cfg(feature = "qp")]
    pub plans_skipped: u64,
    /// Plans requested and plans applied so far.
    #[cfg(feature = "qp")]
    pub plans: [u64; 2],
    /// The optimal law's plan gate: the largest axis of the target position's standard
    /// deviation predicted one horizon ahead, at the last fused measurement (m; infinite
    /// before one, 0 without the gate), against [`crate::optimal::OptimalConfig::settle_std`].
    #[cfg(feature = "qp")]
    pub plan_gate_std: f64,
    /// How far the running plan leaves the field of view at its checkpoints (the view rows'
    /// slack, [`crate::optimal::ViewConfig`]; normalised image units, 0: in view or no rows).
    #[cfg(feature = "qp")]
    pub plan_view_excess: f64,
    /// How far the running plan leaves the approach cone at its checkpoints (the cone rows'
    /// slack, [`crate::optimal::ApproachConfig`]; m, 0: inside or no rows).
    #[cfg(feature = "qp")]
    pub plan_approach_excess: f64,
}

impl<const N: usize> Default for Telemetry<N> {
    fn default() -> Self {
        Self {
            mode: Mode::Idle,
            law: ActiveLaw::Hold,
            engaged: false,
            position_error: Vector3::zeros(),
            orientation_error: 0.0,
            kvs: LawReport::default(),
            qd_kvs: V::zeros(),
            velocity_scale: 1.0,
            reference_scale: 1.0,
            position_limited: 0,
            clipping: Clipping::default(),
            estimator: Status::Uninitialized,
            staleness: f64::INFINITY,
            vision_event: Event::None,
            joint_age: 0.0,
            bad_joint_ticks: 0,
            fault: None,
            faults: FaultCounts::default(),
            ticks: 0,
            vision_superseded: 0,
            #[cfg(feature = "qp")]
            plan: crate::optimal::PlanState::None,
            #[cfg(feature = "qp")]
            plans: [0; 2],
            #[cfg(feature = "qp")]
            plans_skipped: 0,
            #[cfg(feature = "qp")]
            plan_gate_std: f64::INFINITY,
            #[cfg(feature = "qp")]
            plan_view_excess: 0.0,
            #[cfg(feature = "qp")]
            plan_approach_excess: 0.0,
        }
    }
}

/// One tick's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output<const N: usize> {
    /// Torque command (N·m, link side), within the limits.
    pub tau: V<N>,
    /// Position reference `q_d` (rad).
    pub q_d: V<N>,
    /// Velocity reference `q̇_d` (rad/s).
    pub qd_d: V<N>,
    /// Acceleration reference `q̈_d` (rad/s²).
    pub qdd_d: V<N>,
    /// The target estimate at `t` (`None` only before the first tick).
    pub estimate: Option<Estimate>,
    /// Telemetry.
    pub telemetry: Telemetry<N>,
}

impl<const N: usize> Default for Output<N> {
    fn default() -> Self {
        Self {
            tau: V::zeros(),
            q_d: V::zeros(),
            qd_d: V::zeros(),
            qdd_d: V::zeros(),
            estimate: None,
            telemetry: Telemetry::default(),
        }
    }
}
