//! VSDC, visual sensing dynamics compensation: a multi-rate, latency-compensating Kalman estimator
//! of the target's motion in the robot base frame.
//!
//! The camera delivers a measurement every vision period (30 Hz) about one latency (33 ms) after
//! the image was taken. The control loop needs the target *now*, every tick (1 kHz). The estimator:
//!
//! 1. predicts every tick ([`TargetEstimator::predict`]);
//! 2. when a measurement arrives, goes back to its **capture time** (known per measurement from its
//!    timestamp, never assumed constant), fuses it there, and re-propagates to now
//!    ([`TargetEstimator::update`]). Measurements are fused in capture-time order; the posterior at
//!    the last capture time (the *anchor*) is kept, so the rewind costs one prediction and no
//!    replay of stored ticks;
//! 3. predicts the trajectory over the next vision period at control-rate resolution
//!    ([`TargetEstimator::predict_trajectory`]), the "blind reckoning" of eq. (10)–(11).
//!
//! [`Vsdc`] adds the eye-in-hand part: a fixed-capacity history of joint states, so a camera-frame
//! measurement is moved to the base frame with the camera pose **at capture time**.
//!
//! # Models
//!
//! Position, per base axis (the three axes are filtered independently; the measurement noise is
//! rotated to the base frame at capture time and its diagonal used):
//!
//! - [`MotionModel::ConstantVelocity`]: white-noise acceleration, state `(p, v)`;
//! - [`MotionModel::Singer`]: exponentially correlated acceleration (Singer 1970), state
//!   `(p, v, a)`;
//! - [`MotionModel::Oscillator`]: a damped oscillator `p̈ = −ω²(p − c) − 2ζω ṗ` whose centre `c`,
//!   `k = ω²` and `b = 2ζω` are states too (extended Kalman filter), state `(p, v, c, k, b)`: the
//!   swinging workpiece, with frequency and damping estimated.
//!
//! Orientation: `R_bt` with a constant-angular-velocity model, as an error-state filter on
//! `(δθ, ω)` with the left (base-frame) error `R = exp([δθ]×) R̂`.
//!
//! Discretisation: the mean is integrated by RK4 in substeps of at most
//! [`VsdcConfig::max_substep`]; the covariance by `Φ = exp(AΔ)` (4th-order series, `A` the
//! Jacobian at the start) and `Q ≈ Q_c Δ + (A Q_c + Q_c Aᵀ) Δ²/2 + A Q_c Aᵀ Δ³/3` (exact for the
//! constant-velocity model).
//!
//! # Robustness
//!
//! A measurement is rejected, counted, and reported in [`Estimate::event`] when it has a NaN/Inf,
//! a capture time in the future, a duplicate sequence number or capture time, a capture time
//! older than the last fused one (out of order) or than [`VsdcConfig::max_latency`] (older than
//! the history), or a Mahalanobis distance above the gate. `max_outliers` consecutive gated
//! measurements mean the target really moved: the filter restarts from the next one. Without
//! measurements the estimate keeps predicting with growing covariance; its staleness is reported
//! and after [`VsdcConfig::restart_after`] the next measurement restarts the filter cleanly.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

#[cfg(feature = "std")]
pub mod tuning;

use crate::imaging::{rotation_exp, rotation_log};
use crate::kinematics::{forward_kinematics, frame_pose};
use crate::model::{FrameId, Model};
use crate::spatial::{skew, Transform};
use crate::Data;

/// Position motion model (per base axis).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "std",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum MotionModel {
    /// Constant velocity driven by white acceleration of power spectral density `accel_psd`
    /// (m²/s³).
    ConstantVelocity {
        /// Acceleration PSD (m²/s³).
        accel_psd: f64,
    },
    /// Singer model: acceleration is a first-order Gauss–Markov process with standard deviation
    /// `accel_std` (m/s²) and correlation time `tau` (s).
    Singer {
        /// Stationary acceleration standard deviation (m/s²).
        accel_std: f64,
        /// Correlation time (s).
        tau: f64,
    },
    /// Damped oscillator with estimated centre, frequency and damping.
    Oscillator {
        /// Residual acceleration PSD (m²/s³): what the oscillator does not explain.
        accel_psd: f64,
        /// Prior natural frequency ω (rad/s).
        omega: f64,
        /// Prior damping ratio ζ (1).
        zeta: f64,
        /// Prior standard deviation of ω (rad/s).
        omega_std: f64,
        /// Prior standard deviation of ζ (1).
        zeta_std: f64,
        /// Prior standard deviation of the centre about the first measurement (m).
        center_std: f64,
        /// Random-walk drift of ω (rad/s per √s) and of ζ (per √s), and of the centre (m/√s).
        drift: [f64; 3],
        /// Bounds on the estimated ω (rad/s).
        omega_range: [f64; 2],
    },
    /// A point on a hanging pendulum (a workpiece on an overhead conveyor): swing angles `θ_x`
    /// (about the base x axis) and `θ_y` (about y) with `θ̈ = −ω² sin θ − 2ζω θ̇` each, and the
    /// pivot, the pivot-to-point distance, ω² and 2ζω estimated — an EKF over 10 states, with the
    /// position `pivot + ℓ R_x(θ_x) R_y(θ_y) (0, 0, −1)` measured. Unlike the per-axis
    /// oscillator it represents the harmonics of a large swing (the `sin θ` of the horizontal
    /// motion, the doubled frequency of the vertical one) exactly.
    Pendulum {
        /// Unmodelled angular acceleration PSD (rad²/s³).
        ang_accel_psd: f64,
        /// Prior natural frequency ω (rad/s); the prior distance is `gravity / ω²`.
        omega: f64,
        /// Prior standard deviation of ω (rad/s).
        omega_std: f64,
        /// Prior damping ratio ζ.
        zeta: f64,
        /// Prior standard deviation of ζ.
        zeta_std: f64,
        /// Prior standard deviation of the pivot-to-point distance (m).
        length_std: f64,
        /// Prior standard deviation of the swing angles at the first measurement (rad).
        angle_std: f64,
        /// Random-walk drift of the pivot (m/√s), of ω (rad/s per √s) and of ζ (per √s).
        drift: [f64; 3],
        /// Bounds on the estimated ω (rad/s).
        omega_range: [f64; 2],
        /// Gravity (m/s²), for the prior distance.
        gravity: f64,
    },
}

impl MotionModel {
    /// The hanging workpiece as a pendulum: ω ≈ 3 rad/s (about 1.1 m), lightly damped.
    pub const HANGING: Self = Self::Pendulum {
        ang_accel_psd: 1e-3,
        omega: 3.0,
        omega_std: 1.0,
        zeta: 0.02,
        zeta_std: 0.05,
        length_std: 0.5,
        angle_std: 0.4,
        drift: [1e-3, 2e-3, 1e-3],
        omega_range: [0.5, 20.0],
        gravity: 9.80665,
    };

    /// The swinging workpiece: a pendulum of about 1 m (ω ≈ 3 rad/s), lightly damped.
    pub const PENDULUM: Self = Self::Oscillator {
        accel_psd: 0.01,
        omega: 3.0,
        zeta: 0.02,
        omega_std: 3.0,
        zeta_std: 0.05,
        center_std: 0.3,
        drift: [0.02, 0.002, 0.002],
        omega_range: [0.3, 20.0],
    };

    /// Size of the per-axis state (2, 3 or 5), or of the whole state for the pendulum (10).
    pub fn state_dim(&self) -> usize {
        match self {
            Self::ConstantVelocity { .. } => 2,
            Self::Singer { .. } => 3,
            Self::Oscillator { .. } => 5,
            Self::Pendulum { .. } => PD,
        }
    }
}

/// Orientation estimation settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct OrientationConfig {
    /// Angular acceleration PSD (rad²/s³).
    pub ang_accel_psd: f64,
    /// Measurement noise of the orientation, per axis (rad).
    pub meas_std: f64,
    /// Prior angular velocity standard deviation (rad/s).
    pub init_ang_vel_std: f64,
    /// Mahalanobis² gate (3 DOF).
    pub gate: f64,
    /// `None`: constant angular velocity on SO(3) (an error-state filter, driven by
    /// `ang_accel_psd`). `Some(model)`: the rotation vector `φ` of `R = exp(φ) R_ref` in a world
    /// chart about a reference orientation is filtered per axis with this model (units rad
    /// instead of m) — the [`MotionModel::Oscillator`] follows a swinging workpiece's rotation,
    /// which a constant angular velocity cannot. The chart is re-centred when its estimated
    /// centre drifts beyond 0.3 rad.
    pub swing: Option<MotionModel>,
}

impl OrientationConfig {
    /// The swinging workpiece's rotation: an oscillator per chart axis (ω ≈ 3 rad/s prior).
    pub const SWING: MotionModel = MotionModel::Oscillator {
        accel_psd: 0.02,
        omega: 3.0,
        zeta: 0.02,
        omega_std: 3.0,
        zeta_std: 0.05,
        center_std: 0.3,
        drift: [0.02, 0.002, 0.01],
        omega_range: [0.3, 20.0],
    };
}

impl Default for OrientationConfig {
    /// 0.2° measurement noise, the [`Self::SWING`] oscillator.
    fn default() -> Self {
        Self {
            ang_accel_psd: 0.05,
            meas_std: 0.2f64.to_radians(),
            init_ang_vel_std: 0.5,
            gate: 16.27,
            swing: Some(Self::SWING),
        }
    }
}

/// Estimator configuration. All times in seconds, lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct VsdcConfig {
    /// Position motion model.
    pub model: MotionModel,
    /// Position measurement noise (m), per **camera** axis (stereo depth is usually worse).
    pub meas_pos_std: [f64; 3],
    /// Prior velocity standard deviation (m/s).
    pub init_vel_std: f64,
    /// Prior acceleration standard deviation (m/s², Singer).
    pub init_accel_std: f64,
    /// Orientation estimation; `None` for a point target (e.g. the planar arm's PSD).
    pub orientation: Option<OrientationConfig>,
    /// Mahalanobis² gate of the position innovation (3 DOF; 16.27 = 99.9 %).
    pub gate: f64,
    /// Consecutive gated measurements after which the filter restarts.
    pub max_outliers: u32,
    /// A measurement older than this when it arrives is rejected (s): also the span of the
    /// joint-state history [`Vsdc`] needs.
    pub max_latency: f64,
    /// Tolerance on capture times after "now" (clock jitter) (s).
    pub future_tolerance: f64,
    /// Without a fused measurement for this long the status is [`Status::Coasting`] (s).
    pub stale_after: f64,
    /// Without one for this long the filter is [`Status::Lost`] and restarts on the next (s).
    pub restart_after: f64,
    /// Largest RK4 substep of the mean (s).
    pub max_substep: f64,
}

impl Default for VsdcConfig {
    fn default() -> Self {
        Self {
            model: MotionModel::PENDULUM,
            meas_pos_std: [1e-3; 3],
            init_vel_std: 1.0,
            init_accel_std: 5.0,
            orientation: Some(OrientationConfig::default()),
            gate: 16.27,
            max_outliers: 5,
            max_latency: 0.2,
            future_tolerance: 1e-4,
            stale_after: 0.1,
            restart_after: 1.0,
            max_substep: 0.005,
        }
    }
}

/// A configuration field out of range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VsdcError {
    /// The field.
    pub field: &'static str,
    /// What is wrong.
    pub reason: &'static str,
}

impl core::fmt::Display for VsdcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "vsdc config: {}: {}", self.field, self.reason)
    }
}

impl core::error::Error for VsdcError {}

fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), VsdcError> {
    if ok {
        Ok(())
    } else {
        Err(VsdcError { field, reason })
    }
}

fn pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl VsdcConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VsdcError> {
        validate_model(&self.model)?;
        if let Some(o) = &self.orientation {
            if let Some(m) = &o.swing {
                validate_model(m).map_err(|e| VsdcError {
                    field: "orientation.swing",
                    reason: e.reason,
                })?;
            }
        }
        self.validate_rest()
    }

    fn validate_rest(&self) -> Result<(), VsdcError> {
        check(
            self.meas_pos_std.iter().all(|&s| pos(s)),
            "meas_pos_std",
            "must be finite and > 0",
        )?;
        check(
            pos(self.init_vel_std),
            "init_vel_std",
            "must be finite and > 0",
        )?;
        check(
            pos(self.init_accel_std),
            "init_accel_std",
            "must be finite and > 0",
        )?;
        if let Some(o) = &self.orientation {
            check(
                nonneg(o.ang_accel_psd),
                "orientation.ang_accel_psd",
                "must be finite and >= 0",
            )?;
            check(
                pos(o.meas_std),
                "orientation.meas_std",
                "must be finite and > 0",
            )?;
            check(
                pos(o.init_ang_vel_std),
                "orientation.init_ang_vel_std",
                "must be finite and > 0",
            )?;
            check(pos(o.gate), "orientation.gate", "must be finite and > 0")?;
        }
        check(pos(self.gate), "gate", "must be finite and > 0")?;
        check(self.max_outliers >= 1, "max_outliers", "must be >= 1")?;
        check(
            pos(self.max_latency),
            "max_latency",
            "must be finite and > 0",
        )?;
        check(
            nonneg(self.future_tolerance),
            "future_tolerance",
            "must be finite and >= 0",
        )?;
        check(
            pos(self.stale_after),
            "stale_after",
            "must be finite and > 0",
        )?;
        check(
            pos(self.restart_after) && self.restart_after >= self.stale_after,
            "restart_after",
            "must be finite and >= stale_after",
        )?;
        check(
            pos(self.max_substep),
            "max_substep",
            "must be finite and > 0",
        )?;
        Ok(())
    }
}

/// The prior frequency and damping of the oscillating models.
fn check_frequency(
    omega: f64,
    zeta: f64,
    omega_std: f64,
    zeta_std: f64,
    omega_range: [f64; 2],
) -> Result<(), VsdcError> {
    check(
        pos(omega_range[0]) && pos(omega_range[1]) && omega_range[0] < omega_range[1],
        "model.omega_range",
        "must be finite, > 0 and increasing",
    )?;
    check(
        omega >= omega_range[0] && omega <= omega_range[1],
        "model.omega",
        "must lie in omega_range",
    )?;
    check(
        nonneg(zeta) && zeta < 1.0,
        "model.zeta",
        "must be in [0, 1)",
    )?;
    check(
        nonneg(omega_std),
        "model.omega_std",
        "must be finite and >= 0",
    )?;
    check(
        nonneg(zeta_std),
        "model.zeta_std",
        "must be finite and >= 0",
    )
}

fn validate_model(m: &MotionModel) -> Result<(), VsdcError> {
    if let MotionModel::Pendulum {
        ang_accel_psd,
        omega,
        omega_std,
        zeta,
        zeta_std,
        length_std,
        angle_std,
        drift,
        omega_range,
        gravity,
    } = *m
    {
        check(
            nonneg(ang_accel_psd),
            "model.ang_accel_psd",
            "must be finite and >= 0",
        )?;
        check_frequency(omega, zeta, omega_std, zeta_std, omega_range)?;
        check(
            pos(length_std) && pos(angle_std),
            "model.length_std",
            "length_std and angle_std must be finite and > 0",
        )?;
        check(
            drift.iter().all(|&d| nonneg(d)),
            "model.drift",
            "must be finite and >= 0",
        )?;
        check(pos(gravity), "model.gravity", "must be finite and > 0")?;
        return Ok(());
    }
    match *m {
        MotionModel::Pendulum { .. } => {}
        MotionModel::ConstantVelocity { accel_psd } => check(
            nonneg(accel_psd),
            "model.accel_psd",
            "must be finite and >= 0",
        )?,
        MotionModel::Singer { accel_std, tau } => {
            check(
                nonneg(accel_std),
                "model.accel_std",
                "must be finite and >= 0",
            )?;
            check(pos(tau), "model.tau", "must be finite and > 0")?;
        }
        MotionModel::Oscillator {
            accel_psd,
            omega,
            zeta,
            omega_std,
            zeta_std,
            center_std,
            drift,
            omega_range,
        } => {
            check(
                nonneg(accel_psd),
                "model.accel_psd",
                "must be finite and >= 0",
            )?;
            check_frequency(omega, zeta, omega_std, zeta_std, omega_range)?;
            check(
                pos(center_std),
                "model.center_std",
                "must be finite and > 0",
            )?;
            check(
                drift.iter().all(|&d| nonneg(d)),
                "model.drift",
                "must be finite and >= 0",
            )?;
        }
    }
    Ok(())
}

/// Where the estimator stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Status {
    /// No measurement fused yet (or restarting): the estimate is not valid.
    #[default]
    Uninitialized,
    /// Measurements arrive; the estimate is current.
    Tracking,
    /// No fused measurement for longer than `stale_after`: predicting blind.
    Coasting,
    /// No fused measurement for longer than `restart_after`: the estimate is unreliable and the
    /// next measurement restarts the filter.
    Lost,
}

/// Why a measurement was not fused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// A NaN or infinite value.
    NonFinite,
    /// Capture time after the current time.
    Future,
    /// Same sequence number or capture time as the last fused measurement.
    Duplicate,
    /// Capture time before the last fused measurement's.
    OutOfOrder,
    /// Older than `max_latency`, or than the joint history covers.
    TooOld,
    /// Mahalanobis distance above the gate.
    Outlier,
}

/// What happened to the measurement given this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Event {
    /// No measurement this tick.
    #[default]
    None,
    /// Fused.
    Fused,
    /// Started (or restarted) the filter from it.
    Initialized,
    /// Rejected.
    Rejected(Rejection),
}

/// Counts since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Fused measurements.
    pub fused: u64,
    /// Filter (re)starts.
    pub restarts: u64,
    /// Rejections by reason: non-finite, future, duplicate, out of order, too old, outlier.
    pub rejected: [u64; 6],
    /// Measurements whose position was fused but whose orientation failed its gate.
    pub orientation_outliers: u64,
}

impl Counters {
    fn reject(&mut self, r: Rejection) {
        let i = match r {
            Rejection::NonFinite => 0,
            Rejection::Future => 1,
            Rejection::Duplicate => 2,
            Rejection::OutOfOrder => 3,
            Rejection::TooOld => 4,
            Rejection::Outlier => 5,
        };
        self.rejected[i] += 1;
    }
}

/// The innovation of the last processed (fused or gated) measurement.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Innovation {
    /// Capture time (s).
    pub capture_time: f64,
    /// Sequence number.
    pub seq: u64,
    /// Position innovation, base frame (m).
    pub position: Vector3<f64>,
    /// Orientation innovation `log(R_meas R̂ᵀ)`, base frame (rad).
    pub orientation: Vector3<f64>,
    /// Mahalanobis² of the position innovation.
    pub d2_position: f64,
    /// Mahalanobis² of the orientation innovation.
    pub d2_orientation: f64,
}

/// The estimator's output at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Time of the estimate (s).
    pub t: f64,
    /// Status.
    pub status: Status,
    /// Target position, base frame (m).
    pub position: Vector3<f64>,
    /// Target velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Target acceleration (m/s²) as the model predicts it (zero for constant velocity).
    pub acceleration: Vector3<f64>,
    /// Target orientation `R_bt` (identity without orientation estimation).
    pub rotation: Matrix3<f64>,
    /// Angular velocity, base frame (rad/s).
    pub angular_velocity: Vector3<f64>,
    /// Variances of position (m²), per base axis.
    pub position_var: Vector3<f64>,
    /// Variances of velocity (m²/s²).
    pub velocity_var: Vector3<f64>,
    /// Variances of the orientation error (rad²).
    pub orientation_var: Vector3<f64>,
    /// Variances of the angular velocity (rad²/s²).
    pub angular_velocity_var: Vector3<f64>,
    /// Time since the capture of the last fused measurement (s; infinite before the first).
    pub staleness: f64,
    /// Estimated ω per axis (rad/s) and ζ per axis, oscillator model only (zeros otherwise).
    pub oscillator: [[f64; 2]; 3],
    /// Innovation of the last processed measurement.
    pub innovation: Innovation,
    /// What happened to this tick's measurement.
    pub event: Event,
    /// Counters.
    pub counters: Counters,
}

impl Estimate {
    /// The estimated pose `T_bt`.
    pub fn pose(&self) -> Transform {
        Transform::new(self.rotation, self.position)
    }

    /// Whether the estimate can be used (initialised and not lost).
    pub fn is_valid(&self) -> bool {
        matches!(self.status, Status::Tracking | Status::Coasting)
    }
}

/// A predicted target sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TargetSample {
    /// Time (s).
    pub t: f64,
    /// Position (m).
    pub position: Vector3<f64>,
    /// Velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Acceleration (m/s²).
    pub acceleration: Vector3<f64>,
    /// Orientation `R_bt`.
    pub rotation: Matrix3<f64>,
    /// Angular velocity (rad/s).
    pub angular_velocity: Vector3<f64>,
}

/// A measurement already in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseObservation {
    /// Sequence number (strictly increasing; gaps are fine).
    pub seq: u64,
    /// Capture time (s), same clock as the estimator's.
    pub capture_time: f64,
    /// Target position, base frame (m).
    pub position: Vector3<f64>,
    /// Measurement variance per base axis (m²).
    pub position_var: Vector3<f64>,
    /// Target orientation `R_bt`, if measured.
    pub rotation: Option<Matrix3<f64>>,
}

/// Maximum state dimension of the per-axis filter.
const D: usize = 5;
type Vd = SVector<f64, D>;
type Md = SMatrix<f64, D, D>;

/// One axis's filter: state and covariance, only the first `dim` entries used.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Axis {
    x: Vd,
    p: Md,
}

/// The orientation filter: an error state on SO(3) (`r`, `w`, `p`), or, with a swing model, a
/// per-axis filter of the chart coordinates `φ` of `r = exp(φ) r_ref` (`chart`), from which
/// `r`, `w` and the diagonal of `p` are derived.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Orient {
    r: Matrix3<f64>,
    w: Vector3<f64>,
    p: SMatrix<f64, 6, 6>,
    r_ref: Matrix3<f64>,
    chart: [Axis; 3],
}

fn empty_axis() -> Axis {
    Axis {
        x: Vd::zeros(),
        p: Md::zeros(),
    }
}

/// An axis started at `x0` (variance `var0`) with the priors of `model`.
fn init_axis(model: &MotionModel, x0: f64, var0: f64, vel_std: f64, accel_std: f64) -> Axis {
    let mut ax = empty_axis();
    ax.x[0] = x0;
    ax.p[(0, 0)] = var0;
    ax.p[(1, 1)] = vel_std * vel_std;
    match *model {
        MotionModel::ConstantVelocity { .. } | MotionModel::Pendulum { .. } => {}
        MotionModel::Singer { .. } => ax.p[(2, 2)] = accel_std * accel_std,
        MotionModel::Oscillator {
            omega,
            zeta,
            omega_std,
            zeta_std,
            center_std,
            ..
        } => {
            ax.x[2] = x0;
            ax.p[(2, 2)] = center_std * center_std;
            ax.x[3] = omega * omega;
            ax.p[(3, 3)] = sq(2.0 * omega * omega_std);
            ax.x[4] = 2.0 * zeta * omega;
            ax.p[(4, 4)] = sq(2.0 * omega * zeta_std);
        }
    }
    ax
}

/// Scalar measurement `z = x[0] + noise(var)` fused into one axis (`n` used states).
fn fuse_axis(ax: &mut Axis, nu: f64, var: f64, n: usize, dynm: &Dyn) {
    let sk = ax.p[(0, 0)] + var;
    let gain: Vd = ax.p.column(0) / sk;
    ax.x += gain * nu;
    let p0 = ax.p.row(0).into_owned();
    ax.p -= gain * p0;
    ax.p = (ax.p + ax.p.transpose()) * 0.5;
    for i in n..D {
        ax.x[i] = 0.0;
    }
    dynm.clamp(&mut ax.x);
}

/// Left Jacobian of SO(3): `d/dt exp(φ) = [J_l(φ) φ̇]× exp(φ)`.
fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if t2 < 1e-8 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = crate::spatial::libm_sqrt(t2);
        let (st, ct) = (
            nalgebra::ComplexField::sin(t),
            nalgebra::ComplexField::cos(t),
        );
        ((1.0 - ct) / t2, (t - st) / (t2 * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Snapshot {
    t: f64,
    axes: [Axis; 3],
    orient: Orient,
    pend: Pend,
}

/// Model constants resolved once from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Dyn {
    dim: usize,
    kind: u8, // 0 CV, 1 Singer, 2 oscillator
    alpha: f64,
    qc: Vd,
    k_range: [f64; 2],
    b_max: f64,
}

impl Dyn {
    fn new(m: &MotionModel) -> Self {
        let mut qc = Vd::zeros();
        match *m {
            // The pendulum has its own state ([`Pend`]); the per-axis filters are unused.
            MotionModel::Pendulum { .. } => Self {
                dim: 2,
                kind: 3,
                alpha: 0.0,
                qc,
                k_range: [0.0; 2],
                b_max: 0.0,
            },
            MotionModel::ConstantVelocity { accel_psd } => {
                qc[1] = accel_psd;
                Self {
                    dim: 2,
                    kind: 0,
                    alpha: 0.0,
                    qc,
                    k_range: [0.0; 2],
                    b_max: 0.0,
                }
            }
            MotionModel::Singer { accel_std, tau } => {
                qc[2] = 2.0 * accel_std * accel_std / tau;
                Self {
                    dim: 3,
                    kind: 1,
                    alpha: 1.0 / tau,
                    qc,
                    k_range: [0.0; 2],
                    b_max: 0.0,
                }
            }
            MotionModel::Oscillator {
                accel_psd,
                omega,
                drift,
                omega_range,
                ..
            } => {
                qc[1] = accel_psd;
                qc[2] = drift[2] * drift[2];
                qc[3] = sq(2.0 * omega * drift[0]);
                qc[4] = sq(2.0 * omega * drift[1]);
                Self {
                    dim: 5,
                    kind: 2,
                    alpha: 0.0,
                    qc,
                    k_range: [
                        omega_range[0] * omega_range[0],
                        omega_range[1] * omega_range[1],
                    ],
                    b_max: 2.0 * omega_range[1],
                }
            }
        }
    }

    #[inline]
    fn deriv(&self, x: &Vd) -> Vd {
        let mut d = Vd::zeros();
        d[0] = x[1];
        match self.kind {
            0 => {}
            1 => {
                d[1] = x[2];
                d[2] = -self.alpha * x[2];
            }
            _ => d[1] = -x[3] * (x[0] - x[2]) - x[4] * x[1],
        }
        d
    }

    #[inline]
    fn accel(&self, x: &Vd) -> f64 {
        match self.kind {
            0 => 0.0,
            1 => x[2],
            _ => -x[3] * (x[0] - x[2]) - x[4] * x[1],
        }
    }

    #[inline]
    fn jacobian(&self, x: &Vd) -> Md {
        let mut a = Md::zeros();
        a[(0, 1)] = 1.0;
        match self.kind {
            0 => {}
            1 => {
                a[(1, 2)] = 1.0;
                a[(2, 2)] = -self.alpha;
            }
            _ => {
                a[(1, 0)] = -x[3];
                a[(1, 1)] = -x[4];
                a[(1, 2)] = x[3];
                a[(1, 3)] = -(x[0] - x[2]);
                a[(1, 4)] = -x[1];
            }
        }
        a
    }

    fn clamp(&self, x: &mut Vd) {
        if self.kind == 2 {
            x[3] = x[3].clamp(self.k_range[0], self.k_range[1]);
            x[4] = x[4].clamp(0.0, self.b_max);
        }
    }

    /// The mean after `dt`: RK4 in substeps of at most `max_sub` (exact for the linear models up
    /// to round-off), parameters clamped to their bounds.
    fn advance_mean(&self, x: &Vd, dt: f64, max_sub: f64) -> Vd {
        let mut x = rk4(x, dt, max_sub, |x| self.deriv(x));
        self.clamp(&mut x);
        x
    }

    /// Propagates one axis by `dt ≥ 0`.
    fn predict(&self, ax: &mut Axis, dt: f64, max_sub: f64) {
        if dt <= 0.0 {
            return;
        }
        let a = self.jacobian(&ax.x);
        ax.x = self.advance_mean(&ax.x, dt, max_sub);
        cov_step::<D, 3>(&a, &self.qc, dt, &mut ax.p);
    }

    /// Covariance discretisation over `dt`: `Φ = exp(AΔ)` by its 4th-order series and
    /// `Q = Q_c Δ + (A Q_c + Q_c Aᵀ) Δ²/2 + A Q_c Aᵀ Δ³/3` for diagonal `Q_c = diag(qc)`.
    #[cfg(any(feature = "std", test))]
    fn discretize(a: &Md, qc: &Vd, dt: f64) -> (Md, Md) {
        discretize_dense(a, qc, dt)
    }
}

/// `Φ = exp(AΔ)` (series: second order where ‖AΔ‖ < 1e-2, fourth otherwise) and
/// `Q = Q_c Δ + (A Q_c + Q_c Aᵀ) Δ²/2 + A Q_c Aᵀ Δ³/3` for diagonal `Q_c = diag(qc)`.
fn discretize_dense<const N: usize>(
    a: &SMatrix<f64, N, N>,
    qc: &SVector<f64, N>,
    dt: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
    type M<const N: usize> = SMatrix<f64, N, N>;
    {
        let ad = a * dt;
        let ad2 = ad * ad;
        // At control-rate steps ‖AΔ‖ is ~1e-2: the second-order series is then exact to ~1e-7
        // relative per step; longer steps (rewinds, gaps) take the fourth-order one.
        let phi = if ad.amax() < 1e-2 {
            M::<N>::identity() + ad + ad2 * 0.5
        } else {
            M::<N>::identity() + ad + ad2 * 0.5 + ad2 * ad * (1.0 / 6.0) + ad2 * ad2 * (1.0 / 24.0)
        };
        let qc = M::<N>::from_diagonal(qc);
        let aq = a * qc;
        let q = qc * dt
            + (aq + aq.transpose()) * (0.5 * dt * dt)
            + aq * a.transpose() * (dt * dt * dt / 3.0);
        (phi, q)
    }
}

/// The mean after `dt` by RK4 in substeps of at most `max_sub` (exact for the linear models up
/// to round-off).
fn rk4<const N: usize>(
    x: &SVector<f64, N>,
    dt: f64,
    max_sub: f64,
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    let n = substeps(dt, max_sub);
    let h = dt / n as f64;
    let mut x = *x;
    for _ in 0..n {
        let k1 = f(&x);
        let k2 = f(&(x + k1 * (0.5 * h)));
        let k3 = f(&(x + k2 * (0.5 * h)));
        let k4 = f(&(x + k3 * h));
        x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
    }
    x
}

/// `P ← Φ P Φᵀ + Q` over `dt` for a model whose `A` has non-zero rows only in `0..K`. At
/// control-rate steps (‖AΔ‖ < 1e-2), `Φ − I = E = AΔ + (AΔ)²/2` has them too (second order is
/// exact to ~1e-7 there) and `Φ P Φᵀ = P + [EP; 0] + [EP; 0]ᵀ + [[E P Eᵀ, 0], [0, 0]]`, a
/// fraction of the dense products; `Q` likewise. Longer steps take the dense series.
fn cov_step<const N: usize, const K: usize>(
    a: &SMatrix<f64, N, N>,
    qc: &SVector<f64, N>,
    dt: f64,
    p: &mut SMatrix<f64, N, N>,
) {
    let ad = a * dt;
    if ad.amax() >= 1e-2 {
        let (phi, q) = discretize_dense(a, qc, dt);
        let np = phi * *p * phi.transpose() + q;
        *p = (np + np.transpose()) * 0.5;
        return;
    }
    let ak: SMatrix<f64, K, N> = ad.fixed_rows::<K>(0).into_owned();
    let e: SMatrix<f64, K, N> = ak + ak.fixed_columns::<K>(0) * ak * 0.5;
    let w: SMatrix<f64, K, N> = e * *p;
    let mut aqc = ak;
    for c in 0..N {
        let q = qc[c];
        for r in 0..K {
            aqc[(r, c)] *= q;
        }
    }
    let top: SMatrix<f64, K, N> = w + aqc * (0.5 * dt);
    let corner: SMatrix<f64, K, K> = w * e.transpose() + aqc * ak.transpose() * (dt / 3.0);
    for c in 0..N {
        p[(c, c)] += qc[c] * dt;
    }
    for r in 0..K {
        for c in 0..N {
            p[(r, c)] += top[(r, c)];
            p[(c, r)] += top[(r, c)];
        }
        for c in 0..K {
            p[(r, c)] += corner[(r, c)];
        }
    }
    *p = (*p + p.transpose()) * 0.5;
}

/// State size of the pendulum model: `θx, θ̇x, θy, θ̇y, pivot (3), ℓ, k = ω², b = 2ζω`.
const PD: usize = 10;
type Vp = SVector<f64, PD>;
type Mp = SMatrix<f64, PD, PD>;

/// The pendulum filter's state.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pend {
    x: Vp,
    p: Mp,
}

/// The rope direction `d = R_x(θx) R_y(θy) (0, 0, −1)` and its first and second derivatives:
/// `[d, ∂x, ∂y, ∂xx, ∂xy, ∂yy]`.
fn rope(tx: f64, ty: f64) -> [Vector3<f64>; 6] {
    let (sx, cx) = crate::spatial::libm_sincos(tx);
    let (sy, cy) = crate::spatial::libm_sincos(ty);
    [
        Vector3::new(-sy, cy * sx, -cy * cx),
        Vector3::new(0.0, cy * cx, cy * sx),
        Vector3::new(-cy, -sy * sx, sy * cx),
        Vector3::new(0.0, -cy * sx, cy * cx),
        Vector3::new(0.0, -sy * cx, -sy * sx),
        Vector3::new(sy, -cy * sx, cy * cx),
    ]
}

/// Pendulum dynamics constants.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PendDyn {
    qc: Vp,
    k_range: [f64; 2],
    b_max: f64,
    omega: f64,
    omega_std: f64,
    zeta: f64,
    zeta_std: f64,
    length: f64,
    length_std: f64,
    angle_std: f64,
}

impl PendDyn {
    fn new(m: &MotionModel) -> Option<Self> {
        let MotionModel::Pendulum {
            ang_accel_psd,
            omega,
            omega_std,
            zeta,
            zeta_std,
            length_std,
            angle_std,
            drift,
            omega_range,
            gravity,
        } = *m
        else {
            return None;
        };
        let mut qc = Vp::zeros();
        qc[1] = ang_accel_psd;
        qc[3] = ang_accel_psd;
        for k in 4..7 {
            qc[k] = drift[0] * drift[0];
        }
        qc[7] = drift[0] * drift[0];
        qc[8] = sq(2.0 * omega * drift[1]);
        qc[9] = sq(2.0 * omega * drift[2]);
        Some(Self {
            qc,
            k_range: [sq(omega_range[0]), sq(omega_range[1])],
            b_max: 2.0 * omega_range[1],
            omega,
            omega_std,
            zeta,
            zeta_std,
            length: gravity / (omega * omega),
            length_std,
            angle_std,
        })
    }

    #[inline]
    fn deriv(x: &Vp) -> Vp {
        let mut d = Vp::zeros();
        d[0] = x[1];
        d[1] = -x[8] * nalgebra::ComplexField::sin(x[0]) - x[9] * x[1];
        d[2] = x[3];
        d[3] = -x[8] * nalgebra::ComplexField::sin(x[2]) - x[9] * x[3];
        d
    }

    fn jacobian(x: &Vp) -> Mp {
        let mut a = Mp::zeros();
        let (sx, cx) = crate::spatial::libm_sincos(x[0]);
        let (sy, cy) = crate::spatial::libm_sincos(x[2]);
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -x[8] * cx;
        a[(1, 1)] = -x[9];
        a[(1, 8)] = -sx;
        a[(1, 9)] = -x[1];
        a[(2, 3)] = 1.0;
        a[(3, 2)] = -x[8] * cy;
        a[(3, 3)] = -x[9];
        a[(3, 8)] = -sy;
        a[(3, 9)] = -x[3];
        a
    }

    fn clamp(&self, x: &mut Vp) {
        x[7] = x[7].max(0.05);
        x[8] = x[8].clamp(self.k_range[0], self.k_range[1]);
        x[9] = x[9].clamp(0.0, self.b_max);
    }

    fn advance_mean(&self, x: &Vp, dt: f64, max_sub: f64) -> Vp {
        let mut x = rk4(x, dt, max_sub, Self::deriv);
        self.clamp(&mut x);
        x
    }

    fn predict(&self, s: &mut Pend, dt: f64, max_sub: f64) {
        if dt <= 0.0 {
            return;
        }
        let a = Self::jacobian(&s.x);
        s.x = self.advance_mean(&s.x, dt, max_sub);
        cov_step::<PD, 4>(&a, &self.qc, dt, &mut s.p);
    }

    /// Position, velocity, acceleration of the point.
    fn kinematics(x: &Vp) -> [Vector3<f64>; 3] {
        let [d, dx, dy, dxx, dxy, dyy] = rope(x[0], x[2]);
        let l = x[7];
        let (wx, wy) = (x[1], x[3]);
        let ax = -x[8] * nalgebra::ComplexField::sin(x[0]) - x[9] * wx;
        let ay = -x[8] * nalgebra::ComplexField::sin(x[2]) - x[9] * wy;
        let c = Vector3::new(x[4], x[5], x[6]);
        [
            c + d * l,
            (dx * wx + dy * wy) * l,
            (dx * ax + dy * ay + dxx * (wx * wx) + dxy * (2.0 * wx * wy) + dyy * (wy * wy)) * l,
        ]
    }

    /// Measurement Jacobian `∂p/∂x` (3×10).
    fn h(x: &Vp) -> SMatrix<f64, 3, PD> {
        let [d, dx, dy, ..] = rope(x[0], x[2]);
        let l = x[7];
        let mut h = SMatrix::<f64, 3, PD>::zeros();
        for r in 0..3 {
            h[(r, 0)] = dx[r] * l;
            h[(r, 2)] = dy[r] * l;
            h[(r, 4 + r)] = 1.0;
            h[(r, 7)] = d[r];
        }
        h
    }

    /// The prior at a first measurement `p0` (variance `var`): hanging straight down at rest
    /// from a pivot `ℓ₀` above, with the angles' and the distance's uncertainty carried into the
    /// pivot so that the prior predicts `p0` exactly (correlated).
    fn start(&self, p0: &Vector3<f64>, var: &Vector3<f64>, vel_std: f64) -> Pend {
        let l = self.length;
        let mut x = Vp::zeros();
        x[4] = p0.x;
        x[5] = p0.y;
        x[6] = p0.z + l;
        x[7] = l;
        x[8] = self.omega * self.omega;
        x[9] = 2.0 * self.zeta * self.omega;
        // Free variables: θx, θ̇x, θy, θ̇y, ℓ, k, b, and the measurement noise; the pivot is
        // p0 − ℓ d(θ) + noise, linearised at θ = 0 (d = −z, ∂d/∂θx = y, ∂d/∂θy = −x).
        let mut j = SMatrix::<f64, PD, 10>::zeros();
        let mut sig = SVector::<f64, 10>::zeros();
        let w_std = vel_std / l;
        let (as_, ls) = (self.angle_std, self.length_std);
        j[(0, 0)] = 1.0;
        sig[0] = as_;
        j[(1, 1)] = 1.0;
        sig[1] = w_std;
        j[(2, 2)] = 1.0;
        sig[2] = as_;
        j[(3, 3)] = 1.0;
        sig[3] = w_std;
        j[(7, 4)] = 1.0;
        sig[4] = ls;
        j[(8, 5)] = 1.0;
        sig[5] = 2.0 * self.omega * self.omega_std;
        j[(9, 6)] = 1.0;
        sig[6] = 2.0 * self.omega * self.zeta_std;
        // pivot = p0 − ℓ d(θ): ∂/∂θx = −ℓ (0, 1, 0), ∂/∂θy = −ℓ (−1, 0, 0), ∂/∂ℓ = −d = (0, 0, 1).
        j[(5, 0)] = -l;
        j[(4, 2)] = l;
        j[(6, 4)] = 1.0;
        for r in 0..3 {
            j[(4 + r, 7 + r)] = 1.0;
            sig[7 + r] = crate::spatial::libm_sqrt(var[r]);
        }
        let js = j * SMatrix::<f64, 10, 10>::from_diagonal(&sig);
        Pend {
            x,
            p: js * js.transpose(),
        }
    }
}

impl Orient {
    fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            w: Vector3::zeros(),
            p: SMatrix::zeros(),
            r_ref: Matrix3::identity(),
            chart: [empty_axis(); 3],
        }
    }

    fn start(o: &OrientationConfig, r: &Matrix3<f64>) -> Self {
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

    fn phi(&self) -> Vector3<f64> {
        Vector3::new(self.chart[0].x[0], self.chart[1].x[0], self.chart[2].x[0])
    }

    /// Chart mode: `r`, `w` and the diagonal of `p` from the chart axes.
    fn sync(&mut self) {
        let phi = self.phi();
        let phid = Vector3::new(self.chart[0].x[1], self.chart[1].x[1], self.chart[2].x[1]);
        self.r = rotation_exp(&phi) * self.r_ref;
        self.w = so3_left_jacobian(&phi) * phid;
        for k in 0..3 {
            self.p[(k, k)] = self.chart[k].p[(0, 0)];
            self.p[(k + 3, k + 3)] = self.chart[k].p[(1, 1)];
        }
    }

    /// Chart mode: moves the reference onto the estimated centre (oscillator) or the current
    /// orientation (other models) once it is more than 0.3 rad away, shifting the coordinates to
    /// first order.
    fn recenter(&mut self, dynm: &Dyn) {
        let c = if dynm.kind == 2 {
            Vector3::new(self.chart[0].x[2], self.chart[1].x[2], self.chart[2].x[2])
        } else {
            self.phi()
        };
        if c.norm() <= 0.3 {
            return;
        }
        self.r_ref = rotation_exp(&c) * self.r_ref;
        for k in 0..3 {
            self.chart[k].x[0] -= c[k];
            if dynm.kind == 2 {
                self.chart[k].x[2] -= c[k];
            }
        }
        self.sync();
    }

    fn predict(&mut self, dt: f64, psd: f64) {
        if dt <= 0.0 {
            return;
        }
        self.r = rotation_exp(&(self.w * dt)) * self.r;
        let mut a = SMatrix::<f64, 6, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&self.w));
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        let ad = a * dt;
        let phi = SMatrix::<f64, 6, 6>::identity() + ad + ad * ad * 0.5;
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        let (q11, q12, q22) = (psd * dt * dt * dt / 3.0, psd * dt * dt * 0.5, psd * dt);
        for k in 0..3 {
            q[(k, k)] = q11;
            q[(k, k + 3)] = q12;
            q[(k + 3, k)] = q12;
            q[(k + 3, k + 3)] = q22;
        }
        let p = phi * self.p * phi.transpose() + q;
        self.p = (p + p.transpose()) * 0.5;
    }
}

/// The latency-compensating target estimator on base-frame measurements. Allocation-free;
/// `Copy`, so a caller can snapshot it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetEstimator {
    cfg: VsdcConfig,
    dynm: Dyn,
    odyn: Option<Dyn>,
    pdyn: Option<PendDyn>,
    anchor: Option<Snapshot>,
    now: Snapshot,
    status: Status,
    last_seq: Option<u64>,
    innovation: Innovation,
    event: Event,
    counters: Counters,
    outliers: u32,
    rot_outliers: u32,
}

impl TargetEstimator {
    /// Builds an estimator; the configuration is validated.
    pub fn new(cfg: VsdcConfig) -> Result<Self, VsdcError> {
        cfg.validate()?;
        let axis = Axis {
            x: Vd::zeros(),
            p: Md::zeros(),
        };
        Ok(Self {
            cfg,
            dynm: Dyn::new(&cfg.model),
            odyn: cfg.orientation.and_then(|o| o.swing).map(|m| Dyn::new(&m)),
            pdyn: PendDyn::new(&cfg.model),
            anchor: None,
            now: Snapshot {
                t: f64::NEG_INFINITY,
                axes: [axis; 3],
                orient: Orient::identity(),
                pend: Pend {
                    x: Vp::zeros(),
                    p: Mp::zeros(),
                },
            },
            status: Status::Uninitialized,
            last_seq: None,
            innovation: Innovation::default(),
            event: Event::None,
            counters: Counters::default(),
            outliers: 0,
            rot_outliers: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &VsdcConfig {
        &self.cfg
    }

    /// Forgets every measurement (counters are kept).
    pub fn reset(&mut self) {
        self.anchor = None;
        self.status = Status::Uninitialized;
        self.outliers = 0;
        self.rot_outliers = 0;
        self.last_seq = None;
    }

    /// Advances the estimate to time `t` (s). Call once per control tick, before
    /// [`Self::update`] for a measurement that arrived this tick. A `t` earlier than the current
    /// time, or not finite, is ignored. Clears the tick's [`Estimate::event`].
    pub fn predict(&mut self, t: f64) {
        self.event = Event::None;
        if !t.is_finite() {
            return;
        }
        if self.anchor.is_none() {
            self.now.t = t;
            return;
        }
        let dt = t - self.now.t;
        if dt > 0.0 {
            self.propagate_now(dt);
            self.now.t = t;
        }
        self.refresh_status();
    }

    fn propagate(&self, s: &mut Snapshot, dt: f64) {
        match &self.pdyn {
            Some(pd) => pd.predict(&mut s.pend, dt, self.cfg.max_substep),
            None => {
                for ax in s.axes.iter_mut() {
                    self.dynm.predict(ax, dt, self.cfg.max_substep);
                }
            }
        }
        if let Some(o) = &self.cfg.orientation {
            match &self.odyn {
                Some(od) => {
                    for ax in s.orient.chart.iter_mut() {
                        od.predict(ax, dt, self.cfg.max_substep);
                    }
                    s.orient.sync();
                }
                None => s.orient.predict(dt, o.ang_accel_psd),
            }
        }
        s.t += dt;
    }

    fn propagate_now(&mut self, dt: f64) {
        let mut s = self.now;
        self.propagate(&mut s, dt);
        self.now = s;
    }

    fn refresh_status(&mut self) {
        if let Some(a) = &self.anchor {
            let age = self.now.t - a.t;
            self.status = if age > self.cfg.restart_after {
                Status::Lost
            } else if age > self.cfg.stale_after {
                Status::Coasting
            } else {
                Status::Tracking
            };
        }
    }

    /// Checks a measurement against the clock and the last fused one.
    fn screen(&self, obs: &BaseObservation) -> Result<(), Rejection> {
        let finite = obs.capture_time.is_finite()
            && obs.position.iter().all(|v| v.is_finite())
            && obs.position_var.iter().all(|v| v.is_finite() && *v > 0.0)
            && obs.rotation.is_none_or(|r| r.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if obs.capture_time > self.now.t + self.cfg.future_tolerance {
            return Err(Rejection::Future);
        }
        if self.now.t - obs.capture_time > self.cfg.max_latency {
            return Err(Rejection::TooOld);
        }
        if let Some(a) = &self.anchor {
            if self.last_seq == Some(obs.seq) || obs.capture_time == a.t {
                return Err(Rejection::Duplicate);
            }
            if obs.capture_time < a.t || self.last_seq.is_some_and(|s| obs.seq < s) {
                return Err(Rejection::OutOfOrder);
            }
        }
        Ok(())
    }

    /// Fuses a base-frame measurement taken at `obs.capture_time` and re-propagates to the
    /// current time (call [`Self::predict`] for the current tick first). Returns what happened,
    /// which is also in [`Estimate::event`].
    pub fn update(&mut self, obs: &BaseObservation) -> Event {
        let ev = self.update_inner(obs);
        self.event = ev;
        if let Event::Rejected(r) = ev {
            self.counters.reject(r);
        }
        self.refresh_status();
        ev
    }

    fn update_inner(&mut self, obs: &BaseObservation) -> Event {
        if let Err(r) = self.screen(obs) {
            return Event::Rejected(r);
        }
        let restart = match &self.anchor {
            None => true,
            Some(a) => {
                obs.capture_time - a.t > self.cfg.restart_after
                    || self.outliers >= self.cfg.max_outliers
            }
        };
        if restart {
            self.initialize(obs);
            return Event::Initialized;
        }
        let Some(anchor) = self.anchor else {
            return Event::None;
        };
        let mut s = anchor;
        self.propagate(&mut s, obs.capture_time - anchor.t);
        s.t = obs.capture_time;
        // Innovations and gates.
        let mut nu = Vector3::zeros();
        let mut d2 = 0.0;
        // Pendulum: the full 3×3 innovation covariance and the Kalman gain (10×3).
        let mut pend_gain: Option<(SMatrix<f64, PD, 3>, SMatrix<f64, 3, PD>)> = None;
        if self.pdyn.is_some() {
            let hx = PendDyn::h(&s.pend.x);
            nu = obs.position - PendDyn::kinematics(&s.pend.x)[0];
            let ph = s.pend.p * hx.transpose();
            let sm = hx * ph + Matrix3::from_diagonal(&obs.position_var);
            let si = sm.try_inverse().unwrap_or_else(Matrix3::zeros);
            d2 = (nu.transpose() * si * nu)[0];
            pend_gain = Some((ph * si, hx));
        } else {
            for k in 0..3 {
                nu[k] = obs.position[k] - s.axes[k].x[0];
                d2 += nu[k] * nu[k] / (s.axes[k].p[(0, 0)] + obs.position_var[k]);
            }
        }
        let (mut rnu, mut rd2, mut s_inv) = (Vector3::zeros(), 0.0, Matrix3::zeros());
        let orient_cfg = self.cfg.orientation;
        let use_rot = match (orient_cfg, obs.rotation) {
            (Some(o), Some(rm)) => {
                let r2 = o.meas_std * o.meas_std;
                if self.odyn.is_some() {
                    // Chart coordinates of the measurement, against the chart estimate.
                    let phi_m = rotation_log(&(rm * s.orient.r_ref.transpose()));
                    rnu = phi_m - s.orient.phi();
                    for k in 0..3 {
                        rd2 += rnu[k] * rnu[k] / (s.orient.chart[k].p[(0, 0)] + r2);
                    }
                } else {
                    rnu = rotation_log(&(rm * s.orient.r.transpose()));
                    let sm =
                        s.orient.p.fixed_view::<3, 3>(0, 0).into_owned() + Matrix3::identity() * r2;
                    s_inv = sm.try_inverse().unwrap_or_else(Matrix3::zeros);
                    rd2 = (rnu.transpose() * s_inv * rnu)[0];
                }
                true
            }
            _ => false,
        };
        self.innovation = Innovation {
            capture_time: obs.capture_time,
            seq: obs.seq,
            position: nu,
            orientation: rnu,
            d2_position: d2,
            d2_orientation: rd2,
        };
        if d2 > self.cfg.gate {
            self.outliers += 1;
            return Event::Rejected(Rejection::Outlier);
        }
        self.outliers = 0;
        // The orientation is gated on its own: a bad orientation does not cost the position.
        let mut use_rot = use_rot;
        let mut restart_rot = false;
        if use_rot && orient_cfg.is_some_and(|o| rd2 > o.gate) {
            self.counters.orientation_outliers += 1;
            self.rot_outliers += 1;
            use_rot = false;
            restart_rot = self.rot_outliers >= self.cfg.max_outliers;
        } else if use_rot {
            self.rot_outliers = 0;
        }
        if restart_rot {
            if let (Some(o), Some(r)) = (orient_cfg, obs.rotation) {
                s.orient = Orient::start(&o, &r);
                self.rot_outliers = 0;
            }
        }
        if let (Some((gain, hx)), Some(pd)) = (pend_gain, &self.pdyn) {
            s.pend.x += gain * nu;
            pd.clamp(&mut s.pend.x);
            // Joseph form: stays positive semi-definite through the strongly correlated prior.
            let ikh = Mp::identity() - gain * hx;
            let r = Matrix3::from_diagonal(&obs.position_var);
            let p = ikh * s.pend.p * ikh.transpose() + gain * r * gain.transpose();
            s.pend.p = (p + p.transpose()) * 0.5;
        } else {
            let n = self.dynm.dim;
            for k in 0..3 {
                fuse_axis(&mut s.axes[k], nu[k], obs.position_var[k], n, &self.dynm);
            }
        }
        if let (true, Some(od), Some(o)) = (use_rot, &self.odyn, &orient_cfg) {
            let r2 = o.meas_std * o.meas_std;
            for k in 0..3 {
                fuse_axis(&mut s.orient.chart[k], rnu[k], r2, od.dim, od);
            }
            s.orient.sync();
            s.orient.recenter(od);
        } else if use_rot {
            let o = &mut s.orient;
            let ph: SMatrix<f64, 6, 3> = o.p.fixed_view::<6, 3>(0, 0).into_owned();
            let gain = ph * s_inv;
            let dx = gain * rnu;
            o.r = rotation_exp(&Vector3::new(dx[0], dx[1], dx[2])) * o.r;
            o.w += Vector3::new(dx[3], dx[4], dx[5]);
            let hp: SMatrix<f64, 3, 6> = o.p.fixed_view::<3, 6>(0, 0).into_owned();
            o.p -= gain * hp;
            o.p = (o.p + o.p.transpose()) * 0.5;
        }
        self.anchor = Some(s);
        self.last_seq = Some(obs.seq);
        let now_t = self.now.t.max(obs.capture_time);
        self.propagate(&mut s, now_t - obs.capture_time);
        s.t = now_t;
        self.now = s;
        self.counters.fused += 1;
        Event::Fused
    }

    fn initialize(&mut self, obs: &BaseObservation) {
        let cfg = &self.cfg;
        let axes: [Axis; 3] = core::array::from_fn(|k| {
            init_axis(
                &cfg.model,
                obs.position[k],
                obs.position_var[k],
                cfg.init_vel_std,
                cfg.init_accel_std,
            )
        });
        let orient = match (cfg.orientation, obs.rotation) {
            (Some(o), Some(r)) => Orient::start(&o, &r),
            _ => Orient::identity(),
        };
        let pend = match &self.pdyn {
            Some(pd) => pd.start(&obs.position, &obs.position_var, cfg.init_vel_std),
            None => Pend {
                x: Vp::zeros(),
                p: Mp::zeros(),
            },
        };
        let s = Snapshot {
            t: obs.capture_time,
            axes,
            orient,
            pend,
        };
        self.anchor = Some(s);
        self.last_seq = Some(obs.seq);
        self.outliers = 0;
        self.rot_outliers = 0;
        self.innovation = Innovation {
            capture_time: obs.capture_time,
            seq: obs.seq,
            ..Innovation::default()
        };
        let mut now = s;
        let now_t = self.now.t.max(obs.capture_time);
        self.propagate(&mut now, now_t - obs.capture_time);
        now.t = now_t;
        self.now = now;
        self.counters.restarts += 1;
        self.counters.fused += 1;
    }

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
            staleness: self.anchor.map_or(f64::INFINITY, |a| s.t - a.t),
            oscillator: [[0.0; 2]; 3],
            innovation: self.innovation,
            event: self.event,
            counters: self.counters,
        };
        if self.pdyn.is_some() {
            let x = &s.pend.x;
            let [p, v, a] = PendDyn::kinematics(x);
            e.position = p;
            e.velocity = v;
            e.acceleration = a;
            let hx = PendDyn::h(x);
            let pp = hx * s.pend.p * hx.transpose();
            // Velocity variance from the angular rates' (first order).
            let [_, dx, dy, ..] = rope(x[0], x[2]);
            let l2 = x[7] * x[7];
            let w = crate::spatial::libm_sqrt(x[8].max(0.0));
            for k in 0..3 {
                e.position_var[k] = pp[(k, k)];
                e.velocity_var[k] =
                    l2 * (dx[k] * dx[k] * s.pend.p[(1, 1)] + dy[k] * dy[k] * s.pend.p[(3, 3)]);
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
            if self.dynm.kind == 2 {
                let w = crate::spatial::libm_sqrt(ax.x[3].max(0.0));
                e.oscillator[k] = [w, if w > 0.0 { ax.x[4] / (2.0 * w) } else { 0.0 }];
            }
        }
        e
    }

    /// Fills `out[i]` with the predicted target at `now + i·dt` (mean only; the blind reckoning
    /// over the next vision period the optimal law plans against). `out[0]` is the current
    /// estimate. Does nothing before the first measurement.
    pub fn predict_trajectory(&self, dt: f64, out: &mut [TargetSample]) {
        if self.anchor.is_none() || !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let mut x = [self.now.axes[0].x, self.now.axes[1].x, self.now.axes[2].x];
        let mut xp = self.now.pend.x;
        let mut orient = self.now.orient;
        let step = rotation_exp(&(orient.w * dt));
        for (i, o) in out.iter_mut().enumerate() {
            if i > 0 {
                match &self.pdyn {
                    Some(pd) => xp = pd.advance_mean(&xp, dt, self.cfg.max_substep),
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
            }
            let (r, w) = (orient.r, orient.w);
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

/// Where the camera is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraMount {
    /// On the robot: `mount` is the camera pose in `frame` (e.g. the tool or flange frame).
    EyeInHand {
        /// The robot frame the camera is fixed to.
        frame: FrameId,
        /// Camera pose in that frame.
        mount: Transform,
    },
    /// Fixed in the cell: the camera pose in the base frame.
    Fixed(Transform),
}

/// A measurement as a camera delivers it: the target pose in the camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraObservation {
    /// Sequence number of the capture.
    pub seq: u64,
    /// Capture time (s), on the controller's clock.
    pub capture_time: f64,
    /// Target position in the camera frame (m).
    pub position: Vector3<f64>,
    /// Target orientation in the camera frame `R_ct`, if measured.
    pub rotation: Option<Matrix3<f64>>,
}

/// The eye-in-hand VSDC: a [`TargetEstimator`] plus a ring buffer of the last `H` joint states,
/// so each camera-frame measurement is moved to the base frame with the camera pose at its
/// capture time (joint states linearly interpolated between ticks). With the default `H = 256`
/// and a 1 kHz loop the history covers 255 ms of latency.
#[derive(Clone, Copy, Debug)]
pub struct Vsdc<const N: usize, const H: usize = 256> {
    est: TargetEstimator,
    mount: CameraMount,
    times: [f64; H],
    qs: [SVector<f64, N>; H],
    head: usize,
    len: usize,
}

impl<const N: usize, const H: usize> Vsdc<N, H> {
    /// Builds the estimator. `H` must be at least 2.
    pub fn new(cfg: VsdcConfig, mount: CameraMount) -> Result<Self, VsdcError> {
        check(H >= 2, "H", "history capacity must be >= 2")?;
        check(
            match &mount {
                CameraMount::EyeInHand { mount, .. } => mount.is_finite(),
                CameraMount::Fixed(t) => t.is_finite(),
            },
            "mount",
            "must be finite",
        )?;
        Ok(Self {
            est: TargetEstimator::new(cfg)?,
            mount,
            times: [f64::NEG_INFINITY; H],
            qs: [SVector::zeros(); H],
            head: 0,
            len: 0,
        })
    }

    /// The inner estimator.
    pub fn estimator(&self) -> &TargetEstimator {
        &self.est
    }

    /// Forgets measurements and the joint history.
    pub fn reset(&mut self) {
        self.est.reset();
        self.len = 0;
    }

    /// One control tick at time `t` with measured joint positions `q` (the model's coordinates)
    /// and, when one arrived, a measurement. Returns the estimate at `t`.
    pub fn step(
        &mut self,
        model: &Model<N>,
        data: &mut Data<N>,
        t: f64,
        q: &SVector<f64, N>,
        obs: Option<&CameraObservation>,
    ) -> Estimate {
        self.record(t, q);
        self.est.predict(t);
        if let Some(o) = obs {
            match self.to_base(model, data, o) {
                Ok(b) => {
                    self.est.update(&b);
                }
                Err(r) => {
                    self.est.event = Event::Rejected(r);
                    self.est.counters.reject(r);
                }
            }
        }
        self.est.estimate()
    }

    /// Pushes a joint state into the history (non-finite or non-increasing times are skipped).
    pub fn record(&mut self, t: f64, q: &SVector<f64, N>) {
        if !t.is_finite() || !q.iter().all(|v| v.is_finite()) {
            return;
        }
        if self.len > 0 && t <= self.times[(self.head + H - 1) % H] {
            return;
        }
        self.times[self.head] = t;
        self.qs[self.head] = *q;
        self.head = (self.head + 1) % H;
        self.len = (self.len + 1).min(H);
    }

    /// Joint state at time `t`, interpolated from the history.
    pub fn joints_at(&self, t: f64) -> Option<SVector<f64, N>> {
        if self.len == 0 || !t.is_finite() {
            return None;
        }
        let idx = |k: usize| (self.head + H - self.len + k) % H; // k = 0 oldest
        let (first, last) = (idx(0), idx(self.len - 1));
        if t < self.times[first] || t > self.times[last] + 1e-9 {
            return None;
        }
        if t >= self.times[last] {
            return Some(self.qs[last]);
        }
        // Binary search for the last sample with time ≤ t.
        let (mut lo, mut hi) = (0usize, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.times[idx(mid)] <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (a, b) = (idx(lo), idx(hi));
        let s = (t - self.times[a]) / (self.times[b] - self.times[a]);
        Some(self.qs[a] + (self.qs[b] - self.qs[a]) * s)
    }

    /// Camera pose in the base frame at time `t` (from the joint history for an eye-in-hand
    /// camera).
    pub fn camera_pose_at(
        &self,
        model: &Model<N>,
        data: &mut Data<N>,
        t: f64,
    ) -> Option<Transform> {
        match &self.mount {
            CameraMount::Fixed(p) => Some(*p),
            CameraMount::EyeInHand { frame, mount } => {
                let q = self.joints_at(t)?;
                forward_kinematics(model, data, &q);
                Some(frame_pose(model, data, *frame).compose(mount))
            }
        }
    }

    /// Moves a camera-frame measurement to the base frame at its capture time.
    pub fn to_base(
        &self,
        model: &Model<N>,
        data: &mut Data<N>,
        obs: &CameraObservation,
    ) -> Result<BaseObservation, Rejection> {
        let finite = obs.capture_time.is_finite()
            && obs.position.iter().all(|v| v.is_finite())
            && obs.rotation.is_none_or(|r| r.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(Rejection::NonFinite);
        }
        if obs.capture_time > self.est.now.t + self.est.cfg.future_tolerance {
            return Err(Rejection::Future);
        }
        let t_bc = self
            .camera_pose_at(model, data, obs.capture_time)
            .ok_or(Rejection::TooOld)?;
        let s = &self.est.cfg.meas_pos_std;
        let cov_c = Matrix3::from_diagonal(&Vector3::new(s[0] * s[0], s[1] * s[1], s[2] * s[2]));
        let cov_b = t_bc.rot * cov_c * t_bc.rot.transpose();
        Ok(BaseObservation {
            seq: obs.seq,
            capture_time: obs.capture_time,
            position: t_bc.transform_point(&obs.position),
            position_var: Vector3::new(cov_b[(0, 0)], cov_b[(1, 1)], cov_b[(2, 2)]),
            rotation: obs.rotation.map(|r| t_bc.rot * r),
        })
    }
}

#[inline]
pub(crate) fn sq(x: f64) -> f64 {
    x * x
}

/// Number of substeps of at most `max_sub` covering `dt` (≥ 1; `dt/max_sub` is small and finite).
#[inline]
fn substeps(dt: f64, max_sub: f64) -> usize {
    let r = (dt / max_sub).min(1.0e6);
    let n = r as usize;
    if (n as f64) < r {
        n + 1
    } else {
        n.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The structured control-rate covariance step equals the dense `Φ P Φᵀ + Q` for every
    /// model (to the truncation of the series at ‖AΔ‖ < 1e-2).
    #[test]
    fn structured_covariance_step_matches_the_dense_one() {
        for m in [
            MotionModel::ConstantVelocity { accel_psd: 0.3 },
            MotionModel::Singer {
                accel_std: 2.0,
                tau: 0.4,
            },
            MotionModel::PENDULUM,
        ] {
            let d = Dyn::new(&m);
            let mut ax = init_axis(&m, 0.2, 1e-4, 0.5, 2.0);
            ax.x[1] = 0.3;
            if d.kind == 2 {
                ax.x[2] = 0.1;
            }
            for i in 0..D {
                for j in 0..D {
                    ax.p[(i, j)] +=
                        1e-5 * ((i * 3 + j * 5) % 7) as f64 * if i == j { 3.0 } else { 0.1 };
                }
            }
            ax.p = (ax.p + ax.p.transpose()) * 0.5;
            let dt = 1e-3;
            let a = d.jacobian(&ax.x);
            let (phi, q) = Dyn::discretize(&a, &d.qc, dt);
            let dense = phi * ax.p * phi.transpose() + q;
            let mut fast = ax;
            d.predict(&mut fast, dt, 0.005);
            let err = (fast.p - dense).amax() / dense.amax();
            assert!(err < 1e-6, "{m:?}: relative difference {err:e}");
        }
    }

    fn pendulum_state() -> (PendDyn, Pend) {
        let pd = PendDyn::new(&MotionModel::HANGING).unwrap();
        let mut s = pd.start(&Vector3::new(1.2, 0.1, 1.2), &Vector3::repeat(1e-6), 1.0);
        s.x[0] = 0.25;
        s.x[1] = -0.4;
        s.x[2] = -0.1;
        s.x[3] = 0.2;
        (pd, s)
    }

    #[test]
    fn pendulum_covariance_step_matches_the_dense_one() {
        let (pd, mut s) = pendulum_state();
        let dt = 1e-3;
        let a = PendDyn::jacobian(&s.x);
        let (phi, q) = discretize_dense(&a, &pd.qc, dt);
        let dense = phi * s.p * phi.transpose() + q;
        pd.predict(&mut s, dt, 0.005);
        let err = (s.p - dense).amax() / dense.amax();
        assert!(err < 1e-6, "relative difference {err:e}");
    }

    #[test]
    fn pendulum_kinematics_are_the_derivatives_of_the_motion() {
        // Velocity and acceleration of the measured point against central differences of the
        // position along the model's own motion, and the measurement Jacobian against
        // differences of the position in each state.
        let (_, s) = pendulum_state();
        let h = 1e-4;
        // Forwards and backwards along the model's own motion (one RK4 step of ±h).
        let at = |dt: f64| PendDyn::kinematics(&rk4(&s.x, dt, 1.0, PendDyn::deriv));
        let [p0, v0, a0] = PendDyn::kinematics(&s.x);
        let (pp, pm) = (at(h), at(-h));
        let v_fd = (pp[0] - pm[0]) / (2.0 * h);
        let a_fd = (pp[0] - p0 * 2.0 + pm[0]) / (h * h);
        assert!((v_fd - v0).norm() < 1e-6, "{v_fd} vs {v0}");
        assert!((a_fd - a0).norm() < 1e-4, "{a_fd} vs {a0}");
        assert!(((pp[1] - pm[1]) / (2.0 * h) - a0).norm() < 1e-6);
        let hx = PendDyn::h(&s.x);
        for k in 0..PD {
            let mut xp = s.x;
            let mut xm = s.x;
            xp[k] += 1e-6;
            xm[k] -= 1e-6;
            let d = (PendDyn::kinematics(&xp)[0] - PendDyn::kinematics(&xm)[0]) / 2e-6;
            for r in 0..3 {
                assert!(
                    (d[r] - hx[(r, k)]).abs() < 1e-7,
                    "∂p{r}/∂x{k}: {} vs {}",
                    d[r],
                    hx[(r, k)]
                );
            }
        }
    }
}
