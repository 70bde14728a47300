//! Forward kinematics, frame Jacobians and the Jacobian-derivative term `J̇ q̇`.
//!
//! Jacobians are *world-aligned at the frame origin* (Pinocchio's `LOCAL_WORLD_ALIGNED`): the
//! twist `[ṗ; ω] = J q̇` gives the velocity of the frame origin and the angular velocity, both in
//! base-frame axes, linear rows first as in the paper's eq. (8).

use nalgebra::{SMatrix, SVector, Vector3, Vector6};

use crate::data::Data;
use crate::model::{FrameId, FrameParent, JointKind, Model};
use crate::spatial::{Motion, Transform};

/// The motion subspace of joint `i` in its own frame: a unit twist.
#[inline]
pub(crate) fn subspace<const N: usize>(model: &Model<N>, i: usize) -> Motion {
    let j = model.joint(i);
    match j.kind {
        JointKind::Revolute => Motion::new(j.axis, Vector3::zeros()),
        JointKind::Prismatic => Motion::new(Vector3::zeros(), j.axis),
    }
}

/// Computes the pose of every link: fills `data.x_local` and `data.x_world`.
pub fn forward_kinematics<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) {
    for i in 0..N {
        place_link(model, data, q, i);
    }
}

/// Places link `i` from its joint value, the parent's world pose already placed: the one step
/// of the forward-kinematics loop every recursive algorithm starts with.
#[inline]
pub(crate) fn place_link<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    i: usize,
) {
    let x = model.joint(i).transform(q[i]);
    data.x_local[i] = x;
    data.x_world[i] = if i == 0 {
        x
    } else {
        data.x_world[i - 1].compose(&x)
    };
}

/// Body a frame moves with and its placement in that body's frame.
fn frame_anchor<const N: usize>(model: &Model<N>, frame: FrameId) -> (FrameParent, Transform) {
    match frame {
        FrameId::Link(i) => (
            FrameParent::Link(i.min(N.saturating_sub(1))),
            Transform::IDENTITY,
        ),
        FrameId::Tool => {
            if N == 0 {
                (FrameParent::Base, *model.tool())
            } else {
                (FrameParent::Link(N - 1), *model.tool())
            }
        }
        FrameId::Extra(k) => match model.frames().get(k) {
            Some(f) => (f.parent, f.placement),
            None => (FrameParent::Base, Transform::IDENTITY),
        },
    }
}

/// Pose of `frame` in the base frame. Call [`forward_kinematics`] first.
///
/// A `FrameId` that does not exist in the model gives the base frame (use [`Model::frame_id`] to
/// look frames up safely).
pub fn frame_pose<const N: usize>(model: &Model<N>, data: &Data<N>, frame: FrameId) -> Transform {
    match frame_anchor(model, frame) {
        (FrameParent::Base, p) => p,
        (FrameParent::Link(i), p) => data.x_world[i].compose(&p),
    }
}

/// Geometric Jacobian (6×N, rows `[linear; angular]`, base axes, at the frame origin) of `frame`.
/// Call [`forward_kinematics`] first.
pub fn jacobian<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: FrameId,
) -> SMatrix<f64, 6, N> {
    let mut jac = SMatrix::<f64, 6, N>::zeros();
    let (parent, placement) = frame_anchor(model, frame);
    let last = match parent {
        FrameParent::Base => return jac,
        FrameParent::Link(i) => i,
    };
    let p = data.x_world[last].transform_point(&placement.trans);
    for j in 0..=last {
        let xw = &data.x_world[j];
        let z = xw.rot * model.joint(j).axis;
        let (lin, ang) = match model.joint(j).kind {
            JointKind::Revolute => (z.cross(&(p - xw.trans)), z),
            JointKind::Prismatic => (z, Vector3::zeros()),
        };
        jac.fixed_view_mut::<3, 1>(0, j).copy_from(&lin);
        jac.fixed_view_mut::<3, 1>(3, j).copy_from(&ang);
    }
    jac
}

/// `J̇ q̇` of `frame` (rows `[linear; angular]`, base axes): the classical acceleration of the frame
/// origin and the angular acceleration when `q̈ = 0`. Runs its own kinematics pass (fills
/// `data.x_local`, `data.x_world`, `data.v`, `data.a`; gravity is not included).
pub fn jacobian_dot_times_qdot<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    frame: FrameId,
) -> Vector6<f64> {
    velocity_pass(model, data, q, qd);
    let (parent, placement) = frame_anchor(model, frame);
    let b = match parent {
        FrameParent::Base => return Vector6::zeros(),
        FrameParent::Link(i) => i,
    };
    let v = placement.motion_to_child(&data.v[b]);
    let a = placement.motion_to_child(&data.a[b]);
    let lin = a.v + v.w.cross(&v.v);
    let rot = data.x_world[b].rot * placement.rot;
    let lin_w = rot * lin;
    let ang_w = rot * a.w;
    Vector6::new(lin_w.x, lin_w.y, lin_w.z, ang_w.x, ang_w.y, ang_w.z)
}

/// Twist of `frame` (`[linear; angular]`, base axes, at the frame origin) for joint velocity `qd`.
/// Call [`forward_kinematics`] first.
pub fn frame_velocity<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: FrameId,
    qd: &SVector<f64, N>,
) -> Vector6<f64> {
    jacobian(model, data, frame) * qd
}

/// Forward pass for velocities and velocity-product accelerations (`q̈ = 0`, no gravity).
pub(crate) fn velocity_pass<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) {
    for i in 0..N {
        place_link(model, data, q, i);
        let x = data.x_local[i];
        let sq = subspace(model, i).scale(qd[i]);
        let (vp, ap) = if i == 0 {
            (Motion::ZERO, Motion::ZERO)
        } else {
            (
                x.motion_to_child(&data.v[i - 1]),
                x.motion_to_child(&data.a[i - 1]),
            )
        };
        let v = vp.add(&sq);
        data.v[i] = v;
        data.a[i] = ap.add(&v.cross_motion(&sq));
    }
}
