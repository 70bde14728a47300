//! What the estimator reports: status, events, counters, the estimate, predicted samples, and
//! the base-frame measurement it fuses.

use nalgebra::{Matrix3, Vector3};

use crate::spatial::Transform;

/// Where the estimator stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Status {
    /// No measurement fused yet (or restarting): the estimate is not valid.
    #[default]
    Uninitialized,
    /// Measurements arrive; the estimate is current.
    Tracking,
    /// No measurement fused for longer than `stale_after` (since its arrival): predicting
    /// blind.
    Coasting,
    /// The last fused measurement was captured longer than `restart_after` ago: the estimate
    /// is unreliable and the next measurement restarts the filter.
    Lost,
}

/// Why a measurement was not fused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// A NaN or infinite value, or a position covariance that is not symmetric positive
    /// definite.
    NonFinite,
    /// Capture time after the current time.
    Future,
    /// Same sequence number or capture time as its source's last fused measurement.
    Duplicate,
    /// Capture time before the last fused measurement's.
    OutOfOrder,
    /// Older than `max_latency`, or than the joint history covers.
    TooOld,
    /// Mahalanobis distance above the gate.
    Outlier,
    /// The rotation is not one: not orthonormal within `rotation_tolerance`, or a reflection.
    BadRotation,
    /// The position is beyond the camera's working range (`max_range`).
    OutOfRange,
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
    /// Not given to the estimator yet: it arrived on a tick whose joint data was bad, and is
    /// kept for the next tick with good joint data (the controller's intake).
    Deferred,
}

/// Counts since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Fused measurements.
    pub fused: u64,
    /// Filter (re)starts.
    pub restarts: u64,
    /// Rejections by reason: non-finite, future, duplicate, out of order, too old, outlier, bad
    /// rotation, out of range ([`Rejection`] in declaration order).
    pub rejected: [u64; 8],
    /// Restarts on a change of the target's motion (the maneuver test,
    /// [`crate::vsdc::VsdcConfig::maneuver_window`]); also counted in `restarts`.
    pub maneuvers: u64,
    /// Measurements whose position was fused but whose orientation failed its gate.
    pub orientation_outliers: u64,
    /// Takeovers by a pendulum filter started from the harmonic fit of the track's frames (a
    /// small swing the track's filter had fitted with another frequency or pivot); also counted
    /// in `restarts`.
    pub swing_fits: u64,
}

impl Counters {
    /// Adds `d` (what a measurement counted).
    pub(super) fn add(&mut self, d: &Counters) {
        self.fused += d.fused;
        self.restarts += d.restarts;
        for (a, b) in self.rejected.iter_mut().zip(d.rejected) {
            *a += b;
        }
        self.orientation_outliers += d.orientation_outliers;
        self.maneuvers += d.maneuvers;
        self.swing_fits += d.swing_fits;
    }

    /// `self − before`: what was counted since `before` (which it includes).
    pub(super) fn since(&self, before: &Counters) -> Counters {
        let mut d = *self;
        d.fused -= before.fused;
        d.restarts -= before.restarts;
        for (a, b) in d.rejected.iter_mut().zip(before.rejected) {
            *a -= b;
        }
        d.orientation_outliers -= before.orientation_outliers;
        d.maneuvers -= before.maneuvers;
        d.swing_fits -= before.swing_fits;
        d
    }

    pub(super) fn reject(&mut self, r: Rejection) {
        let i = match r {
            Rejection::NonFinite => 0,
            Rejection::Future => 1,
            Rejection::Duplicate => 2,
            Rejection::OutOfOrder => 3,
            Rejection::TooOld => 4,
            Rejection::Outlier => 5,
            Rejection::BadRotation => 6,
            Rejection::OutOfRange => 7,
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
    /// Pendulum-model hypotheses still competing while the filter acquires (0 once one goes
    /// on alone, and for the other models).
    pub hypotheses: u32,
}

impl BaseObservation {
    /// The measurement variance per base axis (m²): the covariance's diagonal.
    pub fn position_var(&self) -> Vector3<f64> {
        self.position_cov.diagonal()
    }
}

/// Why `cov` is not a measurement covariance (finite, symmetric to 1e-9 relative, positive
/// definite), or `None` when it is: the one check the estimator and the bindings apply.
pub fn covariance_problem(cov: &Matrix3<f64>) -> Option<&'static str> {
    let scale = cov.diagonal().amax();
    if !cov.iter().all(|v| v.is_finite()) {
        Some("not finite")
    } else if (cov - cov.transpose()).amax() > 1e-9 * scale {
        Some("not symmetric")
    } else if scale <= 0.0 || cov.cholesky().is_none() {
        Some("not positive definite")
    } else {
        None
    }
}

pub(crate) fn valid_covariance(cov: &Matrix3<f64>) -> bool {
    covariance_problem(cov).is_none()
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
    /// The camera (source) it came from; sequence numbers are per source.
    pub source: u32,
    /// Sequence number (increasing per source; gaps are fine; a source that starts again from a
    /// lower number with newer capture times is taken as restarted).
    pub seq: u64,
    /// Capture time (s), same clock as the estimator's.
    pub capture_time: f64,
    /// Target position, base frame (m).
    pub position: Vector3<f64>,
    /// Measurement covariance, base frame (m²): symmetric positive definite. The pendulum model
    /// fuses it whole; the per-axis models (decoupled by design) use its diagonal, the exact
    /// marginal of each axis.
    pub position_cov: Matrix3<f64>,
    /// Target orientation `R_bt`, if measured.
    pub rotation: Option<Matrix3<f64>>,
}
