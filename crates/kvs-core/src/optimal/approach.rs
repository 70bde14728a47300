//! The preferred approach direction in the optimal law's QP: the tool kept within a cone about
//! the workpiece's approach axis until it is within a stand-off of the grasp, as soft rows
//! ([`crate::qp::SoftRow`], an exact penalty like the field of view's). The paper's Fig. 7
//! shapes the approach with a reduced gain along the axis; here the plan is held to it.
//!
//! In the grasp frame (the predicted target's pose, its z axis the approach axis, the tool
//! behind the grasp at `z < 0`) the tool at `r = (x, y, z)` must keep `‖(x, y)‖ ≤ tan α · (−z)`
//! while `−z` exceeds the stand-off. The planned joints move the wrist point; with the tool
//! turned like the target (what the wrist's law tracks) the tool's offset from the grasp is the
//! wrist point's from its target, `r = R_tᵀ (w(q) − w_t)`. The row is the cone's supporting
//! half-plane along the current lateral direction `n̂`, `n̂ᵀ(x, y) + tan α · z ≤ 0`, linearised
//! at the period's start through the wrist-point Jacobian.

use nalgebra::{SVector, Vector3};

use crate::kvs::TailoredGeometry;
use crate::qp::SoftRow;
use crate::spatial::Transform;
use crate::vsdc::TargetSample;
use crate::{FieldError, Model};

/// The approach cone's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct ApproachConfig {
    /// On (a 6-DOF arm; ignored on the planar one).
    pub enabled: bool,
    /// Half angle of the cone about the approach axis (rad), in (0, π/2).
    pub half_angle: f64,
    /// Within this distance behind the grasp, along the axis, the cone is off (m), ≥ 0.
    pub standoff: f64,
    /// Exact-penalty weight per metre outside the cone, in the QP's cost units (rad²/m), > 0.
    pub penalty: f64,
    /// Checkpoints per plan (block ends spread evenly), 1..=[`super::MAX_SOFT_ROWS`].
    pub checkpoints: usize,
}

impl Default for ApproachConfig {
    /// Off; when on: a 30° cone down to 5 cm behind the grasp (a parallel gripper's fingers
    /// are a few centimetres long), 4 checkpoints, and the view rows' penalty scale: 1000 rad²
    /// per metre, above the tracking cost's gradient along a row (at most `2 (B + λ) e` per
    /// radian, with a wrist point moving about a metre per radian of J1..J3).
    fn default() -> Self {
        Self {
            enabled: false,
            half_angle: 30f64.to_radians(),
            standoff: 0.05,
            penalty: 1000.0,
            checkpoints: 4,
        }
    }
}

impl ApproachConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        let ok = self.half_angle.is_finite()
            && self.half_angle > 0.0
            && self.half_angle < core::f64::consts::FRAC_PI_2
            && self.standoff.is_finite()
            && self.standoff >= 0.0
            && self.penalty.is_finite()
            && self.penalty > 0.0
            && (1..=super::MAX_SOFT_ROWS).contains(&self.checkpoints);
        FieldError::check(
            ok,
            "optimal.approach",
            "need half_angle in (0, pi/2), standoff >= 0, penalty > 0, checkpoints in 1..=8",
        )
    }
}

/// The cone's rows of one request, appended to `rows` from index `at`; returns how many.
/// `q0` is J1..J3 at the plan's start, `samples[i]` the predicted target at step `i`.
#[allow(clippy::too_many_arguments)]
pub(super) fn approach_rows<const N: usize>(
    cfg: &ApproachConfig,
    model: &Model<N>,
    geom: &TailoredGeometry,
    q0: &super::PlanVector,
    samples: &[TargetSample],
    blocks: usize,
    block: usize,
    rows: &mut [SoftRow<{ super::MAX_PLANNED }>],
) -> usize {
    if blocks == 0 {
        return 0;
    }
    let q = [q0[0], q0[1], q0[2]];
    let q0 = SVector::<f64, 3>::from(q);
    let w0 = geom.arm_wrist.wrist_point(model, &q);
    let jw = geom.arm_wrist.wrist_jacobian(model, &q);
    let slope = cfg.half_angle.tan();
    let checkpoints = cfg.checkpoints.min(blocks);
    let mut count = 0;
    for c in 1..=checkpoints {
        if count == rows.len() {
            break;
        }
        let end = (c * blocks).div_ceil(checkpoints);
        let Some(s) = samples.get(end * block) else {
            break;
        };
        let wt = geom.target_wrist_point(&Transform::new(s.rotation, s.position));
        let r = s.rotation.transpose() * (w0 - wt);
        let lateral = r.x.hypot(r.y);
        if -r.z <= cfg.standoff || lateral < 1e-9 {
            continue;
        }
        // n̂ᵀ(x, y) + tan α · z ≤ 0 in the grasp frame, as a row on the base-frame wrist point.
        let a = s.rotation * Vector3::new(r.x / lateral, r.y / lateral, slope);
        let g = jw.transpose() * a;
        if !g.iter().all(|v| v.is_finite()) || g.iter().all(|v| *v == 0.0) {
            continue;
        }
        let mut gj = [0.0; super::MAX_PLANNED];
        gj[..3].copy_from_slice(g.as_slice());
        rows[count] = SoftRow {
            end,
            g: gj,
            h: a.dot(&(wt - w0)) + g.dot(&q0),
            penalty: cfg.penalty,
        };
        count += 1;
    }
    count
}
