//! The pose law for any arm: the KVS sliding law (3) on the tool's full 6-D pose error in the
//! base frame, resolved through the manipulator Jacobian of the tool.
//!
//! `ẋ_d = (v_tgt(p_tool) + K φ(p_tgt − p_tool), ω_tgt + K φ(log(R_tgt R_toolᵀ)))`, and
//! `q̇_d = J⁺_λ ẋ_d + P q̇₀` with
//!
//! - `J⁺_λ` the damped least-squares inverse of the 6×N tool Jacobian
//!   ([`crate::imaging::damped_pinv_null`]): the damping grows from 0 as the smallest singular
//!   value falls below `ε` (Chiaverini's schedule). The smallest singular value, not the
//!   manipulability `√det(JJᵀ)`, measures the distance to a singularity: the manipulability is
//!   their product, and can stay large while one of them vanishes (an extended elbow with a
//!   well-conditioned wrist), so a schedule on it damps too late on one arm and too early on
//!   another.
//! - `P` the exact null-space projector of `J` and `q̇₀` a secondary task for redundant arms
//!   (N > 6): a posture (the middle of each joint's range at `posture_gain`) and a joint-limit
//!   repulsion that ramps up inside `limit_band` of the range from either limit. `J P = 0` to
//!   rounding wherever `J` has full rank, so the task never moves the tool. With N ≤ 6 and full
//!   rank `P = 0` and the task is off.
//!
//! The same law runs on spherical-wrist arms (it is what [`crate::controller::Law::auto`] picks
//! for any other arm); the tailored law (9) stays the choice there, because it decouples the
//! wrist's orientation tracking from the wrist-point position loop.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::{check, finite_nonneg, GainFrame, KvsGains, LawReport, TargetMotion};
use crate::data::Data;
use crate::imaging::{damped_pinv_null, DampingSchedule};
use crate::kinematics::{frame_pose, jacobian};
use crate::model::{FrameId, Model};
use crate::spatial::pose_error;
use crate::FieldError;

/// Settings of the pose law.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct PoseConfig {
    /// Damping of the tool Jacobian's inverse. Its singular values mix m (position rows) and 1
    /// (rotation rows); ε = 0.05 starts damping about 3° of joint travel from a wrist
    /// singularity and about 5 cm of reach from an elbow one.
    pub damping: DampingSchedule,
    /// Rate of the null-space posture task toward the middle of each limited joint's range
    /// (1/s), ≥ 0 (redundant arms only).
    pub posture_gain: f64,
    /// Rate of the joint-limit repulsion at a limit (1/s), ≥ 0: `q̇₀,i` grows linearly from 0 at
    /// `limit_band` of the range inside the limit to `limit_gain · band · range` at it.
    pub limit_gain: f64,
    /// Width of the band inside each limit where the repulsion acts, as a fraction of the
    /// joint's range, in (0, 0.5].
    pub limit_band: f64,
}

impl Default for PoseConfig {
    /// The generic law's damping; a posture task slow beside the tool loop (1 1/s against the
    /// default gains' 17 1/s), and a limit repulsion 4× as fast inside the outer 15 % of the
    /// range (the Done-when margin of the redundant arms is 5 %).
    fn default() -> Self {
        Self {
            damping: DampingSchedule::default(),
            posture_gain: 1.0,
            limit_gain: 4.0,
            limit_band: 0.15,
        }
    }
}

impl PoseConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        let d = &self.damping;
        check(
            finite_nonneg(&[d.epsilon, d.lambda_max, d.rank_tol]),
            "pose.damping",
            "epsilon, lambda_max and rank_tol must be finite and >= 0",
        )?;
        check(
            finite_nonneg(&[self.posture_gain, self.limit_gain]),
            "pose.posture_gain",
            "posture_gain and limit_gain must be finite and >= 0 (1/s)",
        )?;
        check(
            self.limit_band.is_finite() && self.limit_band > 0.0 && self.limit_band <= 0.5,
            "pose.limit_band",
            "must be in (0, 0.5] (fraction of the joint range)",
        )
    }
}

/// The null-space task `q̇₀` (rad/s): posture toward the middle of each finite range plus the
/// limit repulsion. Joints without finite limits get nothing.
pub fn null_space_task<const N: usize>(
    model: &Model<N>,
    cfg: &PoseConfig,
    q: &SVector<f64, N>,
) -> SVector<f64, N> {
    SVector::from_fn(|i, _| {
        let l = model.joint(i).limits;
        let range = l.upper - l.lower;
        if !(range.is_finite() && range > 0.0) {
            return 0.0;
        }
        let mid = 0.5 * (l.upper + l.lower);
        let band = cfg.limit_band * range;
        let d_lo = q[i] - l.lower;
        let d_hi = l.upper - q[i];
        let push = if d_lo < band {
            band - d_lo
        } else if d_hi < band {
            -(band - d_hi)
        } else {
            0.0
        };
        cfg.posture_gain * (mid - q[i]) + cfg.limit_gain * push
    })
}

/// The pose law. `data` must hold the forward kinematics at the measured `q`
/// ([`crate::kinematics::forward_kinematics`]). The goal is the model's tool frame on the
/// target frame. Writes `q̇_d` into `qd` and returns the report (errors in base axes).
pub fn pose_law<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    cfg: &PoseConfig,
    gains: &KvsGains,
    target: &TargetMotion,
    q: &SVector<f64, N>,
    qd: &mut SVector<f64, N>,
) -> LawReport {
    pose_law_about(model, data, cfg, gains, target, q, None, qd)
}

/// [`pose_law`] with the tool's rotation made about `pivot` (a point in base axes) instead of
/// the tool point: the commanded linear velocity gains `ω_d × (p_tool − pivot)`, so the pivot
/// does not move while the tool turns. The controller's look-at task turns the tool about the
/// camera's optical centre, so the turn points the camera without moving it
/// ([`crate::controller::LookAtConfig`]).
#[allow(clippy::too_many_arguments)]
pub fn pose_law_about<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    cfg: &PoseConfig,
    gains: &KvsGains,
    target: &TargetMotion,
    q: &SVector<f64, N>,
    pivot: Option<&Vector3<f64>>,
    qd: &mut SVector<f64, N>,
) -> LawReport {
    let tool = frame_pose(model, data, FrameId::Tool);
    let (ep, er) = pose_error(&tool, &target.pose);
    let r = match gains.frame {
        GainFrame::Base => Matrix3::identity(),
        GainFrame::Target => target.pose.rot,
    };
    // The target's velocity at the tool point (the two coincide at the goal).
    let v = target.velocity
        + target
            .angular_velocity
            .cross(&(tool.trans - target.pose.trans))
        + gains.position_term(&r, &ep);
    let w = target.angular_velocity + gains.rotation_term(&r, &er);
    let v = match pivot {
        Some(c) => v + w.cross(&(tool.trans - c)),
        None => v,
    };
    let xd = SVector::<f64, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);
    let j: SMatrix<f64, 6, N> = jacobian(model, data, FrameId::Tool);
    let (pinv, damping, null) = damped_pinv_null(&j, &cfg.damping);
    *qd = pinv * xd;
    if N > 6 {
        *qd += null * null_space_task(model, cfg, q);
    }
    LawReport {
        position_error: ep,
        rotation_error: er,
        damping,
        wrist_singular: false,
        wrist_out_of_limits: false,
    }
}

/// The tool twist `J q̇` a joint velocity gives (base axes, `[linear; angular]`): what the law's
/// command does to the tool, for tests and telemetry.
pub fn tool_twist<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    qd: &SVector<f64, N>,
) -> (Vector3<f64>, Vector3<f64>) {
    let t = jacobian(model, data, FrameId::Tool) * qd;
    (
        Vector3::new(t[0], t[1], t[2]),
        Vector3::new(t[3], t[4], t[5]),
    )
}
