//! The field of view in the optimal law's QP: the target's image point kept inside the
//! eye-in-hand camera's field of view along the plan, as soft rows ([`crate::qp::SoftRow`],
//! an exact penalty: every period still has a plan, and the plan reports by how much it had
//! to leave the view).
//!
//! At each checkpoint (block ends spread over the horizon) the target is where the estimate
//! predicts it, seen from the camera at the plan's joint positions. The field of view is a
//! cone of half angle `θ` about the optical axis: with `s = (x/z, y/z)` the target's
//! normalised image point, `‖s‖ ≤ tan θ (1 − margin)`. The row is that bound linearised at the
//! period's start `q₀` along the image point's radial direction `ŝ₀` (the supporting half-plane
//! of the disc where the point is): `‖s₀‖ + ŝ₀ᵀ (∂s/∂q)(q − q₀) ≤ r`, with
//! `∂x_c/∂q_j = R_cᵀ (−v_j − ω_j × (p_t − p_c))` from the camera's geometric Jacobian.
//! Only J1..J3 are planned: the wrist is held at its measured angles over the period (its own
//! law turns it, the look-at task included), which is the approximation of these rows.

use nalgebra::{SVector, Vector3};

use super::{MAX_PLANNED, MAX_SOFT_ROWS};
use crate::kinematics::{forward_kinematics, frame_pose, jacobian};
use crate::qp::SoftRow;
use crate::spatial::Transform;
use crate::vsdc::TargetSample;
use crate::{Data, FieldError, FrameId, Model};

/// The field-of-view rows' settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(default, deny_unknown_fields))]
pub struct ViewConfig {
    /// On (an eye-in-hand camera on a 6-DOF arm; ignored otherwise).
    pub enabled: bool,
    /// Half angle of the field of view, a cone about the optical axis (rad), in (0, π/2).
    pub half_angle: f64,
    /// The margin kept inside it, a fraction of its radius in the image plane, in [0, 1).
    pub margin: f64,
    /// Exact-penalty weight per unit of normalised image coordinate beyond the bound, in the
    /// QP's cost units (rad² of tracking error), > 0.
    pub penalty: f64,
    /// Checkpoints per plan (block ends spread evenly), 1..=[`MAX_SOFT_ROWS`].
    pub checkpoints: usize,
    /// Closer than this along the optical axis the rows are left out (m): the image point of
    /// a target at the lens is no guide.
    pub min_depth: f64,
}

impl Default for ViewConfig {
    /// Off; when on: a 35° cone (the simulator's camera), 10 % margin, 4 checkpoints, rows
    /// from 5 cm in front of the lens, and a penalty of 1000 rad² per unit. The exact
    /// penalty's condition is a weight above the rows' multipliers, which are the tracking
    /// cost's gradient along them: at most its terminal term's `2 (B + λ) e` (≈ 220 per
    /// radian of error with the preset's `B + λ = 111`, at a 1 rad error), with `∂s/∂q` of
    /// order one at arm's length. So no tracking term of one period outbids the view, and the
    /// rows hold wherever the limits let them.
    fn default() -> Self {
        Self {
            enabled: false,
            half_angle: 35f64.to_radians(),
            margin: 0.1,
            penalty: 1000.0,
            checkpoints: 4,
            min_depth: 0.05,
        }
    }
}

impl ViewConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FieldError> {
        let ok = self.half_angle.is_finite()
            && self.half_angle > 0.0
            && self.half_angle < core::f64::consts::FRAC_PI_2
            && (0.0..1.0).contains(&self.margin)
            && self.penalty.is_finite()
            && self.penalty > 0.0
            && (1..=MAX_SOFT_ROWS).contains(&self.checkpoints)
            && self.min_depth.is_finite()
            && self.min_depth >= 0.0;
        FieldError::check(
            ok,
            "optimal.view",
            "need half_angle in (0, pi/2), margin in [0, 1), penalty > 0, checkpoints in 1..=8, \
             min_depth >= 0",
        )
    }
}

/// The view rows of one request, written into `rows`; returns how many. `q` is the arm's joint
/// vector with J1..J3 at the plan's start and the wrist at its measured angles; `samples[i]`
/// the predicted target at step `i` of the plan; `blocks` block ends of `block` steps.
#[allow(clippy::too_many_arguments)]
pub(super) fn view_rows<const N: usize>(
    cfg: &ViewConfig,
    model: &Model<N>,
    data: &mut Data<N>,
    camera: (FrameId, Transform),
    q: &SVector<f64, N>,
    samples: &[TargetSample],
    planned: usize,
    blocks: usize,
    block: usize,
    rows: &mut [SoftRow<MAX_PLANNED>; MAX_SOFT_ROWS],
) -> usize {
    if N < 3 || blocks == 0 {
        return 0;
    }
    let planned = planned.min(N).min(MAX_PLANNED);
    forward_kinematics(model, data, q);
    let (frame, mount) = camera;
    let tool = frame_pose(model, data, frame);
    let cam = tool.compose(&mount);
    let jac = jacobian(model, data, frame);
    let lever = cam.trans - tool.trans;
    let radius = cfg.half_angle.tan() * (1.0 - cfg.margin);
    let checkpoints = cfg.checkpoints.min(blocks);
    let mut count = 0;
    for c in 1..=checkpoints {
        // Block ends spread evenly, the last one the horizon's end.
        let end = (c * blocks).div_ceil(checkpoints);
        let Some(target) = samples.get(end * block) else {
            break;
        };
        let d = target.position - cam.trans;
        let x = cam.rot.transpose() * d;
        if x.z < cfg.min_depth {
            continue;
        }
        let s = [x.x / x.z, x.y / x.z];
        let rho = s[0].hypot(s[1]);
        if rho < 1e-9 {
            continue;
        }
        let dir = [s[0] / rho, s[1] / rho];
        let mut g = [0.0; MAX_PLANNED];
        for (j, gj) in g.iter_mut().enumerate().take(planned) {
            let w = Vector3::new(jac[(3, j)], jac[(4, j)], jac[(5, j)]);
            let v = Vector3::new(jac[(0, j)], jac[(1, j)], jac[(2, j)]) + w.cross(&lever);
            let dx = cam.rot.transpose() * (-v - w.cross(&d));
            let ds = [(dx.x - s[0] * dx.z) / x.z, (dx.y - s[1] * dx.z) / x.z];
            *gj = dir[0] * ds[0] + dir[1] * ds[1];
        }
        if g.iter().all(|v| *v == 0.0) || !g.iter().all(|v| v.is_finite()) {
            continue;
        }
        let gq0: f64 = (0..planned).map(|j| g[j] * q[j]).sum();
        rows[count] = SoftRow {
            end,
            g,
            h: radius - rho + gq0,
            penalty: cfg.penalty,
        };
        count += 1;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// The image point's radius seen from the camera at `q` (no linearisation).
    fn radius(
        model: &Model<6>,
        cam: (FrameId, Transform),
        q: &SVector<f64, 6>,
        p: &Vector3<f64>,
    ) -> f64 {
        let mut data = Data::new(model);
        forward_kinematics(model, &mut data, q);
        let c = frame_pose(model, &data, cam.0).compose(&cam.1);
        let x = c.rot.transpose() * (p - c.trans);
        (x.x / x.z).hypot(x.y / x.z)
    }

    /// Each row's coefficients are the image radius's derivative along the planned joints —
    /// J1..J3 of the wrist-partitioned plan, all six of a whole-arm plan — (central finite
    /// differences of the unlinearised projection), zero beyond them, and its bound is the
    /// radius's margin at the start: `gᵀq₀ − h = ‖s₀‖ − r`.
    #[test]
    fn view_rows_are_the_projections_linearisation() {
        let model = crate::presets::m16ib();
        let mount = Transform {
            rot: Matrix3::identity(),
            trans: Vector3::new(0.1, 0.0, -0.15),
        };
        let cam = (FrameId::Tool, mount);
        let q = SVector::<f64, 6>::from_column_slice(&[0.3, 0.2, -0.3, 0.4, -0.6, 0.2]);
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &q);
        let c = frame_pose(&model, &data, FrameId::Tool).compose(&mount);
        // Targets ahead of the camera and off its axis, one per step of a 4-block plan.
        let samples: std::vec::Vec<TargetSample> = (0..=4)
            .map(|i| TargetSample {
                t: i as f64 * 1e-3,
                position: c.transform_point(&Vector3::new(0.05 + 0.02 * i as f64, -0.04, 0.5)),
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                rotation: Matrix3::identity(),
                angular_velocity: Vector3::zeros(),
            })
            .collect();
        let cfg = ViewConfig {
            enabled: true,
            ..ViewConfig::default()
        };
        for planned in [3, 6] {
            let mut rows = crate::optimal::NO_SOFT_ROWS;
            let k = view_rows(
                &cfg, &model, &mut data, cam, &q, &samples, planned, 4, 1, &mut rows,
            );
            assert_eq!(k, 4);
            let r = cfg.half_angle.tan() * (1.0 - cfg.margin);
            for row in &rows[..k] {
                let p = samples[row.end].position;
                let rho = radius(&model, cam, &q, &p);
                let gq: f64 = (0..planned).map(|j| row.g[j] * q[j]).sum();
                assert!(row.g[planned..].iter().all(|g| *g == 0.0));
                assert!(
                    (gq - row.h - (rho - r)).abs() < 1e-12,
                    "{} vs {}",
                    gq - row.h,
                    rho - r
                );
                for j in 0..planned {
                    let h = 1e-6;
                    let (mut a, mut b) = (q, q);
                    a[j] += h;
                    b[j] -= h;
                    let fd =
                        (radius(&model, cam, &a, &p) - radius(&model, cam, &b, &p)) / (2.0 * h);
                    assert!(
                        (fd - row.g[j]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "J{}: {} vs {fd}",
                        j + 1,
                        row.g[j]
                    );
                }
            }
        }
    }
}
