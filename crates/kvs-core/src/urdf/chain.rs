//! The controlled chain of a tree: the joints locked off it, and the mass matrix check.

use std::borrow::ToOwned;
use std::collections::HashMap;
use std::format;
use std::string::String;
use std::vec::Vec;

use super::{UrdfError, UrdfOptions};
use crate::model::Model;

/// The joint-space mass matrix at the zero configuration (clamped into the limits) must be
/// positive definite: its Cholesky pivots, base to tip, each above 1e-12 of the largest
/// diagonal entry. A massless chain fails at its first joint.
pub(super) fn check_mass_matrix<const N: usize>(model: &Model<N>) -> Result<(), UrdfError> {
    let q = nalgebra::SVector::<f64, N>::from_fn(|i, _| {
        let l = model.joint(i).limits;
        0.0f64.clamp(l.lower.min(l.upper), l.upper.max(l.lower))
    });
    let mut d = crate::Data::new(model);
    let m = *crate::dynamics::crba(model, &mut d, &q);
    let scale = (0..N).fold(0.0f64, |s, i| s.max(m[(i, i)].abs()));
    let mut l = nalgebra::SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        let mut pivot = m[(j, j)];
        for p in 0..j {
            pivot -= l[(j, p)] * l[(j, p)];
        }
        if !pivot.is_finite() || pivot <= 1e-12 * scale || scale == 0.0 {
            return Err(UrdfError::SingularMass {
                joint: model.joint(j).name.as_str().to_owned(),
            });
        }
        let pivot = pivot.sqrt();
        l[(j, j)] = pivot;
        for i in j + 1..N {
            let mut v = m[(i, j)];
            for p in 0..j {
                v -= l[(i, p)] * l[(j, p)];
            }
            l[(i, j)] = v / pivot;
        }
    }
    Ok(())
}

/// With a tool frame, the controlled chain is the path from the root to the tool link: every
/// other moving joint is locked — at its `locked_joints` value if given, else at 0 clamped into
/// its limits, and a `<mimic>` joint at `multiplier · leader + offset` of its (locked) leader.
/// A mimic joint on the path, or one whose leader is on the path, is an error (the coupling is
/// not modelled); an off-path mimic joint whose leader does not exist is locked like any other
/// joint, with a warning. Returns the automatic locks (name → value); empty without a tool
/// frame.
pub(super) fn auto_locks<'r>(
    robot: &'r urdf_rs::Robot,
    link_idx: &HashMap<&str, usize>,
    parent_joint: &[Option<usize>],
    base: usize,
    options: &UrdfOptions<'_>,
    warnings: &mut Vec<String>,
) -> Result<HashMap<&'r str, f64>, UrdfError> {
    let mut auto = HashMap::new();
    let Some(tool) = options.tool_frame else {
        return Ok(auto);
    };
    let Some(&tool_link) = link_idx.get(tool) else {
        return Err(UrdfError::Option {
            reason: format!("tool frame '{tool}' is not a link"),
        });
    };
    let mut on_path = std::vec![false; robot.joints.len()];
    let mut li = tool_link;
    while li != base {
        let Some(ji) = parent_joint[li] else {
            return Err(UrdfError::Option {
                reason: format!(
                    "tool frame '{tool}' is not below the base link '{}'",
                    robot.links[base].name
                ),
            });
        };
        on_path[ji] = true;
        li = link_idx[robot.joints[ji].parent.link.as_str()];
    }
    let moving = |j: &urdf_rs::Joint| !matches!(j.joint_type, urdf_rs::JointType::Fixed);
    let given = |name: &str| {
        options
            .locked_joints
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    };
    for (ji, j) in robot.joints.iter().enumerate() {
        // (A `<mimic>` on a fixed joint couples nothing: Talos' gripper has some.)
        if on_path[ji] && moving(j) && j.mimic.is_some() && given(&j.name).is_none() {
            return Err(UrdfError::Option {
                reason: format!(
                    "joint '{}' on the chain to '{tool}' mimics another joint: mimic coupling on the chain is not supported (lock it)",
                    j.name
                ),
            });
        }
        if on_path[ji] || !moving(j) || j.mimic.is_some() || given(&j.name).is_some() {
            continue;
        }
        auto.insert(j.name.as_str(), rest(j));
    }
    for (ji, j) in robot.joints.iter().enumerate() {
        let Some(m) = &j.mimic else { continue };
        if on_path[ji] || !moving(j) || given(&j.name).is_some() {
            continue;
        }
        let leader = robot.joints.iter().position(|l| l.name == m.joint);
        let leader_value = match leader {
            Some(l) if on_path[l] => {
                return Err(UrdfError::Option {
                    reason: format!(
                        "joint '{}' mimics '{}', which is on the chain to '{tool}': not supported (lock '{}')",
                        j.name, m.joint, j.name
                    ),
                })
            }
            Some(l) => given(&robot.joints[l].name)
                .or_else(|| auto.get(robot.joints[l].name.as_str()).copied())
                .unwrap_or(0.0),
            None => {
                warnings.push(format!(
                    "joint '{}' mimics unknown joint '{}': locked at its rest value instead",
                    j.name, m.joint
                ));
                auto.insert(j.name.as_str(), rest(j));
                continue;
            }
        };
        let v = m.multiplier.unwrap_or(1.0) * leader_value + m.offset.unwrap_or(0.0);
        auto.insert(j.name.as_str(), v);
    }
    Ok(auto)
}

/// 0 clamped into the joint's limits (0 for a continuous joint): where an unnamed off-chain joint
/// is locked.
fn rest(j: &urdf_rs::Joint) -> f64 {
    let (lo, hi) = (
        j.limit.lower.min(j.limit.upper),
        j.limit.upper.max(j.limit.lower),
    );
    if matches!(j.joint_type, urdf_rs::JointType::Continuous) || lo == hi {
        0.0
    } else {
        0.0f64.clamp(lo, hi)
    }
}

/// The pose of link `base` in the URDF's root frame, the joints above it held where the chain
/// holds them: a caller's lock, else the automatic one, else 0 clamped into the limits.
pub(super) fn above(
    robot: &urdf_rs::Robot,
    link_idx: &HashMap<&str, usize>,
    parent_joint: &[Option<usize>],
    base: usize,
    options: &UrdfOptions<'_>,
    auto: &HashMap<&str, f64>,
) -> Result<crate::spatial::Transform, UrdfError> {
    use crate::model::{Joint, JointKind};
    use crate::spatial::Transform;
    let mut x = Transform::IDENTITY;
    let mut li = base;
    while let Some(ji) = parent_joint[li] {
        let j = &robot.joints[ji];
        let el = format!("joint '{}'", j.name);
        let origin = super::pose(&j.origin, &el)?;
        let mut step = origin;
        if !matches!(j.joint_type, urdf_rs::JointType::Fixed) {
            let v = options
                .locked_joints
                .iter()
                .find(|(n, _)| *n == j.name)
                .map(|(_, v)| *v)
                .or_else(|| auto.get(j.name.as_str()).copied())
                .unwrap_or_else(|| rest(j));
            let axis = nalgebra::Vector3::from(j.axis.xyz.0);
            if !(v.is_finite() && axis.norm() > 1e-12 && axis.iter().all(|a| a.is_finite())) {
                return Err(UrdfError::NonFinite {
                    element: el,
                    field: "axis or held position",
                });
            }
            let mut m = Joint::revolute(&j.name, Transform::IDENTITY, axis / axis.norm());
            if j.joint_type == urdf_rs::JointType::Prismatic {
                m.kind = JointKind::Prismatic;
            }
            step = origin.compose(&m.transform(v));
        }
        x = step.compose(&x);
        li = link_idx[j.parent.link.as_str()];
    }
    Ok(x)
}
