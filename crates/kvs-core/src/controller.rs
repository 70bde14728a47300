//! The 1 kHz cascade: VSDC → KVS → DSC → RDC, one [`Controller::update`] per tick.
//!
//! ```text
//! Input {t, q, q̇, joint stamp, vision?} ─► joint-data check ─► VSDC (predict / fuse at capture)
//!   ─► mode machine ─► KVS law (3) or (9), or the hold law ─► velocity and position limits
//!   ─► DSC (q_d, q̇_d, q̈_d) ─► RDC (RNEA + robust/PID) ─► torque limits ─► Output {τ, refs, telemetry}
//! ```
//!
//! Modes ([`Mode`]): **Idle** (holding where it was, until [`Controller::engage`] or
//! `auto_engage`), **Approach** (the law runs, error above `track_enter`), **Track** (error below
//! it; back to Approach above `track_exit`), **Hold** (the estimate is not valid — vision lost
//! for longer than the estimator's `restart_after` — the arm stops and holds, and resumes when
//! the target is seen again), **SafeStop** (the joint data was stale, non-finite or went back in
//! time: latched until [`Controller::engage`] is called again, because resuming motion by itself
//! after a fault is what a cell's safety case forbids). While the estimate only coasts, the law
//! runs on the prediction.
//!
//! In Idle, Hold and SafeStop the KVS law is replaced by `q̇_d = k_hold (q_hold − q)`, with the
//! hold point placed `stop_time · q̇` ahead of the arm when the mode is entered, so the arm
//! decelerates instead of reversing; DSC and RDC run as always. In SafeStop on stale data there is
//! no feedback to use: the torque is the gravity torque at the last good joint state, clipped to
//! `safe_torque_fraction` of the limits.
//!
//! Joint coordinates and torques are link side (the model's), in rad and N·m.
//! Nothing here allocates; the controller is `Clone` and about 40 kB for 6 joints.

use nalgebra::{SVector, Vector3};

use crate::data::Data;
use crate::dsc::{Dsc, DscConfig};
use crate::dynamics::gravity;
use crate::kinematics::{forward_kinematics, frame_pose};
use crate::kvs::{
    jacobian_law, tailored_law_with_arm_rates, CameraGeometry, JacobianConfig, KvsGains, LawError,
    LawReport, TailoredConfig, TailoredGeometry, TargetMotion,
};
use crate::model::{FrameId, Model};
use crate::rdc::{clip_torque, Clipping, Rdc, RdcConfig};
use crate::spatial::Transform;
use crate::vsdc::{
    CameraMount, CameraObservation, Estimate, Event, Status, Vsdc, VsdcConfig, VsdcError,
};
use crate::wrist::WristError;

type V<const N: usize> = SVector<f64, N>;

/// The KVS law.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(tag = "kind", rename_all = "snake_case"))]
pub enum Law {
    /// The generic Jacobian law (3) (any N; eye-in-hand camera).
    Jacobian(JacobianConfig),
    /// The tailored 6-DOF law (9) (spherical wrist).
    Tailored(TailoredConfig),
    /// The constrained-optimal law (10)–(13) for J1..J3 with the tailored law's wrist
    /// (feature `qp`; the QP is solved outside the tick, see [`crate::optimal`]). Work in
    /// progress: it plans and tracks on a rigid plant, but its bang-bang plans excite the
    /// flexible plant and it is not tuned yet.
    #[cfg(feature = "qp")]
    Optimal {
        /// The tailored law: J4..J6, and J1..J3 whenever no plan is usable.
        tailored: TailoredConfig,
        /// The planner and the feedback (13).
        optimal: crate::optimal::OptimalConfig,
    },
}

impl Law {
    /// The tailored-law settings this law runs (the tailored and the optimal law), and the name
    /// it reports.
    fn tailored_part(&self) -> Option<(&TailoredConfig, ActiveLaw)> {
        match self {
            Law::Tailored(t) => Some((t, ActiveLaw::Tailored)),
            #[cfg(feature = "qp")]
            Law::Optimal { tailored, .. } => Some((tailored, ActiveLaw::Optimal)),
            Law::Jacobian(_) => None,
        }
    }
}

/// Joint velocity and position limit handling of `q̇_d`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct LimitConfig {
    /// `q̇_d` is scaled (as a whole, keeping its direction) so no joint exceeds this fraction of
    /// its velocity limit; in (0, 1].
    pub velocity_fraction: f64,
    /// Distance inside each position limit where the reference must stop (rad), ≥ 0.
    pub position_margin: f64,
    /// Velocity-damper rate (1/s), > 0: `q̇_d,i ≤ k (q_max − margin − q_i)`, and the same below,
    /// so a joint slows down before its limit and never crosses it.
    pub position_gain: f64,
}

impl Default for LimitConfig {
    /// 90 % of the velocity limits; stop 2° inside the position limits at a 5 1/s damper.
    fn default() -> Self {
        Self {
            velocity_fraction: 0.9,
            position_margin: 2f64.to_radians(),
            position_gain: 5.0,
        }
    }
}

/// Mode-machine settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct ModeConfig {
    /// Engage as soon as the target estimate is valid (otherwise wait for
    /// [`Controller::engage`]).
    pub auto_engage: bool,
    /// Approach → Track below this tool-to-target distance (m).
    pub track_enter: f64,
    /// Track → Approach above this distance (m), ≥ `track_enter`.
    pub track_exit: f64,
    /// Rate of the hold law (1/s), > 0.
    pub hold_gain: f64,
    /// The hold point is placed `stop_time · q̇` ahead when a hold starts (s), ≥ 0.
    pub stop_time: f64,
    /// A joint sample older than this (`t − stamp`) means the data is stale: SafeStop (s), > 0.
    pub joint_timeout: f64,
    /// Torque fraction of the limits in SafeStop, in (0, 1].
    pub safe_torque_fraction: f64,
    /// On engagement the law's output is blended in from the hold law over this time with a
    /// smoothstep (s), ≥ 0, so the velocity reference does not step.
    pub engage_ramp: f64,
}

impl Default for ModeConfig {
    /// Auto-engage; track below 5 mm, approach again above 15 mm; hold at 5 1/s with 0.1 s of
    /// look-ahead; joint data stale after 5 ms; half torque in SafeStop; a 0.8 s engagement
    /// ramp (the estimate's velocity is still settling then; a shorter ramp clips J1 briefly).
    fn default() -> Self {
        Self {
            auto_engage: true,
            track_enter: 5e-3,
            track_exit: 15e-3,
            hold_gain: 5.0,
            stop_time: 0.1,
            joint_timeout: 5e-3,
            safe_torque_fraction: 0.5,
            engage_ramp: 0.8,
        }
    }
}

/// Everything the controller is configured with (N-independent: per-joint limits come from the
/// model, and the RDC gains are accelerations, the same for every joint).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct ControllerConfig {
    /// Nominal control period (s), > 0: DSC integrates with the measured tick interval, clamped
    /// to [dt/2, 2 dt].
    pub dt: f64,
    /// KVS law.
    pub law: Law,
    /// KVS gains.
    pub gains: KvsGains,
    /// DSC.
    pub dsc: DscConfig,
    /// RDC.
    pub rdc: RdcConfig,
    /// Limit handling.
    pub limits: LimitConfig,
    /// Modes.
    pub modes: ModeConfig,
    /// The target estimator.
    pub vsdc: VsdcConfig,
    /// The laws' velocity feedforward is led by this much (s), ≥ 0 ([`TargetMotion::ahead`]);
    /// about the DSC time constant plus the actuation delay cancels their lag.
    pub lead: f64,
}

impl Default for ControllerConfig {
    /// 1 kHz, the tailored law with the boundary-layer gains of [`KvsGains::default`], VSDC with
    /// the hanging-pendulum position model ([`crate::vsdc::MotionModel::HANGING`]) and the
    /// swinging-rotation model, and the defaults of every other part.
    fn default() -> Self {
        Self {
            dt: 1e-3,
            law: Law::Tailored(TailoredConfig::default()),
            gains: KvsGains::default(),
            dsc: DscConfig::default(),
            rdc: RdcConfig::default(),
            limits: LimitConfig::default(),
            modes: ModeConfig::default(),
            vsdc: VsdcConfig {
                model: crate::vsdc::MotionModel::HANGING,
                ..VsdcConfig::default()
            },
            lead: 0.016,
        }
    }
}

/// Why a controller cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControllerError {
    /// A configuration field is out of range.
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
    /// The estimator's configuration is invalid.
    Vsdc(VsdcError),
    /// The tailored law needs a 6-DOF arm with a spherical wrist.
    Wrist(WristError),
}

impl core::fmt::Display for ControllerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config { field, reason } => write!(f, "controller config: {field}: {reason}"),
            Self::Vsdc(e) => write!(f, "controller config: vsdc: {e}"),
            Self::Wrist(e) => write!(f, "tailored law: {e}"),
        }
    }
}

impl core::error::Error for ControllerError {}

impl From<LawError> for ControllerError {
    fn from(e: LawError) -> Self {
        Self::Config {
            field: e.field,
            reason: e.reason,
        }
    }
}

fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), ControllerError> {
    if ok {
        Ok(())
    } else {
        Err(ControllerError::Config { field, reason })
    }
}

impl ControllerConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), ControllerError> {
        check(
            self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.1,
            "dt",
            "must be in (0, 0.1] s",
        )?;
        match &self.law {
            Law::Jacobian(j) => {
                let d = &j.damping;
                check(
                    [d.epsilon, d.lambda_max, d.rank_tol]
                        .iter()
                        .all(|x| x.is_finite() && *x >= 0.0),
                    "law.damping",
                    "epsilon, lambda_max and rank_tol must be finite and >= 0",
                )?;
            }
            Law::Tailored(t) => t.validate()?,
            #[cfg(feature = "qp")]
            Law::Optimal { tailored, optimal } => {
                tailored.validate()?;
                optimal.validate().map_err(|e| match e {
                    crate::qp::QpError::Config { field, reason } => {
                        ControllerError::Config { field, reason }
                    }
                    _ => ControllerError::Config {
                        field: "law.optimal",
                        reason: "invalid",
                    },
                })?;
            }
        }
        self.gains.validate()?;
        self.dsc.validate()?;
        self.rdc.validate()?;
        let l = &self.limits;
        check(
            l.velocity_fraction > 0.0 && l.velocity_fraction <= 1.0,
            "limits.velocity_fraction",
            "must be in (0, 1]",
        )?;
        check(
            l.position_margin.is_finite() && l.position_margin >= 0.0,
            "limits.position_margin",
            "must be finite and >= 0 (rad)",
        )?;
        check(
            l.position_gain.is_finite() && l.position_gain > 0.0,
            "limits.position_gain",
            "must be finite and > 0 (1/s)",
        )?;
        let m = &self.modes;
        check(
            m.track_enter.is_finite() && m.track_enter > 0.0,
            "modes.track_enter",
            "must be finite and > 0 (m)",
        )?;
        check(
            m.track_exit.is_finite() && m.track_exit >= m.track_enter,
            "modes.track_exit",
            "must be finite and >= track_enter (m)",
        )?;
        check(
            m.hold_gain.is_finite() && m.hold_gain > 0.0,
            "modes.hold_gain",
            "must be finite and > 0 (1/s)",
        )?;
        check(
            m.stop_time.is_finite() && m.stop_time >= 0.0,
            "modes.stop_time",
            "must be finite and >= 0 (s)",
        )?;
        check(
            m.joint_timeout.is_finite() && m.joint_timeout > 0.0,
            "modes.joint_timeout",
            "must be finite and > 0 (s)",
        )?;
        check(
            m.safe_torque_fraction > 0.0 && m.safe_torque_fraction <= 1.0,
            "modes.safe_torque_fraction",
            "must be in (0, 1]",
        )?;
        check(
            m.engage_ramp.is_finite() && m.engage_ramp >= 0.0,
            "modes.engage_ramp",
            "must be finite and >= 0 (s)",
        )?;
        check(
            self.lead.is_finite() && (0.0..=0.2).contains(&self.lead),
            "lead",
            "must be in [0, 0.2] s",
        )?;
        self.vsdc.validate().map_err(ControllerError::Vsdc)
    }
}

#[cfg(feature = "std")]
mod toml_config {
    use super::{ControllerConfig, ControllerError};
    use std::string::{String, ToString};

    /// Why a TOML configuration was not loaded.
    #[derive(Clone, Debug, PartialEq)]
    pub enum ConfigError {
        /// Not valid TOML, or a key or type that the schema does not have (the message says
        /// which and where).
        Parse(String),
        /// Parsed, but a value is out of range.
        Invalid(ControllerError),
    }

    impl core::fmt::Display for ConfigError {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            match self {
                Self::Parse(m) => write!(f, "controller TOML: {m}"),
                Self::Invalid(e) => write!(f, "{e}"),
            }
        }
    }

    impl std::error::Error for ConfigError {}

    impl ControllerConfig {
        /// Parses a TOML document (every key optional; missing keys take the defaults; unknown
        /// keys are errors) and validates it.
        pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
            let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
            cfg.validate().map_err(ConfigError::Invalid)?;
            Ok(cfg)
        }

        /// The configuration as a TOML document (every key written).
        pub fn to_toml(&self) -> String {
            // Serialising plain structs of numbers, bools and tagged enums cannot fail.
            toml::to_string(self).unwrap_or_default()
        }
    }
}
#[cfg(feature = "std")]
pub use toml_config::ConfigError;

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

/// Which law produced `q̇_d` this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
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
    /// The constrained-optimal law (J1..J3 from a QP plan, J4..J6 tailored).
    Optimal,
}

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
    /// A vision measurement that arrived since the last tick.
    pub vision: Option<CameraObservation>,
}

/// Per-tick telemetry.
#[derive(Clone, Copy, Debug, PartialEq)]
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
    /// Ticks whose joint data was rejected (stale, non-finite, backwards), since construction.
    pub bad_joint_ticks: u64,
    /// Ticks since construction.
    pub ticks: u64,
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
            position_limited: 0,
            clipping: Clipping::default(),
            estimator: Status::Uninitialized,
            staleness: f64::INFINITY,
            vision_event: Event::None,
            joint_age: 0.0,
            bad_joint_ticks: 0,
            ticks: 0,
            #[cfg(feature = "qp")]
            plan: crate::optimal::PlanState::None,
            #[cfg(feature = "qp")]
            plans: [0; 2],
            #[cfg(feature = "qp")]
            plans_skipped: 0,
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
    /// The target estimate at `t`.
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

/// The cascade controller. Build once; call [`Controller::update`] every tick.
#[derive(Clone, Debug)]
pub struct Controller<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    cfg: ControllerConfig,
    mount: CameraMount,
    vsdc: Vsdc<N>,
    tailored: Option<TailoredGeometry>,
    dsc: Dsc<N>,
    rdc: Rdc<N>,
    torque_limits: [f64; N],
    velocity_limits: [f64; N],
    mode: Mode,
    engaged: bool,
    started: bool,
    q_hold: V<N>,
    last_t: f64,
    last_stamp: f64,
    good_q: V<N>,
    good_qd: V<N>,
    bad_joint_ticks: u64,
    ticks: u64,
    engaged_at: f64,
    /// The references' acceleration without feedback, this tick.
    qdd_ff: V<N>,
    #[cfg(feature = "qp")]
    opt: Option<OptState<N>>,
}

/// The optimal law's state (feature `qp`).
#[cfg(feature = "qp")]
#[derive(Clone, Debug)]
struct OptState<const N: usize> {
    cfg: crate::optimal::OptimalConfig,
    request: Option<crate::optimal::PlanRequest>,
    active: Option<crate::optimal::PlanReply>,
    next: Option<crate::optimal::PlanReply>,
    next_id: u64,
    samples: [crate::vsdc::TargetSample; 2 * crate::optimal::MAX_HORIZON + 1],
    data3: Data<3>,
    data_n: Data<N>,
    requested: u64,
    applied: u64,
    /// A plan has run since the law last took over.
    started: bool,
    /// Measurements fused since the estimator last (re)started.
    fused_in_track: u32,
    /// Request failures: the target's wrist point out of reach (IK), or a singular `J_p`.
    ik_failures: u64,
}

impl<const N: usize> Controller<N> {
    /// Builds the controller for `model` with the camera at `mount`.
    pub fn new(
        model: &Model<N>,
        mount: CameraMount,
        cfg: &ControllerConfig,
    ) -> Result<Self, ControllerError> {
        cfg.validate()?;
        check(N <= 32, "model", "at most 32 joints")?;
        let tailored = match cfg.law {
            Law::Tailored(_) => Some(TailoredGeometry::new(model).map_err(ControllerError::Wrist)?),
            // A 6-DOF arm plans J1..J3 and needs the spherical wrist; a planar 2-DOF arm plans
            // both joints and falls back to the generic law on the position features.
            #[cfg(feature = "qp")]
            Law::Optimal { .. } => match crate::optimal::planned_joints(N) {
                Some(3) => Some(TailoredGeometry::new(model).map_err(ControllerError::Wrist)?),
                Some(_) => {
                    check(
                        matches!(mount, CameraMount::EyeInHand { .. }),
                        "law",
                        "the optimal law on a planar arm needs an eye-in-hand sensor",
                    )?;
                    None
                }
                None => {
                    return Err(ControllerError::Config {
                        field: "law",
                        reason: "the optimal law needs a 6-DOF arm with a spherical wrist or a \
                                 planar 2-DOF arm",
                    })
                }
            },
            Law::Jacobian(_) => {
                check(
                    matches!(mount, CameraMount::EyeInHand { .. }),
                    "law",
                    "the generic Jacobian law needs an eye-in-hand camera",
                )?;
                None
            }
        };
        Ok(Self {
            model: *model,
            data: Data::new(model),
            cfg: *cfg,
            mount,
            vsdc: Vsdc::new(cfg.vsdc, mount).map_err(ControllerError::Vsdc)?,
            tailored,
            dsc: Dsc::default(),
            rdc: Rdc::default(),
            torque_limits: model.link_torque_limits(),
            velocity_limits: model.velocity_limits(),
            mode: Mode::Idle,
            engaged: false,
            started: false,
            q_hold: V::zeros(),
            last_t: f64::NEG_INFINITY,
            last_stamp: f64::NEG_INFINITY,
            good_q: V::zeros(),
            good_qd: V::zeros(),
            bad_joint_ticks: 0,
            ticks: 0,
            engaged_at: f64::NEG_INFINITY,
            qdd_ff: V::zeros(),
            #[cfg(feature = "qp")]
            opt: match cfg.law {
                Law::Optimal { optimal, .. } => Some(OptState {
                    cfg: optimal,
                    request: None,
                    active: None,
                    next: None,
                    next_id: 0,
                    samples: [crate::vsdc::TargetSample::default();
                        2 * crate::optimal::MAX_HORIZON + 1],
                    data3: Data::new_empty(),
                    data_n: Data::new(model),
                    requested: 0,
                    applied: 0,
                    started: false,
                    fused_in_track: 0,
                    ik_failures: 0,
                }),
                _ => None,
            },
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The VSDC.
    pub fn vsdc(&self) -> &Vsdc<N> {
        &self.vsdc
    }

    /// Replaces the KVS gains (e.g. from a tuning UI) after checking them.
    pub fn set_gains(&mut self, gains: KvsGains) -> Result<(), ControllerError> {
        gains.validate()?;
        self.cfg.gains = gains;
        Ok(())
    }

    /// Engages: the law starts as soon as the estimate is valid. Also clears a SafeStop.
    pub fn engage(&mut self) {
        self.engaged = true;
        if self.mode == Mode::SafeStop {
            self.mode = Mode::Idle;
            self.rdc.reset();
            if self.started {
                self.dsc.anchor(&self.good_q, &self.good_qd);
            }
        }
    }

    /// Disengages: back to Idle, holding.
    pub fn disengage(&mut self) {
        self.engaged = false;
        if self.mode != Mode::SafeStop {
            self.enter_hold(Mode::Idle);
        }
    }

    /// Forgets everything (estimator, references, mode); the next tick starts afresh.
    pub fn reset(&mut self) {
        self.vsdc.reset();
        self.dsc = Dsc::default();
        self.rdc.reset();
        self.mode = Mode::Idle;
        self.engaged = false;
        self.started = false;
        self.last_t = f64::NEG_INFINITY;
        self.last_stamp = f64::NEG_INFINITY;
        #[cfg(feature = "qp")]
        if let Some(o) = self.opt.as_mut() {
            o.active = None;
            o.next = None;
            o.request = None;
            o.started = false;
            o.fused_in_track = 0;
        }
    }

    fn enter_hold(&mut self, mode: Mode) {
        let ahead = self.good_q + self.good_qd * self.cfg.modes.stop_time;
        self.q_hold = ahead;
        for i in 0..N {
            let l = self.model.joint(i).limits;
            let m = self.cfg.limits.position_margin;
            if l.lower.is_finite() && l.upper.is_finite() && l.upper - l.lower > 2.0 * m {
                self.q_hold[i] = self.q_hold[i].clamp(l.lower + m, l.upper - m);
            }
        }
        self.mode = mode;
    }

    /// One control tick.
    pub fn update(&mut self, inp: &Input<N>, out: &mut Output<N>) {
        self.ticks += 1;
        let tel = &mut out.telemetry;
        tel.ticks = self.ticks;
        let finite = inp.t.is_finite()
            && inp.joint_stamp.is_finite()
            && inp.q.iter().all(|x| x.is_finite())
            && inp.qd.iter().all(|x| x.is_finite());
        let age = inp.t - inp.joint_stamp;
        let fresh = finite
            && inp.t > self.last_t
            && inp.joint_stamp >= self.last_stamp
            && (-self.cfg.modes.joint_timeout..=self.cfg.modes.joint_timeout).contains(&age);
        let dt = if self.last_t.is_finite() && inp.t.is_finite() {
            (inp.t - self.last_t).clamp(0.5 * self.cfg.dt, 2.0 * self.cfg.dt)
        } else {
            self.cfg.dt
        };
        if inp.t.is_finite() && inp.t > self.last_t {
            self.last_t = inp.t;
        }
        tel.joint_age = if finite { age } else { f64::INFINITY };
        if !fresh {
            self.bad_joint_ticks += 1;
            tel.bad_joint_ticks = self.bad_joint_ticks;
            if self.mode != Mode::SafeStop {
                self.enter_hold(Mode::SafeStop);
            }
            self.safe_torque(out);
            return;
        }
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

        // VSDC.
        let est = self.vsdc.step(
            &self.model,
            &mut self.data,
            inp.t,
            &inp.q,
            inp.vision.as_ref(),
        );
        forward_kinematics(&self.model, &mut self.data, &inp.q);
        let tool = frame_pose(&self.model, &self.data, FrameId::Tool);
        let target = TargetMotion {
            pose: Transform::new(est.rotation, est.position),
            velocity: est.velocity,
            angular_velocity: est.angular_velocity,
            acceleration: est.acceleration,
        };
        let valid = est.is_valid();
        let (pos_err, rot_err) = if valid {
            let r = tool.rot.transpose() * est.rotation;
            (
                est.position - tool.trans,
                crate::imaging::rotation_log(&r).norm(),
            )
        } else {
            (Vector3::zeros(), 0.0)
        };
        let dist = pos_err.norm();

        // Modes.
        let m = self.cfg.modes;
        match self.mode {
            Mode::SafeStop => {}
            Mode::Idle | Mode::Hold => {
                if self.engaged && valid {
                    self.mode = Mode::Approach;
                    self.engaged_at = inp.t;
                }
            }
            Mode::Approach | Mode::Track => {
                if !self.engaged {
                    self.enter_hold(Mode::Idle);
                } else if !valid {
                    self.enter_hold(Mode::Hold);
                } else if self.mode == Mode::Approach && dist < m.track_enter {
                    self.mode = Mode::Track;
                } else if self.mode == Mode::Track && dist > m.track_exit {
                    self.mode = Mode::Approach;
                }
            }
        }

        // KVS (or hold).
        let mut qd_cmd = V::<N>::zeros();
        let mut report = LawReport::default();
        let ahead = target.ahead(self.cfg.lead);
        let target = &ahead;
        // Whether the optimal law's plan drives J1..J3 this tick (or they rest for it).
        #[cfg(feature = "qp")]
        let plan_drives = self.plan_drives_arm(inp.t);
        let law = match self.mode {
            Mode::Approach | Mode::Track => match (
                self.cfg.law.tailored_part(),
                &self.tailored,
                &self.cfg.law,
                &self.mount,
            ) {
                // The optimal law runs the tailored law too: J4..J6 always, J1..J3 whenever no
                // plan is usable (a plan overwrites their references after DSC).
                // While a plan drives J1..J3 (or they rest), the wrist's feedforward is taken
                // against their references (last tick's), not the tailored J1..J3 command.
                (Some((tc, kind)), Some(geom), _, _) => {
                    #[cfg(feature = "qp")]
                    let arm = (kind == ActiveLaw::Optimal && plan_drives)
                        .then(|| Vector3::new(self.dsc.qd[0], self.dsc.qd[1], self.dsc.qd[2]));
                    #[cfg(not(feature = "qp"))]
                    let arm: Option<Vector3<f64>> = None;
                    report = tailored_law_with_arm_rates(
                        &self.model,
                        &self.data,
                        geom,
                        tc,
                        &self.cfg.gains,
                        target,
                        &inp.q,
                        arm.as_ref(),
                        &mut qd_cmd,
                    );
                    kind
                }
                // The planar arm's optimal law: the generic law on the position features
                // whenever no plan is usable (a plan overwrites the references after DSC).
                #[cfg(feature = "qp")]
                (
                    Some((_, ActiveLaw::Optimal)),
                    None,
                    _,
                    CameraMount::EyeInHand { frame, mount },
                ) => {
                    let cam = CameraGeometry {
                        frame: *frame,
                        mount: *mount,
                    };
                    let jc = crate::kvs::JacobianConfig {
                        features: crate::kvs::FeatureSet::Position,
                        ..Default::default()
                    };
                    report = jacobian_law(
                        &self.model,
                        &self.data,
                        &cam,
                        &jc,
                        &self.cfg.gains,
                        target,
                        &mut qd_cmd,
                    );
                    ActiveLaw::Optimal
                }
                (None, _, Law::Jacobian(jc), CameraMount::EyeInHand { frame, mount }) => {
                    let cam = CameraGeometry {
                        frame: *frame,
                        mount: *mount,
                    };
                    report = jacobian_law(
                        &self.model,
                        &self.data,
                        &cam,
                        jc,
                        &self.cfg.gains,
                        target,
                        &mut qd_cmd,
                    );
                    ActiveLaw::Jacobian
                }
                // Excluded by `new`.
                _ => ActiveLaw::Hold,
            },
            _ => ActiveLaw::Hold,
        };
        let hold = (self.q_hold - inp.q) * m.hold_gain;
        if law == ActiveLaw::Hold {
            qd_cmd = hold;
        } else if m.engage_ramp > 0.0 && inp.t - self.engaged_at < m.engage_ramp {
            let x = ((inp.t - self.engaged_at) / m.engage_ramp).clamp(0.0, 1.0);
            let b = x * x * (3.0 - 2.0 * x);
            qd_cmd = qd_cmd * b + hold * (1.0 - b);
        }
        if !qd_cmd.iter().all(|x| x.is_finite()) {
            // A degenerate estimate must not reach the motors: hold instead.
            self.enter_hold(Mode::Hold);
            qd_cmd = (self.q_hold - inp.q) * m.hold_gain;
        }
        tel.qd_kvs = qd_cmd;

        // Limits.
        let lc = self.cfg.limits;
        let mut worst = 0.0f64;
        for i in 0..N {
            let v = self.velocity_limits[i] * lc.velocity_fraction;
            if v > 0.0 && v.is_finite() {
                worst = worst.max(qd_cmd[i].abs() / v);
            }
        }
        let scale = if worst > 1.0 { 1.0 / worst } else { 1.0 };
        qd_cmd *= scale;
        let mut limited = 0u32;
        for i in 0..N {
            let l = self.model.joint(i).limits;
            if !(l.lower.is_finite() && l.upper.is_finite()) {
                continue;
            }
            let vmax = lc.position_gain * (l.upper - lc.position_margin - inp.q[i]);
            let vmin = lc.position_gain * (l.lower + lc.position_margin - inp.q[i]);
            let c = if vmin > vmax {
                0.5 * (vmin + vmax)
            } else {
                qd_cmd[i].clamp(vmin, vmax)
            };
            if c != qd_cmd[i] {
                limited |= 1 << i;
                qd_cmd[i] = c;
            }
        }

        // DSC and RDC.
        #[cfg(feature = "qp")]
        if law == ActiveLaw::Optimal {
            self.bound_accelerations(plan_drives, dt, &inp.q, &inp.qd, &mut qd_cmd);
        }
        self.dsc.step(&self.cfg.dsc, dt, &qd_cmd, &inp.q);
        // The references' acceleration without feedback (the optimal law puts its plan's here).
        self.qdd_ff = self.dsc.qdd;
        #[cfg(feature = "qp")]
        let plan_state = self.optimal_tick(inp, &est, law == ActiveLaw::Optimal);

        let ff = self.qdd_ff;
        let mut clipping = self.rdc.compute_with_feedforward(
            &self.model,
            &mut self.data,
            &self.cfg.rdc,
            dt,
            &inp.q,
            &inp.qd,
            &self.dsc,
            &ff,
            &self.torque_limits,
            &mut out.tau,
        );
        if self.mode == Mode::SafeStop {
            // Fresh data again but latched: hold with the safe torque budget.
            clipping = clip_torque(
                &mut out.tau,
                &self.torque_limits,
                m.safe_torque_fraction.min(self.cfg.rdc.torque_fraction),
            );
        }
        out.q_d = self.dsc.q;
        out.qd_d = self.dsc.qd;
        out.qdd_d = self.dsc.qdd;
        out.estimate = Some(est);
        let tel = &mut out.telemetry;
        tel.mode = self.mode;
        tel.law = law;
        tel.engaged = self.engaged;
        tel.position_error = pos_err;
        tel.orientation_error = rot_err;
        tel.kvs = report;
        tel.velocity_scale = scale;
        tel.position_limited = limited;
        tel.clipping = clipping;
        tel.estimator = est.status;
        tel.staleness = est.staleness;
        tel.vision_event = est.event;
        tel.bad_joint_ticks = self.bad_joint_ticks;
        #[cfg(feature = "qp")]
        {
            tel.plan = plan_state;
            if let Some(o) = &self.opt {
                tel.plans = [o.requested, o.applied];
                tel.plans_skipped = o.ik_failures;
            }
        }
    }

    /// SafeStop on bad joint data: gravity at the last good state, clipped.
    fn safe_torque(&mut self, out: &mut Output<N>) {
        let g = if self.started {
            *gravity(&self.model, &mut self.data, &self.good_q)
        } else {
            V::zeros()
        };
        out.tau = g;
        let frac = self
            .cfg
            .modes
            .safe_torque_fraction
            .min(self.cfg.rdc.torque_fraction);
        let clipping = clip_torque(&mut out.tau, &self.torque_limits, frac);
        out.q_d = self.q_hold;
        out.qd_d = V::zeros();
        out.qdd_d = V::zeros();
        let tel = &mut out.telemetry;
        tel.mode = Mode::SafeStop;
        tel.law = ActiveLaw::Gravity;
        tel.engaged = self.engaged;
        tel.clipping = clipping;
        tel.qd_kvs = V::zeros();
        tel.velocity_scale = 1.0;
        tel.position_limited = 0;
    }
}

#[cfg(feature = "qp")]
impl<const N: usize> Controller<N> {
    /// The plan request the last ticks made, if any (the optimal law; one per vision period).
    /// Take it to a solver ([`crate::optimal::solve_request`]) and hand the reply back with
    /// [`Controller::submit_plan`]; the tick itself never solves.
    pub fn take_plan_request(&mut self) -> Option<crate::optimal::PlanRequest> {
        self.opt.as_mut().and_then(|o| o.request.take())
    }

    /// Hands a plan back. It takes effect at its start time; an unsolved plan is ignored (the
    /// previous plan runs on, shifted, then the tailored law).
    pub fn submit_plan(&mut self, reply: &crate::optimal::PlanReply) {
        if let Some(o) = self.opt.as_mut() {
            if reply.solved && reply.n > 0 && reply.t0.is_finite() {
                o.next = Some(*reply);
            }
        }
    }

    /// Whether the optimal law's approach uses the fallback law while the estimate settles.
    fn approach_while_settling(&self) -> bool {
        self.opt
            .as_ref()
            .is_some_and(|o| o.cfg.approach_while_settling && self.cfg.modes.engage_ramp > 0.0)
    }

    /// Whether the planned joints follow a plan this tick (as `optimal_tick` decides) or rest
    /// while the first plan is pending, rather than follow the fallback law.
    fn plan_drives_arm(&self, t: f64) -> bool {
        let Some(o) = self.opt.as_ref() else {
            return false;
        };
        if !o.started {
            return !self.approach_while_settling();
        }
        let dt_c = self.cfg.dt;
        let plan = match o.next {
            Some(nx) if nx.t0 <= t + 0.5 * dt_c => Some(nx),
            _ => o.active,
        };
        plan.is_some_and(|a| t <= a.t0 + 2.0 * a.n as f64 * dt_c)
    }

    /// The optimal law before the DSC: J1..J3 come to rest while the first plan is pending;
    /// every joint the QP is not driving this tick (the wrist always, the planned joints while
    /// the fallback law drives them) has its velocity command limited so the DSC's acceleration
    /// `(q̇_cmd − q̇_d) a / T` stays within a per-joint torque budget `(f τ̄_j − |G_j|) / M_jj`
    /// (full model at the measured state), and then within every joint's budget through the
    /// coupled `M q̈ + C q̇ + G` (one common factor): `f` is
    /// [`crate::optimal::OptimalConfig::wrist_torque_fraction`] for the wrist and the QP's
    /// `torque_fraction` for the planned joints. Without it the handover to the fallback law
    /// is a velocity step, which the DSC turns into a torque spike. `plan_drives`:
    /// [`Self::plan_drives_arm`] this tick.
    fn bound_accelerations(
        &mut self,
        plan_drives: bool,
        dt: f64,
        q: &V<N>,
        qd: &V<N>,
        qd_cmd: &mut V<N>,
    ) {
        let Some(o) = self.opt.as_ref() else {
            return;
        };
        let planned = crate::optimal::planned_joints(N).unwrap_or(0);
        // While the first plan is pending: rest, or approach with the fallback law under the
        // torque bound below (`approach_while_settling`, with an engagement ramp only).
        let approach = self.approach_while_settling();
        if !o.started && !approach {
            for j in 0..planned {
                qd_cmd[j] = 0.0;
            }
        }
        let first = if plan_drives { planned } else { 0 };
        if first >= N {
            return;
        }
        let g = *gravity(&self.model, &mut self.data, q);
        let mass = *crate::dynamics::crba(&self.model, &mut self.data, q);
        // C q̇ + G, and the friction RDC adds.
        let h = if self.cfg.rdc.friction {
            *crate::dynamics::rnea(&self.model, &mut self.data, q, qd, &V::zeros())
        } else {
            *crate::dynamics::rnea_rigid(&self.model, &mut self.data, q, qd, &V::zeros())
        };
        let a = 1.0 - nalgebra::ComplexField::exp(-dt / self.cfg.dsc.time_constant);
        let arm_frac = o.cfg.torque_fraction.min(self.cfg.rdc.torque_fraction);
        let frac = |j: usize| {
            if j < planned {
                arm_frac
            } else {
                o.cfg.wrist_torque_fraction
            }
        };
        // Per joint first: the joint's own inertia and gravity.
        for j in first..N {
            let budget = (frac(j) * self.torque_limits[j] - g[j].abs()).max(0.0);
            let acc = budget / mass[(j, j)].max(1e-9);
            let dv = acc * dt / a;
            qd_cmd[j] = qd_cmd[j].clamp(self.dsc.qd[j] - dv, self.dsc.qd[j] + dv);
        }
        // Then together, through the coupled inertia: the bounded joints' DSC accelerations
        // scaled by one factor so that `M q̈ + C q̇ + G` stays within every joint's budget
        // (the other joints at their last accelerations). A joint over its budget without
        // them only limits them if they would push it further.
        let acc_b = V::<N>::from_fn(|j, _| {
            if j >= first {
                (qd_cmd[j] - self.dsc.qd[j]) * a / dt
            } else {
                0.0
            }
        });
        let acc_a = V::<N>::from_fn(|j, _| if j < first { self.dsc.qdd[j] } else { 0.0 });
        let c = mass * acc_a + h;
        let d = mass * acc_b;
        // The rows of the bounded joints only: a plan's joints are the QP's (and RDC's
        // headroom's) business, and letting them veto the wrist would freeze it whenever the
        // plan uses its torque, and the camera on it would lose the target.
        let scale =
            crate::rdc::headroom_scale(&c, &d, first..N, |j| frac(j) * self.torque_limits[j]);
        if scale < 1.0 {
            for j in first..N {
                qd_cmd[j] = self.dsc.qd[j] + (qd_cmd[j] - self.dsc.qd[j]) * scale;
            }
        }
    }

    /// The optimal law's part of a tick: promote a plan whose time has come, request the next
    /// period's plan on a fused measurement, and overwrite the J1..J3 references with the plan
    /// and the feedback (13).
    fn optimal_tick(
        &mut self,
        inp: &Input<N>,
        est: &Estimate,
        active_law: bool,
    ) -> crate::optimal::PlanState {
        use crate::optimal::{PlanRequest, PlanState};
        let dt = self.cfg.dt;
        let geom = self.tailored;
        let Some(o) = self.opt.as_mut() else {
            return PlanState::None;
        };
        let Some(nj) = crate::optimal::planned_joints(N) else {
            return PlanState::None;
        };
        if !active_law {
            o.active = None;
            o.next = None;
            o.started = false;
            return PlanState::None;
        }
        if let Some(nx) = o.next {
            if nx.t0 <= inp.t + 0.5 * dt {
                o.active = Some(nx);
                o.next = None;
                o.applied += 1;
                o.started = true;
            }
        }
        let n = o.cfg.qp.horizon;
        // A plan per fused measurement only: while the estimator coasts, the previous plan runs
        // on shifted and then the tailored law takes J1..J3 (measured: planning from the
        // coasting prediction instead follows it out of the camera's view).
        // Plans start once the estimate has settled on this track: an oscillator fitted to a
        // handful of measurements can be tens of centimetres off, and a plan that acts on it
        // at full torque moves the camera away from the target.
        match est.event {
            Event::Initialized => o.fused_in_track = 1,
            Event::Fused => o.fused_in_track += 1,
            _ => {}
        }
        let settled = o.fused_in_track >= o.cfg.settle_measurements.max(1);
        if settled && matches!(est.event, Event::Fused | Event::Initialized) {
            // Plan from now, continuing the running plan's reference (or from the measured
            // state without one): the reply arrives a solve time later and the running plan
            // covers the gap, since it lasts a whole period.
            let t0 = inp.t;
            let (q0, qd0) = match &o.active {
                Some(a) if a.t0 + a.n as f64 * dt > inp.t => {
                    let (q, qd, _, _) = a.reference(t0, dt);
                    (q, qd)
                }
                _ => (
                    SVector::<f64, 3>::from_fn(|j, _| if j < nj { inp.q[j] } else { 0.0 }),
                    SVector::<f64, 3>::from_fn(|j, _| if j < nj { inp.qd[j] } else { 0.0 }),
                ),
            };
            let offset = ((t0 - inp.t) / dt).round().max(0.0) as usize;
            let m = (offset + n + 1).min(o.samples.len());
            self.vsdc
                .estimator()
                .predict_trajectory(dt, &mut o.samples[..m]);
            let mut req = PlanRequest {
                id: o.next_id,
                t0,
                dt,
                n,
                joints: nj,
                track_acceleration: o.cfg.track_target_acceleration,
                relinearize: o.cfg.relinearize,
                model: crate::optimal::PlanModel::None,
                friction: false,
                q0,
                qd0,
                q_tgt: [SVector::zeros(); crate::optimal::MAX_HORIZON],
                qd_tgt: [SVector::zeros(); crate::optimal::MAX_HORIZON],
                mass: nalgebra::Matrix3::zeros(),
                coriolis: nalgebra::Matrix3::zeros(),
                gravity: SVector::zeros(),
                v_max: [0.0; 3],
                tau_max: [0.0; 3],
            };
            let ok = offset + n < m
                && match geom {
                    Some(g) => arm_targets(&self.model, &g, &o.samples[offset..], &q0, &mut req),
                    None => planar_targets(
                        &self.model,
                        &mut o.data_n,
                        &o.samples[offset..],
                        &q0,
                        &mut req,
                    ),
                };
            let dynamics = if !ok {
                None
            } else if nj == 3 {
                let tail = [inp.q[3], inp.q[4], inp.q[5]];
                crate::reduced::freeze_tail::<N, 3>(&self.model, &tail)
                    .ok()
                    .map(|m3| {
                        req.model = crate::optimal::PlanModel::Arm(m3);
                        (
                            *crate::dynamics::crba(&m3, &mut o.data3, &q0),
                            *crate::dynamics::coriolis_matrix(&m3, &mut o.data3, &q0, &qd0),
                            *gravity(&m3, &mut o.data3, &q0),
                        )
                    })
            } else {
                // The planar arm: its full model.
                if let Some(m2) = (&self.model as &dyn core::any::Any).downcast_ref::<Model<2>>() {
                    req.model = crate::optimal::PlanModel::Planar(*m2);
                }
                let qn = SVector::<f64, N>::from_fn(|j, _| q0[j.min(2)]);
                let qdn = SVector::<f64, N>::from_fn(|j, _| qd0[j.min(2)]);
                let mm = *crate::dynamics::crba(&self.model, &mut o.data_n, &qn);
                let cc = *crate::dynamics::coriolis_matrix(&self.model, &mut o.data_n, &qn, &qdn);
                let gg = *gravity(&self.model, &mut o.data_n, &qn);
                // Embedded in the request's 3×3 (unused third joint: unit mass, nothing else).
                let inside = |i: usize, j: usize| i < nj && j < nj;
                Some((
                    nalgebra::Matrix3::from_fn(|i, j| {
                        if inside(i, j) {
                            mm[(i, j)]
                        } else {
                            f64::from(u8::from(i == j))
                        }
                    }),
                    nalgebra::Matrix3::from_fn(|i, j| if inside(i, j) { cc[(i, j)] } else { 0.0 }),
                    SVector::<f64, 3>::from_fn(|j, _| if j < nj { gg[j] } else { 0.0 }),
                ))
            };
            if let Some((mass, coriolis, grav)) = dynamics {
                req.mass = mass;
                req.coriolis = coriolis;
                req.gravity = grav;
                if self.cfg.rdc.friction {
                    // RDC adds the model's friction: viscous into C (exact along the plan),
                    // Coulomb at the start's velocity sign into G.
                    req.friction = true;
                    for j in 0..nj {
                        let d = self.model.joint(j).drive;
                        req.coriolis[(j, j)] += d.viscous;
                        req.gravity[j] += d.friction(qd0[j]) - d.viscous * qd0[j];
                    }
                }
                let frac = o.cfg.torque_fraction.min(self.cfg.rdc.torque_fraction);
                for j in 0..nj {
                    req.v_max[j] = self.velocity_limits[j] * o.cfg.velocity_fraction;
                    req.tau_max[j] = self.torque_limits[j] * frac;
                }
                o.request = Some(req);
                o.next_id += 1;
                o.requested += 1;
            } else {
                o.ik_failures += 1;
            }
        }
        let Some(a) = o.active else {
            return if o.started {
                PlanState::Fallback
            } else {
                PlanState::Pending
            };
        };
        if inp.t > a.t0 + 2.0 * a.n as f64 * dt {
            // More than a period past its end: the next plan is lost; the tailored law drives.
            o.active = None;
            return PlanState::Fallback;
        }
        let (qb, qdb, qddb, past) = a.reference(inp.t, dt);
        let [kp, kd] = o.cfg.feedback;
        for j in 0..nj {
            self.dsc.q[j] = qb[j];
            self.dsc.qd[j] = qdb[j];
            self.dsc.qdd[j] = qddb[j] + kp * (qb[j] - inp.q[j]) + kd * (qdb[j] - inp.qd[j]);
            self.qdd_ff[j] = qddb[j];
        }

        if past {
            PlanState::Shifted
        } else {
            PlanState::Fresh
        }
    }
}

/// The J1..J3 targets of a 6-DOF request: the predicted target's wrist point through the
/// wrist-point inverse kinematics (nearest the previous step's solution), its velocity through
/// `J_p⁻¹`. `samples[i]` is the prediction at step `i`. False when a step is out of reach or
/// singular.
#[cfg(feature = "qp")]
fn arm_targets<const N: usize>(
    model: &Model<N>,
    geom: &TailoredGeometry,
    samples: &[crate::vsdc::TargetSample],
    q0: &SVector<f64, 3>,
    req: &mut crate::optimal::PlanRequest,
) -> bool {
    let mut seed = [q0[0], q0[1], q0[2]];
    for i in 1..=req.n {
        let smp = &samples[i];
        let pose = Transform::new(smp.rotation, smp.position);
        let w = geom.target_wrist_point(&pose);
        let v_w = smp.velocity
            + smp
                .angular_velocity
                .cross(&(smp.rotation * geom.wrist_in_tool));
        let Ok(qt) = geom.arm_wrist.inverse_position_nearest(model, &w, &seed) else {
            return false;
        };
        seed = qt;
        req.q_tgt[i - 1] = SVector::<f64, 3>::new(qt[0], qt[1], qt[2]);
        let jp = geom.arm_wrist.wrist_jacobian(model, &qt);
        match crate::optimal::joint_rates(&jp, &v_w) {
            Some(r) => req.qd_tgt[i - 1] = r,
            None => return false,
        }
    }
    true
}

/// The targets of a planar request: the tool point on the predicted target's base-frame `x, y`
/// by Newton's method on the tool frame's planar Jacobian (from the previous step's solution,
/// so the elbow stays on its side), the velocity through that Jacobian's inverse. False when a
/// step is out of reach or at the stretched-out singularity.
#[cfg(feature = "qp")]
fn planar_targets<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    samples: &[crate::vsdc::TargetSample],
    q0: &SVector<f64, 3>,
    req: &mut crate::optimal::PlanRequest,
) -> bool {
    use crate::kinematics::jacobian;
    let mut q = SVector::<f64, N>::from_fn(|j, _| q0[j.min(2)]);
    for i in 1..=req.n {
        let goal = samples[i].position;
        let mut converged = false;
        let mut jxy = nalgebra::Matrix2::zeros();
        for _ in 0..20 {
            forward_kinematics(model, data, &q);
            let p = frame_pose(model, data, FrameId::Tool).trans;
            let jac = jacobian(model, data, FrameId::Tool);
            jxy = nalgebra::Matrix2::new(jac[(0, 0)], jac[(0, 1)], jac[(1, 0)], jac[(1, 1)]);
            let e = nalgebra::Vector2::new(goal.x - p.x, goal.y - p.y);
            if e.norm() < 1e-10 {
                converged = true;
                break;
            }
            let Some(inv) = jxy.try_inverse() else {
                return false;
            };
            let mut step = inv * e;
            // At most 0.3 rad per iteration: Newton's step can be wild far from the solution.
            let big = step.amax();
            if big > 0.3 {
                step *= 0.3 / big;
            }
            q[0] += step[0];
            q[1] += step[1];
        }
        // Singular or unreachable: |det J| well away from zero is required for the velocity.
        if !converged || jxy.determinant().abs() < 1e-4 {
            return false;
        }
        let Some(inv) = jxy.try_inverse() else {
            return false;
        };
        let v = inv * nalgebra::Vector2::new(samples[i].velocity.x, samples[i].velocity.y);
        req.q_tgt[i - 1] = SVector::<f64, 3>::new(q[0], q[1], 0.0);
        req.qd_tgt[i - 1] = SVector::<f64, 3>::new(v[0], v[1], 0.0);
    }
    true
}
