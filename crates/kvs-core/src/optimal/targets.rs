//! A request's inputs: the VSDC's predicted target in the planned joints' coordinates, and
//! the planned joints' `M`, `C`, `G` at the plan's start.

use nalgebra::{SMatrix, SVector};

use super::{
    joint_rates, plan_matrix, plan_vector as pad, PlanMatrix, PlanModel, PlanRequest, PlanVector,
    MAX_PLANNED,
};
use crate::dynamics::{coriolis_matrix, crba, gravity};
use crate::kinematics::{forward_kinematics, frame_pose, jacobian};
use crate::kvs::TailoredGeometry;
use crate::model::FrameId;
use crate::spatial::Transform;
use crate::vsdc::TargetSample;
use crate::{Data, Model};

type V<const N: usize> = SVector<f64, N>;
type V3 = SVector<f64, 3>;
type VJ = PlanVector;

/// The J1..J3 targets of a 6-DOF request: the predicted target's wrist point through the
/// wrist-point inverse kinematics (nearest the previous step's solution), its velocity through
/// `J_p⁻¹`. `samples[i]` is the prediction at step `i`. False when a step is out of reach or
/// singular.
pub(super) fn arm_targets<const N: usize>(
    model: &Model<N>,
    geom: &TailoredGeometry,
    samples: &[TargetSample],
    q0: &PlanVector,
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
        req.q_tgt[i - 1] = pad(&qt);
        let jp = geom.arm_wrist.wrist_jacobian(model, &qt);
        match joint_rates(&jp, &v_w) {
            Some(r) => req.qd_tgt[i - 1] = pad(&[r[0], r[1], r[2]]),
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
    q0: &PlanVector,
    req: &mut PlanRequest,
) -> bool {
    let mut q = SVector::<f64, N>::from_fn(|j, _| q0[j.min(MAX_PLANNED - 1)]);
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
        req.q_tgt[i - 1] = pad(&[q[0], q[1]]);
        req.qd_tgt[i - 1] = pad(&[v[0], v[1]]);
    }
    true
}

/// The targets of a whole-arm request (every joint of a 6- or 7-joint arm): the tool frame on
/// the predicted target frame by damped Gauss–Newton on the tool Jacobian from the previous
/// step's solution (the smallest joint step, so a redundant arm stays on its branch and near
/// the posture it has), the velocity through the Jacobian's damped inverse. False when a step
/// does not converge (out of reach, or at a singularity the damping cannot cross).
pub(super) fn full_targets<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    samples: &[TargetSample],
    q0: &PlanVector,
    req: &mut PlanRequest,
) -> bool {
    // Converged within 0.1 mm and 1 mrad; λ² of the damped inverse (m², mixed units as the
    // pose law's), small beside a well-conditioned Jacobian's squared singular values.
    const POSITION_TOL: f64 = 1e-4;
    const ROTATION_TOL: f64 = 1e-3;
    const LAMBDA2: f64 = 1e-6;
    if N > MAX_PLANNED {
        return false;
    }
    let damped = |j: &SMatrix<f64, 6, N>, e: &SVector<f64, 6>| -> Option<SVector<f64, N>> {
        let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * LAMBDA2;
        let y = jjt.cholesky()?.solve(e);
        Some(j.transpose() * y)
    };
    let mut q = SVector::<f64, N>::from_fn(|j, _| q0[j]);
    for i in 1..=req.n {
        let smp = &samples[i];
        let goal = Transform::new(smp.rotation, smp.position);
        let mut converged = false;
        for _ in 0..10 {
            forward_kinematics(model, data, &q);
            let tool = frame_pose(model, data, FrameId::Tool);
            let (ep, er) = crate::spatial::pose_error(&tool, &goal);
            if ep.norm() < POSITION_TOL && er.norm() < ROTATION_TOL {
                converged = true;
                break;
            }
            let jac: SMatrix<f64, 6, N> = jacobian(model, data, FrameId::Tool);
            let e = SVector::<f64, 6>::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
            let Some(mut step) = damped(&jac, &e) else {
                return false;
            };
            // At most 0.3 rad per iteration: Gauss–Newton's step can be wild far away.
            let big = step.amax();
            if big > 0.3 {
                step *= 0.3 / big;
            }
            q += step;
        }
        if !converged {
            return false;
        }
        let jac: SMatrix<f64, 6, N> = jacobian(model, data, FrameId::Tool);
        let (v, w) = (smp.velocity, smp.angular_velocity);
        let twist = SVector::<f64, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let Some(qd) = damped(&jac, &twist) else {
            return false;
        };
        req.q_tgt[i - 1] = pad(q.as_slice());
        req.qd_tgt[i - 1] = pad(qd.as_slice());
    }
    true
}

/// `M`, `C`, `G` (12) of J1..J3 with the wrist frozen at its measured angles, at the plan's
/// start; the model goes into the request for the re-linearisation.
pub(super) fn arm_dynamics<const N: usize>(
    data3: &mut Data<3>,
    model: &Model<N>,
    q: &V<N>,
    q0: &VJ,
    qd0: &VJ,
    req: &mut PlanRequest,
) -> Option<(PlanMatrix, PlanMatrix, VJ)> {
    let tail = [q[3], q[4], q[5]];
    let m3 = crate::reduced::freeze_tail::<N, 3>(model, &tail).ok()?;
    req.model = PlanModel::Arm(m3);
    let (q3, qd3) = (
        V3::new(q0[0], q0[1], q0[2]),
        V3::new(qd0[0], qd0[1], qd0[2]),
    );
    let mm = *crba(&m3, data3, &q3);
    let cc = *coriolis_matrix(&m3, data3, &q3, &qd3);
    let gg = *gravity(&m3, data3, &q3);
    Some((plan_matrix(&mm), plan_matrix(&cc), pad(gg.as_slice())))
}

/// `M`, `C`, `G` of an arm whose joints are all planned (a planar arm, a whole 6- or
/// 7-joint arm) at the plan's start, from its full model; the model goes into the request.
pub(super) fn whole_dynamics<const N: usize>(
    data_n: &mut Data<N>,
    model: &Model<N>,
    q0: &VJ,
    qd0: &VJ,
    req: &mut PlanRequest,
) -> (PlanMatrix, PlanMatrix, VJ) {
    let any = model as &dyn core::any::Any;
    req.model = if let Some(m) = any.downcast_ref::<Model<6>>() {
        PlanModel::Full6(*m)
    } else if let Some(m) = any.downcast_ref::<Model<7>>() {
        PlanModel::Full7(*m)
    } else {
        // The planar arm's own model, as a `Model<2>` (nothing frozen).
        crate::reduced::freeze_tail::<N, 2>(model, &[]).map_or(PlanModel::None, PlanModel::Planar)
    };
    let qn = V::<N>::from_fn(|j, _| q0[j.min(MAX_PLANNED - 1)]);
    let qdn = V::<N>::from_fn(|j, _| qd0[j.min(MAX_PLANNED - 1)]);
    let mm = *crba(model, data_n, &qn);
    let cc = *coriolis_matrix(model, data_n, &qn, &qdn);
    let gg = *gravity(model, data_n, &qn);
    (plan_matrix(&mm), plan_matrix(&cc), pad(gg.as_slice()))
}
