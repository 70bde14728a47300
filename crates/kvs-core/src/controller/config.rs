//! What the controller is configured with: the law, the limits, the modes, and the whole
//! [`ControllerConfig`] with its validation and TOML form.

use crate::dsc::DscConfig;
use crate::kvs::{JacobianConfig, KvsGains, PoseConfig, TailoredConfig};
use crate::rdc::RdcConfig;
use crate::vsdc::VsdcConfig;
use crate::wrist::WristError;
use crate::FieldError;

/// The KVS law.
///
/// `#[non_exhaustive]`: the `qp` feature adds [`Law::Optimal`], so a downstream `match` needs a
/// wildcard arm and compiles the same with the feature on or off (features stay additive):
///
/// ```
/// use kvs_core::controller::Law;
/// fn name(l: &Law) -> &'static str {
///     match l {
///         Law::Jacobian(_) => "jacobian",
///         Law::Tailored(_) => "tailored",
///         _ => "another law (the optimal one with the `qp` feature)",
///     }
/// }
/// assert_eq!(name(&Law::Tailored(Default::default())), "tailored");
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "std",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
#[non_exhaustive]
#[allow(clippy::large_enum_variant)] // Copy configuration, built once; boxing needs an allocator.
pub enum Law {
    /// The generic Jacobian law (3) (any N; eye-in-hand camera).
    Jacobian(JacobianConfig),
    /// The tailored 6-DOF law (9) (spherical wrist).
    Tailored(TailoredConfig),
    /// The pose law for any arm ([`crate::kvs::pose_law`]): the sliding law on the tool's
    /// 6-D pose error through the damped inverse of the manipulator Jacobian, with a null-space
    /// posture and joint-limit task on redundant arms.
    Pose(PoseConfig),
    /// The constrained-optimal law (10)–(13): J1..J3 (both joints of a planar arm) follow the
    /// QP's plans with the state feedback (13), the wrist keeps the tailored law (feature `qp`;
    /// the QP is solved outside the tick, see [`crate::optimal`]).
    #[cfg(feature = "qp")]
    Optimal {
        /// The tailored law: J4..J6, and J1..J3 whenever no plan is usable.
        tailored: TailoredConfig,
        /// The planner and the feedback (13).
        optimal: crate::optimal::OptimalConfig,
    },
}

impl Law {
    /// The law for `model` with default settings: the tailored law (9) for a 6-DOF arm with a
    /// spherical wrist, the pose law for any other arm (offset wrists such as the UR's, 7-DOF
    /// arms such as the Panda).
    pub fn auto<const N: usize>(model: &crate::Model<N>) -> Self {
        if N == 6 && crate::wrist::ArmWrist::new(model).is_ok() {
            Law::Tailored(TailoredConfig::default())
        } else {
            Law::Pose(PoseConfig::default())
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
    /// Fraction of each joint's torque limit the references' own torque may take, in [0, 1]
    /// (0: off): the rigid-body torque of `q̈_d` at the measured state is kept within it by
    /// scaling the tick's change of `q̇_d` (as a whole, keeping its direction), so the
    /// references ask for what the drives can give and the rest of each limit is left to the
    /// feedback. Without it a step in the target estimate (a restart after a change of
    /// motion, the approach's start) asks for up to twice the limits through `q̈_d = Δq̇/τ`
    /// and the clipped torque leaves the arm off its path. Not applied to the joints an
    /// optimal plan drives (its QP has the torque rows).
    pub reference_torque_fraction: f64,
}

impl Default for LimitConfig {
    /// 90 % of the velocity limits; stop 2° inside the position limits at a 5 1/s damper;
    /// the references' torque within 80 % of the limits (a fifth of each limit kept for the
    /// feedback: a margin, see `docs/estimator.md` for what 0.7–1.0 do on the random family).
    fn default() -> Self {
        Self {
            velocity_fraction: 0.9,
            position_margin: 2f64.to_radians(),
            position_gain: 5.0,
            reference_torque_fraction: 0.8,
        }
    }
}

/// Mode-machine settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct ModeConfig {
    /// Engage as soon as the target estimate is valid (otherwise wait for
    /// [`Controller::engage`](super::Controller::engage)).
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
    /// A stale joint sample within this of the last good one (s, ≥ 0) is ridden through
    /// instead of latching SafeStop: the last good tick's command is sent again and the mode
    /// kept — a host stall of a few milliseconds, not a lost driver. 0 (the default): every
    /// stale sample safe-stops.
    pub stale_tolerance: f64,
    /// A joint sample more than this beyond a position limit is implausible (a sensor fault):
    /// SafeStop (rad), ≥ 0.
    pub joint_position_tolerance: f64,
    /// A joint sample faster than this multiple of its velocity limit, or that moved further
    /// since the last good sample than this multiple of the limit allows, is implausible: SafeStop
    /// (≥ 1).
    pub joint_velocity_tolerance: f64,
    /// Torque fraction of the limits in SafeStop, in (0, 1].
    pub safe_torque_fraction: f64,
    /// On engagement the law's output is blended in from the hold law over this time with a
    /// smoothstep (s), ≥ 0, so the velocity reference does not step.
    pub engage_ramp: f64,
    /// When the estimator restarts while the law runs, the jump between the old and the new
    /// estimate is faded out over this long (s, ≥ 0; 0: followed at once), so the command
    /// does not step.
    pub handover: f64,
    /// Re-acquiring the target after a hold (vision lost, then seen again), the law is blended
    /// in over at least this long (s, ≥ 0), even when `engage_ramp` is 0: the arm has stopped
    /// and the target has moved on.
    pub reacquire_ramp: f64,
    /// Each fused measurement's correction of the estimate is faded in over this long (s,
    /// ≥ 0; 0: at once), so the filter's steps do not step the command.
    pub fusion_fade: f64,
}

impl Default for ModeConfig {
    /// Auto-engage; track below 5 mm, approach again above 15 mm; hold at 5 1/s with 0.1 s of
    /// look-ahead; joint data stale after 5 ms, implausible 0.1 rad beyond a limit or at 3× a
    /// velocity limit; half torque in SafeStop; a 0.8 s engagement
    /// ramp (the estimate's velocity is still settling then; a shorter ramp clips J1 briefly).
    fn default() -> Self {
        Self {
            auto_engage: true,
            track_enter: 5e-3,
            track_exit: 15e-3,
            hold_gain: 5.0,
            stop_time: 0.1,
            joint_timeout: 5e-3,
            stale_tolerance: 0.0,
            joint_position_tolerance: 0.1,
            joint_velocity_tolerance: 3.0,
            safe_torque_fraction: 0.5,
            engage_ramp: 0.8,
            handover: 0.3,
            reacquire_ramp: 0.3,
            fusion_fade: 0.03,
        }
    }
}

/// The VSDC position noise of the default cascade (m, per camera axis): what an eye-in-hand
/// measurement carries on a geared arm — the camera's own noise (1 mm in the simulator's
/// camera) plus the error of the camera pose computed from motor-side encoders, which gear
/// flexibility bends away from the link. Assuming the camera's noise alone gates good
/// measurements and restarts the filter while the arm moves; assuming 5 mm holds up to 3 mm of
/// camera noise (`kvs-sim sweep`, `docs/results.md`).
pub const EYE_IN_HAND_POS_STD: f64 = 5e-3;

/// The camera pose's share of [`EYE_IN_HAND_POS_STD`] (m, per base axis): that default lumps a
/// 1 mm camera's own noise with the error of the camera pose, so the pose's share alone is
/// `√(5² − 1²)` = 4.9 mm. It is what [`crate::vsdc::VsdcConfig::camera_pose_std`] adds to a
/// measurement that states its own covariance (a detector's), so that a detector's frame and a
/// frame of the lumped default carry the arm's share alike.
pub const EYE_IN_HAND_POSE_STD: f64 = 4.899e-3;

/// The VSDC orientation noise of the default cascade (rad, per axis): 0.6°, three times the
/// simulator camera's 0.2°, for the same reason as [`EYE_IN_HAND_POS_STD`].
pub const EYE_IN_HAND_ROT_STD: f64 = 0.6 * core::f64::consts::PI / 180.0;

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
    /// The laws' velocity feedforward is led by this much (s), ≥ 0 ([`TargetMotion::ahead`](crate::kvs::TargetMotion::ahead));
    /// about the DSC time constant plus the actuation delay cancels their lag.
    pub lead: f64,
    /// The look-at task during the approach ([`super::look_at`]; off by default).
    pub look_at: super::LookAtConfig,
    /// The search while engaged without an estimate ([`super::SearchConfig`]; off by default).
    pub search: super::SearchConfig,
}

impl Default for ControllerConfig {
    /// 1 kHz, the tailored law with the boundary-layer gains of [`KvsGains::default`], VSDC with
    /// the hanging-pendulum position model ([`crate::vsdc::MotionModel::HANGING_PENDULUM`]) and the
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
            vsdc: VsdcConfig::default(),
            lead: 0.016,
            look_at: super::LookAtConfig::default(),
            search: super::SearchConfig::default(),
        }
    }
}

/// Why a controller cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControllerError {
    /// A configuration field is out of range.
    Config(crate::FieldError),
    /// The estimator's configuration is invalid.
    Vsdc(FieldError),
    /// The tailored law needs a 6-DOF arm with a spherical wrist.
    Wrist(WristError),
}

impl core::fmt::Display for ControllerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "controller config: {e}"),
            Self::Vsdc(e) => write!(f, "controller config: vsdc: {e}"),
            Self::Wrist(e) => write!(f, "tailored law: {e}"),
        }
    }
}

impl core::error::Error for ControllerError {}

impl From<crate::FieldError> for ControllerError {
    fn from(e: crate::FieldError) -> Self {
        Self::Config(e)
    }
}

pub(super) fn check(
    ok: bool,
    field: &'static str,
    reason: &'static str,
) -> Result<(), ControllerError> {
    if ok {
        Ok(())
    } else {
        Err(ControllerError::Config(crate::FieldError { field, reason }))
    }
}

impl ControllerConfig {
    /// The fraction of the torque limits a safe stop may use: the smaller of
    /// `modes.safe_torque_fraction` and `rdc.torque_fraction` (the one home of that rule).
    pub fn safe_torque_fraction(&self) -> f64 {
        self.modes
            .safe_torque_fraction
            .min(self.rdc.torque_fraction)
    }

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
            Law::Pose(p) => p.validate()?,
            #[cfg(feature = "qp")]
            Law::Optimal { tailored, optimal } => {
                tailored.validate()?;
                optimal.validate().map_err(|e| match e {
                    crate::qp::QpError::Config(e) => ControllerError::Config(e),
                    _ => ControllerError::Config(crate::FieldError {
                        field: "law.optimal",
                        reason: "invalid",
                    }),
                })?;
            }
        }
        self.gains.validate()?;
        self.look_at.validate()?;
        self.search.validate()?;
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
        check(
            (0.0..=1.0).contains(&l.reference_torque_fraction),
            "limits.reference_torque_fraction",
            "must be in [0, 1] (0: off)",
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
            m.stale_tolerance.is_finite() && (0.0..=1.0).contains(&m.stale_tolerance),
            "modes.stale_tolerance",
            "must be in [0, 1] s",
        )?;
        check(
            m.joint_position_tolerance.is_finite() && m.joint_position_tolerance >= 0.0,
            "modes.joint_position_tolerance",
            "must be finite and >= 0 (rad)",
        )?;
        check(
            m.joint_velocity_tolerance.is_finite() && m.joint_velocity_tolerance >= 1.0,
            "modes.joint_velocity_tolerance",
            "must be finite and >= 1",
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
            m.fusion_fade.is_finite() && m.fusion_fade >= 0.0,
            "modes.fusion_fade",
            "must be finite and >= 0 (s)",
        )?;
        check(
            m.reacquire_ramp.is_finite() && m.reacquire_ramp >= 0.0,
            "modes.reacquire_ramp",
            "must be finite and >= 0 (s)",
        )?;
        check(
            m.handover.is_finite() && m.handover >= 0.0,
            "modes.handover",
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
