//! The estimator's configuration: motion models, orientation settings, validation.

use crate::FieldError;

/// Most hypotheses of the pendulum model's bank ([`VsdcConfig::hypotheses`]).
pub(super) const MAX_HYPOTHESES: usize = 12;

/// State size of the pendulum model: `θx, θ̇x, θy, θ̇y, pivot (3), ℓ, k = ω², b = 2ζω`.
pub(super) const PENDULUM_STATES: usize = 10;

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
        /// Unmodelled angular acceleration PSD (rad²/s³) at the prior distance `gravity / ω²`;
        /// at an estimated distance `ℓ` it is scaled by `(ℓ₀/ℓ)²`, so that the unmodelled
        /// *linear* acceleration of the workpiece is the same on any rope.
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
    /// The hanging workpiece as a [`Self::Pendulum`]: ω ≈ 3 rad/s (about 1.1 m), lightly
    /// damped.
    pub const HANGING_PENDULUM: Self = Self::Pendulum {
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

    /// The swinging workpiece as a per-axis [`Self::Oscillator`] of a pendulum's frequency
    /// (ω ≈ 3 rad/s, about 1 m), lightly damped.
    pub const SWING_OSCILLATOR: Self = Self::Oscillator {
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
            Self::Pendulum { .. } => PENDULUM_STATES,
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
    /// With the [`MotionModel::Pendulum`] position model: the orientation is the rope frame's
    /// (from the pendulum's angles, which the position measurements fix far better than a
    /// camera's rotation does) times the workpiece's rotation in it, filtered on SO(3) with a
    /// constant angular velocity (a hanging body's slow twist) driven by `twist_psd`; `swing`
    /// and `ang_accel_psd` are then not used.
    pub rope: bool,
    /// Angular acceleration PSD of the workpiece's rotation in the rope frame (rad²/s³).
    pub twist_psd: f64,
    /// In the rope mode, a direct filter of the measured rotation (the `swing` chart) runs
    /// beside the rope frame's, and the estimate takes the one the rotation measurements
    /// favour by their likelihood (a short rope's angles, from the positions over its length,
    /// are the noisier; `estimator/twin.rs`).
    pub choose: bool,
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
            rope: true,
            twist_psd: 1e-3,
            choose: true,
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
    /// joint-state history [`Vsdc`](super::Vsdc) needs.
    pub max_latency: f64,
    /// Tolerance on capture times after "now" (clock jitter) (s).
    pub future_tolerance: f64,
    /// Without a measurement fused for this long (since it arrived) the status is
    /// [`Status::Coasting`](super::Status::Coasting) (s).
    pub stale_after: f64,
    /// When the last fused measurement's capture is this old the filter is [`Status::Lost`](super::Status::Lost)
    /// and restarts on the next (s).
    pub restart_after: f64,
    /// Largest RK4 substep of the mean (s).
    pub max_substep: f64,
    /// A camera-frame target position farther than this is out of the camera's working range
    /// and rejected (m).
    pub max_range: f64,
    /// The camera pose's own position error at the target (m, per base axis): what the base
    /// frame measurement inherits from the arm — encoder noise, the gears' unmeasured deflection,
    /// the hand–eye calibration. Added to a measurement that states its own covariance (a
    /// detector's, [`crate::vsdc::CameraObservation::position_cov`]), which knows only the image;
    /// `meas_pos_std` already lumps it in for the others. Default: the pose's share of the
    /// eye-in-hand default's lumped 5 mm, [`crate::controller::EYE_IN_HAND_POSE_STD`] (4.9 mm;
    /// the 3 mm before it was picked on one seed, and the flexible-gear case failed its optimal
    /// law with it, `docs/vision.md`). Calibrate it for your arm: the deflection of its gears
    /// under the accelerations it runs, its encoders' and its hand–eye calibration's errors.
    pub camera_pose_std: f64,
    /// A measured rotation `R` with `max |RᵀR − I|` above this, or `det R ≤ 0`, is rejected;
    /// below it, `R` is re-orthonormalised before it is fused.
    pub rotation_tolerance: f64,
    /// Hypotheses on the pendulum's frequency (and so its rope length) the filter is started
    /// with, on a geometric grid over `hypothesis_band` (see the bank in `vsdc::bank`); 0 or
    /// 1: one filter at the prior. Used by [`MotionModel::Pendulum`] only; at most 12.
    pub hypotheses: u32,
    /// The swing frequencies the bank's hypotheses span (Hz; within the model's
    /// `omega_range`); `None`: the prior's `omega ± 2 omega_std`. A wide band, e.g. 0.1 Hz (a
    /// 25 m rope) to 2 Hz (6 cm), finds a workpiece the prior did not expect, but with few
    /// hypotheses over it a noisy camera's frames can elect a wrong one (measured in
    /// `docs/estimator.md`), so it is not the default.
    pub hypothesis_band: Option<[f64; 2]>,
    /// The bank of hypotheses closes this long after the filter's start, if more than one is
    /// left (s).
    pub hypothesis_window: f64,
    /// Gauss–Newton iterations of the pendulum model's measurement update (1: the plain EKF).
    pub update_iterations: u32,
    /// The pendulum model starts again from a fit of its measurements over this long after its
    /// start (s), at least 4 of them (the swing's phase from their acceleration); 0: off. At
    /// most what the reorder history holds (7 measurements) is fitted.
    pub kinematic_span: f64,
    /// Frames in the maneuver test's window (0: off; at most [`MAX_MANEUVER_WINDOW`]): when the
    /// sum of the last `maneuver_window` position innovations' Mahalanobis² (each capped at
    /// `gate`, so one wild frame cannot trip it) exceeds the χ² quantile of `3 ×
    /// maneuver_window` degrees of freedom at `maneuver_false_alarm`, the target's motion
    /// changed (caught, pushed, let go) and the filter starts again from the measurement (the
    /// prior at rest, as after the gate's restarts). Catches a change that each frame alone passes
    /// (a slow swing's stop drifts away from the prediction a few millimetres per frame).
    /// 6 (0.2 s at 30 Hz): the randomized family passes alike with 3 to 12
    /// (`docs/estimator.md`), so the length is not tuned to it; it replaces the gate's five
    /// consecutive outliers as the way a changed motion is found. With
    /// [`MotionModel::Pendulum`] only: a χ² test needs consistent innovations — the pendulum's
    /// NIS is (93 % of instants in its band), the oscillator's is not on its low-amplitude axes
    /// and tripped falsely (6 of 48 model-drawn runs restarted).
    pub maneuver_window: u32,
    /// The probability that the maneuver test trips on a consistent filter's innovations, per
    /// test (one per fused frame): 1e-5 is one false restart in about an hour at 30 Hz.
    pub maneuver_false_alarm: f64,
    /// The small-swing check of the pendulum model (`vsdc::estimator::harmonic`): on an
    /// established track, the frames fitted by a harmonic swing (the global least squares over
    /// the frequency) and the filter started again from the fit when they disagree beyond both
    /// covariances. A long rope's filter otherwise settles on a wrong frequency and pivot.
    pub swing_check: bool,
    /// The pendulum model remembers the rope (pivot, length, frequency, damping) of the
    /// best-known track, and a restarted track's bank hangs one hypothesis from it: a push, a
    /// catch or a release changes the swing, not the rope.
    pub rope_memory: bool,
    /// A workpiece that stays within the still point's gate this long is held (s; 0: off), and
    /// when it then moves, it was let go: the pendulum model starts again at rest where it was
    /// held. A still workpiece tells nothing of its rope's angle — held at an angle and hanging
    /// at rest look alike — but the swing model, seeing no acceleration, grows certain that
    /// its rope is vertical (its angle's σ falls from 0.4 to 0.005 rad within a second) and is
    /// then slow to follow the let-go. 2 s: longer than a free swing dwells within the gate at
    /// a turning point (`2 √(2r/a)`, r ≈ 14 mm, a = A ω² ≥ 0.044 m/s² for a 5 cm arc at 0.15
    /// Hz: 1.6 s).
    pub hold_time: f64,
}

/// Most frames the maneuver test's window holds.
pub const MAX_MANEUVER_WINDOW: u32 = 16;

impl Default for VsdcConfig {
    /// What [`crate::controller::ControllerConfig::default`] runs: the hanging-pendulum position
    /// model ([`MotionModel::HANGING_PENDULUM`]) and an eye-in-hand camera's noise on a geared
    /// arm ([`crate::controller::EYE_IN_HAND_POS_STD`], [`crate::controller::EYE_IN_HAND_ROT_STD`]);
    /// the rest as [`VsdcConfig::oscillator`].
    fn default() -> Self {
        let o = Self::oscillator();
        Self {
            model: MotionModel::HANGING_PENDULUM,
            meas_pos_std: [crate::controller::EYE_IN_HAND_POS_STD; 3],
            orientation: o.orientation.map(|c| OrientationConfig {
                meas_std: crate::controller::EYE_IN_HAND_ROT_STD,
                ..c
            }),
            ..o
        }
    }
}

impl VsdcConfig {
    /// The swing-oscillator position model ([`MotionModel::SWING_OSCILLATOR`]: no gravity
    /// axis, for a target of unknown motion) with the camera's own noise (1 mm, the default
    /// orientation noise), and every other field's default.
    pub fn oscillator() -> Self {
        Self {
            model: MotionModel::SWING_OSCILLATOR,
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
            max_range: 5.0,
            camera_pose_std: crate::controller::EYE_IN_HAND_POSE_STD,
            rotation_tolerance: 0.02,
            hypotheses: 8,
            hypothesis_band: None,
            hypothesis_window: 3.0,
            update_iterations: 3,
            kinematic_span: 0.167,
            maneuver_window: 6,
            maneuver_false_alarm: 1e-5,
            swing_check: true,
            rope_memory: true,
            hold_time: 2.0,
        }
    }
}

pub(super) fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), FieldError> {
    if ok {
        Ok(())
    } else {
        Err(FieldError { field, reason })
    }
}

pub(super) fn pos(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

pub(super) fn nonneg(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl VsdcConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), FieldError> {
        validate_model(&self.model)?;
        if let Some(o) = &self.orientation {
            if let Some(m) = &o.swing {
                validate_model(m).map_err(|e| FieldError {
                    field: "orientation.swing",
                    reason: e.reason,
                })?;
            }
        }
        self.validate_rest()
    }

    fn validate_rest(&self) -> Result<(), FieldError> {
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
            check(
                nonneg(o.twist_psd),
                "orientation.twist_psd",
                "must be finite and >= 0",
            )?;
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
        check(
            nonneg(self.camera_pose_std),
            "camera_pose_std",
            "must be finite and >= 0 (m)",
        )?;
        check(
            pos(self.max_range),
            "max_range",
            "must be finite and > 0 (m)",
        )?;
        check(
            pos(self.rotation_tolerance) && self.rotation_tolerance < 0.5,
            "rotation_tolerance",
            "must be in (0, 0.5)",
        )?;
        check(
            self.hypotheses as usize <= MAX_HYPOTHESES,
            "hypotheses",
            "must be <= 12",
        )?;
        check(
            self.kinematic_span.is_finite() && (0.0..=1.0).contains(&self.kinematic_span),
            "kinematic_span",
            "must be in [0, 1] (s; 0: off)",
        )?;
        check(
            self.hypothesis_band
                .is_none_or(|b| b.iter().all(|f| pos(*f)) && b[0] < b[1]),
            "hypothesis_band",
            "must be finite, > 0 and increasing (Hz)",
        )?;
        check(
            self.maneuver_window <= MAX_MANEUVER_WINDOW,
            "maneuver_window",
            "at most 16 frames",
        )?;
        check(
            self.maneuver_false_alarm > 0.0 && self.maneuver_false_alarm < 0.5,
            "maneuver_false_alarm",
            "must be in (0, 0.5)",
        )?;
        check(
            nonneg(self.hold_time),
            "hold_time",
            "must be finite and >= 0 (s; 0: off)",
        )?;
        check(
            (1..=20).contains(&self.update_iterations),
            "update_iterations",
            "must be in 1..=20",
        )?;
        check(
            pos(self.hypothesis_window),
            "hypothesis_window",
            "must be finite and > 0 (s)",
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
) -> Result<(), FieldError> {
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

fn validate_model(m: &MotionModel) -> Result<(), FieldError> {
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
