//! The plan's targets: the VSDC's predicted target in the planned joints' coordinates.

use nalgebra::SVector;

use super::{joint_rates, PlanRequest};
use crate::kinematics::{forward_kinematics, frame_pose, jacobian};
use crate::kvs::TailoredGeometry;
use crate::model::FrameId;
use crate::spatial::Transform;
use crate::vsdc::TargetSample;
use crate::{Data, Model};

/// The J1..J3 targets of a 6-DOF request: the predicted target's wrist point through the
/// wrist-point inverse kinematics (nearest the previous step's solution), its velocity through
/// `J_p⁻¹`. `samples[i]` is the prediction at step `i`. False when a step is out of reach or
/// singular.
pub(super) fn arm_targets<const N: usize>(
    model: &Model<N>,
    geom: &TailoredGeometry,
    samples: &[TargetSample],
    q0: &SVector<f64, 3>,
    req: &mut PlanRequest,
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
        match joint_rates(&jp, &v_w) {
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
pub(super) fn planar_targets<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    samples: &[TargetSample],
    q0: &SVector<f64, 3>,
    req: &mut PlanRequest,
) -> bool {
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
