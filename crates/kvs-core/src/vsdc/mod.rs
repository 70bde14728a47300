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
//! - [`MotionModel::Pendulum`]: the hanging pendulum as one 10-state EKF (rope angles and rates,
//!   pivot, length, `ω²`, damping), the point on the rope end. It is acquired in two steps:
//!   a fresh track is started again from a quadratic fit of its first
//!   [`VsdcConfig::kinematic_span`] of measurements (the rope's direction from `a − g`, so a
//!   swing first seen at a turning point is not mistaken for one at rest), and a bank of
//!   [`VsdcConfig::hypotheses`] filters on a grid of frequencies, each with the rope length
//!   `g/ω²`, competes on the likelihood of its innovations until one is left (the length is
//!   seen only through second-order effects, so a single filter corrects a wrong prior length
//!   over seconds). Measurement updates are iterated ([`VsdcConfig::update_iterations`]).
//!
//! Orientation: `R_bt` with a constant-angular-velocity model, as an error-state filter on
//! `(δθ, ω)` with the left (base-frame) error `R = exp([δθ]×) R̂`.
//!
//! Discretisation: mean and covariance advance together in substeps of at most
//! [`VsdcConfig::max_substep`]: the mean by RK4, the covariance by `Φ = exp(AΔ)` (series, `A` the
//! Jacobian at the substep's start) and `Q ≈ Q_c Δ + (A Q_c + Q_c Aᵀ) Δ²/2 + A Q_c Aᵀ Δ³/3`
//! (exact for the constant-velocity model); the orientation's transition in closed form (the
//! SO(3) exponential and left Jacobian).
//!
//! # Robustness
//!
//! A measurement is rejected, counted, and reported in [`Estimate::event`] when it has a NaN/Inf,
//! a capture time in the future, its source's sequence number or capture time again (a
//! duplicate; another camera's frame at the same capture time is fused), a capture time
//! older than the last fused one that the history cannot place (out of order) or than [`VsdcConfig::max_latency`] (older than
//! the history), or a Mahalanobis distance above the gate. `max_outliers` consecutive gated
//! measurements mean the target really moved: the filter restarts from the next one. Without
//! measurements the estimate keeps predicting with growing covariance; its staleness is reported
//! and after [`VsdcConfig::restart_after`] the next measurement restarts the filter cleanly.

mod axis;
mod bank;
mod config;
mod estimate;
mod estimator;
mod eye_in_hand;
mod orientation;
mod pendulum;
#[cfg(feature = "std")]
pub mod tuning;

pub use config::{MotionModel, OrientationConfig, VsdcConfig, MAX_MANEUVER_WINDOW};
pub use estimate::{
    covariance_problem, BaseObservation, Counters, Estimate, Event, Innovation, Rejection, Status,
    TargetSample,
};
pub use estimator::TargetEstimator;
pub use eye_in_hand::{CameraMount, CameraObservation, Vsdc};
