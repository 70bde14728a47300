//! Loading a [`Model`] from URDF (feature `urdf`), and writing one back.
//!
//! The kinematic tree is read with `urdf-rs`; `<transmission>` elements (gear ratio, and the kvs
//! extensions `<rotorInertia>` and `<motorTorqueLimit>` inside `<actuator>`) and joint-type checks
//! with line numbers use `roxmltree`. Fixed joints — and joints the caller locks with
//! [`UrdfOptions::locked_joints`] — are merged into their parent body; their links stay reachable
//! as named frames. The moving joints must form one serial chain of exactly `N` joints.
//!
//! # What is read
//!
//! | URDF | kvs |
//! |---|---|
//! | `<joint type="revolute\|continuous\|prismatic">` | a moving joint (`continuous`: no position limits) |
//! | `<joint type="fixed">` | merged into the parent body |
//! | `<limit lower upper velocity effort>` | position/velocity limits; `effort` (joint side) ÷ gear ratio = motor torque limit unless `<motorTorqueLimit>` is given |
//! | `<dynamics damping friction>` | viscous and Coulomb friction, joint side |
//! | `<inertial>` (missing = massless) | link inertia, checked finite and positive semi-definite |
//! | `<transmission>`: `<mechanicalReduction>` | gear ratio |
//! | `<actuator>`: `<rotorInertia>` (kg·m², motor side), `<motorTorqueLimit>` (N·m, motor side) | kvs extensions |
//!
//! Meshes, materials, collision geometry, `<gazebo>` and other elements are ignored.

pub use crate::so3::matrix_to_rpy;
use std::borrow::ToOwned;
use std::collections::HashMap;
use std::format;
use std::string::{String, ToString};
use std::vec::Vec;

use nalgebra::{Matrix3, Vector3};

use crate::model::{
    Drive, Frame, FrameParent, Joint, JointKind, JointLimits, Link, Model, ModelError, MAX_FRAMES,
};
use crate::name::Name;
use crate::spatial::{SpatialInertia, Transform};

mod chain;
mod error;
mod prescan;
mod write;
pub use error::UrdfError;
pub use prescan::{MAX_LINKS, MAX_NESTING, MAX_URDF_BYTES};

use chain::{auto_locks, check_mass_matrix};
use prescan::{check_shape, prescan, TransmissionData};
pub use write::to_urdf_string;

/// Options for [`model_from_urdf_str`].
#[derive(Clone, Copy, Debug, Default)]
pub struct UrdfOptions<'a> {
    /// Link to use as the tool/TCP frame; it must move with the last joint (default: none, the
    /// tool frame is the last link's frame).
    pub tool_frame: Option<&'a str>,
    /// Moving joints to treat as fixed at the given position (rad or m), e.g. gripper fingers.
    pub locked_joints: &'a [(&'a str, f64)],
    /// How `<transmission>` elements are read.
    pub transmissions: Transmissions,
    /// Link the chain starts at (default: the URDF's root): the model's base frame. The joints
    /// above it are held at their `locked_joints` values or at 0 (clamped into their limits),
    /// which places gravity in this frame; links not below it are not part of the model.
    pub base: Option<&'a str>,
}

/// How a URDF's `<transmission>` elements are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Transmissions {
    /// Read and checked: a bad transmission is an error naming it and its line.
    #[default]
    Strict,
    /// Not read (gear ratio 1, no rotor inertia; a warning says how many were skipped).
    Ignore,
}

/// What the loader did besides building the model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UrdfReport {
    /// Links merged into a moving body or the base through fixed or locked joints.
    pub merged_links: Vec<String>,
    /// Frames not kept because [`MAX_FRAMES`] was reached.
    pub dropped_frames: Vec<String>,
    /// Non-fatal remarks (defaults applied, limits missing).
    pub warnings: Vec<String>,
    /// Moving joints off the chain to the tool frame, locked automatically, with their values
    /// (`locked_joints` given by the caller are not listed).
    pub locked: Vec<(String, f64)>,
    /// Joints whose `<transmission>` has a negative `mechanicalReduction`: the motor turns
    /// opposite to the joint. kvs works link side with `|reduction|`; a driver converting to
    /// motor commands flips these.
    pub reversed_motors: Vec<String>,
}

/// Largest |origin xyz| (m), |origin rpy| (rad), mass (kg) and inertia entry (kg·m²) a URDF
/// may give; beyond them the dynamics overflow. Robots are metres and tonnes, not 1e200.
const MAX_LENGTH: f64 = 1e3;
const MAX_ANGLE: f64 = 1e3;
const MAX_MASS: f64 = 1e6;
const MAX_INERTIA: f64 = 1e6;
/// Range of |mechanicalReduction| and the largest rotor inertia (kg·m², motor side).
const GEAR_RANGE: (f64, f64) = (1e-3, 1e5);
const MAX_ROTOR_INERTIA: f64 = 1e2;
/// Negative inertia eigenvalues down to this (kg·m²) are the file's rounding, not an error.
const TINY_INERTIA: f64 = 1e-7;

fn plausible(
    element: &str,
    field: &'static str,
    value: f64,
    ok: bool,
    bound: &'static str,
) -> Result<(), UrdfError> {
    if ok {
        Ok(())
    } else {
        Err(UrdfError::Implausible {
            element: element.to_owned(),
            field,
            value,
            bound,
        })
    }
}

fn parse_error(e: impl core::fmt::Display) -> UrdfError {
    UrdfError::Parse {
        message: e.to_string(),
    }
}

fn finite3(v: &[f64; 3], element: &str, field: &'static str) -> Result<(), UrdfError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(UrdfError::NonFinite {
            element: element.to_owned(),
            field,
        })
    }
}

fn pose(p: &urdf_rs::Pose, element: &str) -> Result<Transform, UrdfError> {
    finite3(&p.xyz.0, element, "origin xyz")?;
    finite3(&p.rpy.0, element, "origin rpy")?;
    for v in p.xyz.0 {
        plausible(element, "origin xyz", v, v.abs() <= MAX_LENGTH, "±1e3 m")?;
    }
    for v in p.rpy.0 {
        plausible(element, "origin rpy", v, v.abs() <= MAX_ANGLE, "±1e3 rad")?;
    }
    Ok(Transform::from_xyz_rpy(p.xyz.0, p.rpy.0))
}

fn link_inertia(l: &urdf_rs::Link) -> Result<SpatialInertia, UrdfError> {
    let el = format!("link '{}'", l.name);
    let i = &l.inertial;
    let origin = pose(&i.origin, &el)?;
    let t = &i.inertia;
    let vals = [i.mass.value, t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz];
    if vals.iter().any(|x| !x.is_finite()) {
        return Err(UrdfError::NonFinite {
            element: el,
            field: "inertial",
        });
    }
    if i.mass.value < 0.0 {
        return Err(UrdfError::BadInertia {
            link: l.name.clone(),
            reason: format!("negative mass {}", i.mass.value),
        });
    }
    plausible(
        &el,
        "mass",
        i.mass.value,
        i.mass.value <= MAX_MASS,
        "[0, 1e6] kg",
    )?;
    for v in &vals[1..] {
        plausible(&el, "inertia", *v, v.abs() <= MAX_INERTIA, "±1e6 kg m^2")?;
    }
    let i_local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    let i_c = origin.rot * i_local * origin.rot.transpose();
    let si = SpatialInertia::from_com(i.mass.value, origin.trans, i_c);
    // A tensor off positive semi-definite by rounding in the file (robot descriptions print
    // 6–8 digits: eigenvalues of −1e-8 kg·m² occur, e.g. Tiago's antenna links) is kept; the
    // model's own check still applies to the bodies the chain moves.
    let eig = nalgebra::SymmetricEigen::new(crate::spatial::symmetrize(&i_c)).eigenvalues;
    if eig.min() > -TINY_INERTIA {
        return Ok(si);
    }
    crate::model::check_inertia(0, &si).map_err(|e| UrdfError::BadInertia {
        link: l.name.clone(),
        reason: match e {
            ModelError::InertiaNotPositive { min_eigenvalue, .. } => {
                format!("inertia tensor is not positive semi-definite (smallest eigenvalue {min_eigenvalue:e} kg m^2)")
            }
            other => other.to_string(),
        },
    })?;
    Ok(si)
}

/// How many moving joints the URDF has with `options` applied: the `N` to build it with (a
/// caller that dispatches over several `N` asks first).
pub fn urdf_dof(xml: &str, options: &UrdfOptions<'_>) -> Result<usize, UrdfError> {
    match model_from_urdf_str::<1>(xml, options) {
        Ok(_) => Ok(1),
        Err(UrdfError::DofMismatch { found, .. }) => Ok(found.len()),
        Err(e) => Err(e),
    }
}

/// Reads a URDF file; see [`model_from_urdf_str`].
pub fn model_from_urdf_file<const N: usize>(
    path: impl AsRef<std::path::Path>,
    options: &UrdfOptions<'_>,
) -> Result<(Model<N>, UrdfReport), UrdfError> {
    let p = path.as_ref();
    let io = |message: String| UrdfError::Io {
        path: p.display().to_string(),
        message,
    };
    // A regular file of at most MAX_URDF_BYTES, checked before reading: a device (`/dev/zero`)
    // would be read until memory runs out, a FIFO would block, a huge file read whole first.
    let meta = std::fs::metadata(p).map_err(|e| io(e.to_string()))?;
    if !meta.is_file() {
        return Err(io("not a regular file".into()));
    }
    if meta.len() > MAX_URDF_BYTES as u64 {
        return Err(io(format!(
            "{} bytes, more than the {MAX_URDF_BYTES} a URDF may have",
            meta.len()
        )));
    }
    let xml = std::fs::read_to_string(p).map_err(|e| io(e.to_string()))?;
    model_from_urdf_str(&xml, options)
}

/// Builds an `N`-joint model from URDF text. Never panics; every failure is a [`UrdfError`].
pub fn model_from_urdf_str<const N: usize>(
    xml: &str,
    options: &UrdfOptions<'_>,
) -> Result<(Model<N>, UrdfReport), UrdfError> {
    check_shape(xml)?;
    let mut warnings = Vec::new();
    let tx = prescan(xml, options.transmissions, &mut warnings)?;
    // urdf-rs is a third-party parser: contain any panic it might raise on hostile input.
    let text = prescan::without_ignored(xml);
    let robot = std::panic::catch_unwind(|| urdf_rs::read_from_string(&text))
        .map_err(|_| UrdfError::Parse {
            message: "the URDF parser failed on this input".to_owned(),
        })?
        .map_err(|e| prescan::locate(&text, parse_error(e)))?;
    let (model, mut report) =
        build(&robot, &tx, options).map_err(|e| prescan::with_line(&text, e))?;
    warnings.append(&mut report.warnings);
    report.warnings = warnings;
    Ok((model, report))
}

/// Names are kept in [`NAME_CAPACITY`](crate::name::NAME_CAPACITY) bytes: a longer one is kept as
/// its prefix, with a warning (lookups by the full name still find it), unless two names share
/// that prefix, which is an error naming both.
fn check_name_capacity<'a>(
    names: impl Iterator<Item = &'a str>,
    what: &'static str,
    warnings: &mut Vec<String>,
) -> Result<(), UrdfError> {
    let mut seen: HashMap<Name, &str> = HashMap::new();
    for n in names {
        let key = Name::new(n);
        if let Some(other) = seen.insert(key, n) {
            if other != n {
                return Err(UrdfError::NameCapacity {
                    what,
                    names: [other.to_owned(), n.to_owned()],
                });
            }
        }
        if n.len() > crate::name::NAME_CAPACITY {
            warnings.push(format!(
                "{what} name '{n}' is longer than {} bytes: kept as '{}' (the full name finds it)",
                crate::name::NAME_CAPACITY,
                key.as_str()
            ));
        }
    }
    Ok(())
}

struct Body {
    joint_idx: usize,
    parent_body: Option<usize>,
    origin: Transform,
    inertia: SpatialInertia,
}

fn build<const N: usize>(
    robot: &urdf_rs::Robot,
    tx: &HashMap<String, TransmissionData>,
    options: &UrdfOptions<'_>,
) -> Result<(Model<N>, UrdfReport), UrdfError> {
    let mut report = UrdfReport::default();
    let mut link_idx: HashMap<&str, usize> = HashMap::new();
    // (`report.locked` is filled from the automatic locks below.)
    for (i, l) in robot.links.iter().enumerate() {
        if link_idx.insert(l.name.as_str(), i).is_some() {
            return Err(UrdfError::Duplicate {
                what: "link",
                name: l.name.clone(),
            });
        }
    }
    check_name_capacity(
        robot.links.iter().map(|l| l.name.as_str()),
        "link",
        &mut report.warnings,
    )?;
    check_name_capacity(
        robot.joints.iter().map(|j| j.name.as_str()),
        "joint",
        &mut report.warnings,
    )?;
    let mut joint_names: HashMap<&str, usize> = HashMap::new();
    let mut parent_joint: Vec<Option<usize>> = std::vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = std::vec![Vec::new(); robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        if joint_names.insert(j.name.as_str(), ji).is_some() {
            return Err(UrdfError::Duplicate {
                what: "joint",
                name: j.name.clone(),
            });
        }
        let find = |name: &str| {
            link_idx
                .get(name)
                .copied()
                .ok_or_else(|| UrdfError::UnknownLink {
                    joint: j.name.clone(),
                    link: name.to_owned(),
                })
        };
        let p = find(&j.parent.link)?;
        let c = find(&j.child.link)?;
        if parent_joint[c].is_some() {
            return Err(UrdfError::TwoParents {
                link: j.child.link.clone(),
            });
        }
        parent_joint[c] = Some(ji);
        children[p].push(ji);
    }
    for (name, _) in options.locked_joints {
        if !joint_names.contains_key(name) {
            return Err(UrdfError::Option {
                reason: format!("locked joint '{name}' not found"),
            });
        }
    }
    let roots: Vec<usize> = (0..robot.links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    if roots.len() != 1 {
        return Err(UrdfError::Root {
            roots: roots.iter().map(|&i| robot.links[i].name.clone()).collect(),
        });
    }
    // Every link has at most one parent, so a link the root does not reach lies on (or
    // below) a cycle of joints: refused here, before any walk up the tree could go round it.
    let mut reached = std::vec![false; robot.links.len()];
    let mut todo = std::vec![roots[0]];
    reached[roots[0]] = true;
    while let Some(li) = todo.pop() {
        for &ji in &children[li] {
            let c = link_idx[robot.joints[ji].child.link.as_str()];
            if !reached[c] {
                reached[c] = true;
                todo.push(c);
            }
        }
    }
    if reached.iter().any(|r| !r) {
        return Err(UrdfError::Cycle {
            links: (0..robot.links.len())
                .filter(|&i| !reached[i])
                .take(8)
                .map(|i| robot.links[i].name.clone())
                .collect(),
        });
    }
    let root = match options.base {
        None => roots[0],
        Some(b) => *link_idx.get(b).ok_or_else(|| UrdfError::Option {
            reason: format!("base link '{b}' is not a link"),
        })?,
    };
    let auto = auto_locks(
        robot,
        &link_idx,
        &parent_joint,
        root,
        options,
        &mut report.warnings,
    )?;
    // Gravity in the chosen base's frame: the joints above it at their held values.
    let above = chain::above(robot, &link_idx, &parent_joint, root, options, &auto)?;
    // Depth-first from the root: body of each link and its placement in that body.
    let mut body_of: Vec<Option<usize>> = std::vec![None; robot.links.len()];
    let mut placement: Vec<Transform> = std::vec![Transform::IDENTITY; robot.links.len()];
    let mut visited = std::vec![false; robot.links.len()];
    let mut bodies: Vec<Body> = Vec::new();
    let mut stack = std::vec![root];
    visited[root] = true;
    while let Some(li) = stack.pop() {
        let link = &robot.links[li];
        // Validated for every link. The fixed base's inertia does not enter the dynamics: a
        // tensor there that no body can have is a warning (iCub's root link has one).
        let inertia = match link_inertia(link) {
            Err(UrdfError::BadInertia { link: name, reason }) if body_of[li].is_none() => {
                report.warnings.push(format!(
                    "link '{name}': {reason}; ignored: it is fixed to the base, whose inertia does not enter the dynamics"
                ));
                SpatialInertia::ZERO
            }
            other => other?,
        };
        if let Some(b) = body_of[li] {
            bodies[b].inertia = bodies[b].inertia.add(&inertia.to_parent(&placement[li]));
        }
        for &ji in &children[li] {
            let j = &robot.joints[ji];
            let c = link_idx[j.child.link.as_str()];
            if visited[c] {
                return Err(UrdfError::Root { roots: Vec::new() });
            }
            visited[c] = true;
            let el = format!("joint '{}'", j.name);
            let origin = pose(&j.origin, &el)?;
            finite3(&j.axis.xyz.0, &el, "axis")?;
            let locked = options
                .locked_joints
                .iter()
                .find(|(n, _)| *n == j.name)
                .map(|(_, v)| *v)
                .or_else(|| auto.get(j.name.as_str()).copied());
            let moving = !matches!(j.joint_type, urdf_rs::JointType::Fixed) && locked.is_none();
            if moving {
                bodies.push(Body {
                    joint_idx: ji,
                    parent_body: body_of[li],
                    origin: placement[li].compose(&origin),
                    inertia: SpatialInertia::ZERO,
                });
                body_of[c] = Some(bodies.len() - 1);
                placement[c] = Transform::IDENTITY;
            } else {
                let mut x = placement[li].compose(&origin);
                // A fixed joint does not move: a lock on it has nothing to turn (its axis is
                // urdf-rs's default x, and applying the value about it displaced the child).
                let fixed = matches!(j.joint_type, urdf_rs::JointType::Fixed);
                if let (true, Some(v)) = (fixed, locked) {
                    report.warnings.push(format!(
                        "joint '{}' is fixed: its lock at {v} is ignored",
                        j.name
                    ));
                }
                if let (false, Some(v)) = (fixed, locked) {
                    if !v.is_finite() {
                        return Err(UrdfError::NonFinite {
                            element: el,
                            field: "locked position",
                        });
                    }
                    let kind = if j.joint_type == urdf_rs::JointType::Prismatic {
                        JointKind::Prismatic
                    } else {
                        JointKind::Revolute
                    };
                    let axis = Vector3::from(j.axis.xyz.0);
                    if axis.norm() < 1e-12 {
                        return Err(UrdfError::Model {
                            element: el,
                            error: ModelError::ZeroAxis { joint: ji },
                        });
                    }
                    let mut tmp = Joint::revolute(&j.name, Transform::IDENTITY, axis / axis.norm());
                    tmp.kind = kind;
                    x = x.compose(&tmp.transform(v));
                }
                body_of[c] = body_of[li];
                placement[c] = x;
                report.merged_links.push(j.child.link.clone());
            }
            stack.push(c);
        }
    }
    // Serial check: each body (and the base) has at most one moving child body.
    let mut child_of: Vec<Option<usize>> = std::vec![None; bodies.len()];
    let mut base_child: Option<usize> = None;
    for (b, body) in bodies.iter().enumerate() {
        let slot = match body.parent_body {
            Some(p) => &mut child_of[p],
            None => &mut base_child,
        };
        if let Some(other) = *slot {
            let parent_link = match body.parent_body {
                Some(p) => robot.joints[bodies[p].joint_idx].child.link.clone(),
                None => robot.links[root].name.clone(),
            };
            return Err(UrdfError::NonSerial {
                link: parent_link,
                joints: std::vec![
                    robot.joints[bodies[other].joint_idx].name.clone(),
                    robot.joints[body.joint_idx].name.clone()
                ],
            });
        }
        *slot = Some(b);
    }
    let mut order = Vec::with_capacity(bodies.len());
    let mut cur = base_child;
    while let Some(b) = cur {
        order.push(b);
        cur = child_of[b];
    }
    if order.len() != N {
        return Err(UrdfError::DofMismatch {
            expected: N,
            found: order
                .iter()
                .map(|&b| robot.joints[bodies[b].joint_idx].name.clone())
                .collect(),
        });
    }
    let mut pos_of_body = std::vec![usize::MAX; bodies.len()];
    for (k, &b) in order.iter().enumerate() {
        pos_of_body[b] = k;
    }
    let mut links: Vec<Link> = Vec::with_capacity(N);
    for &b in &order {
        let body = &bodies[b];
        let j = &robot.joints[body.joint_idx];
        links.push(make_link(j, body, tx, &mut report)?);
    }
    let links: [Link; N] = match links.try_into() {
        Ok(a) => a,
        Err(_) => {
            return Err(UrdfError::DofMismatch {
                expected: N,
                found: Vec::new(),
            })
        }
    };
    let mut model =
        Model::new(&robot.name, links).map_err(|e| model_err(e, &order, &bodies, robot))?;
    model = model.with_base_name(&robot.links[root].name);
    if options.base.is_some() {
        let g = above.rot.transpose() * *model.gravity();
        model = model.with_gravity(g).map_err(|e| UrdfError::Model {
            element: format!("base link '{}'", robot.links[root].name),
            error: e,
        })?;
    }
    // Extra frames: every merged link, by body; those on the chain's links first, then those on
    // the base (a locked arm's links, on a tree), so a full table drops the latter.
    let mut extra: Vec<(usize, FrameParent)> = Vec::new();
    for (li, l) in robot.links.iter().enumerate() {
        if !visited[li] {
            continue; // above the chosen base or beside it: not part of the model
        }
        let is_body_link =
            body_of[li].is_some_and(|b| robot.joints[bodies[b].joint_idx].child.link == l.name);
        if !is_body_link {
            let parent = match body_of[li] {
                Some(b) => FrameParent::Link(pos_of_body[b]),
                None => FrameParent::Base,
            };
            extra.push((li, parent));
        }
    }
    extra.sort_by_key(|(li, p)| (matches!(p, FrameParent::Base), *li));
    for (li, parent) in extra {
        let l = &robot.links[li];
        if model.frames().len() == MAX_FRAMES {
            report.dropped_frames.push(l.name.clone());
            continue;
        }
        model = model
            .with_frame(Frame {
                name: Name::new(&l.name),
                parent,
                placement: placement[li],
            })
            .map_err(|e| UrdfError::Model {
                element: format!("link '{}'", l.name),
                error: e,
            })?;
    }
    if !report.dropped_frames.is_empty() {
        report.warnings.push(format!(
            "{} link frames not kept: a model holds {MAX_FRAMES} extra frames (MAX_FRAMES); the chain's come first (dropped: {})",
            report.dropped_frames.len(),
            report.dropped_frames.join(", ")
        ));
    }
    if let Some(tool) = options.tool_frame {
        let li = *link_idx.get(tool).ok_or_else(|| UrdfError::Option {
            reason: format!("tool frame '{tool}' is not a link"),
        })?;
        let on_last = body_of[li].map(|b| pos_of_body[b]) == Some(N.wrapping_sub(1));
        if !on_last {
            return Err(UrdfError::Option {
                reason: format!("tool frame '{tool}' does not move with the last joint"),
            });
        }
        model = model
            .with_tool(placement[li])
            .map_err(|e| UrdfError::Model {
                element: format!("tool frame '{tool}'"),
                error: e,
            })?;
    }
    check_mass_matrix(&model)?;
    let mut locked: Vec<(String, f64)> = auto.into_iter().map(|(n, v)| (n.to_owned(), v)).collect();
    locked.sort_by(|a, b| a.0.cmp(&b.0));
    report.locked = locked;
    Ok((model, report))
}

fn model_err(e: ModelError, order: &[usize], bodies: &[Body], robot: &urdf_rs::Robot) -> UrdfError {
    let idx = match e {
        ModelError::NonFinite { joint, .. }
        | ModelError::ZeroAxis { joint }
        | ModelError::NotARotation { joint }
        | ModelError::OutOfRange { joint, .. } => Some(joint),
        ModelError::NegativeMass { link } | ModelError::InertiaNotPositive { link, .. } => {
            Some(link)
        }
        _ => None,
    };
    let element = idx
        .and_then(|i| order.get(i))
        .map(|&b| format!("joint '{}'", robot.joints[bodies[b].joint_idx].name))
        .unwrap_or_else(|| "model".to_owned());
    UrdfError::Model { element, error: e }
}

fn make_link(
    j: &urdf_rs::Joint,
    body: &Body,
    tx: &HashMap<String, TransmissionData>,
    report: &mut UrdfReport,
) -> Result<Link, UrdfError> {
    let el = format!("joint '{}'", j.name);
    let axis = Vector3::from(j.axis.xyz.0);
    let (kind, continuous) = match j.joint_type {
        urdf_rs::JointType::Revolute => (JointKind::Revolute, false),
        urdf_rs::JointType::Continuous => (JointKind::Revolute, true),
        urdf_rs::JointType::Prismatic => (JointKind::Prismatic, false),
        _ => {
            return Err(UrdfError::UnsupportedJoint {
                joint: j.name.clone(),
                kind: format!("{:?}", j.joint_type).to_lowercase(),
                line: 0,
            })
        }
    };
    let lim = &j.limit;
    for (v, f) in [
        (lim.lower, "limit lower"),
        (lim.upper, "limit upper"),
        (lim.velocity, "limit velocity"),
        (lim.effort, "limit effort"),
    ] {
        if v.is_nan() {
            return Err(UrdfError::NonFinite {
                element: el,
                field: f,
            });
        }
    }
    let mut limits = JointLimits::default();
    if !continuous {
        if lim.lower == 0.0 && lim.upper == 0.0 {
            report.warnings.push(format!(
                "{el}: no position limits given; treated as unlimited"
            ));
        } else {
            limits.lower = lim.lower;
            limits.upper = lim.upper;
        }
    }
    if lim.velocity > 0.0 {
        limits.velocity = lim.velocity;
    } else {
        report.warnings.push(format!(
            "{el}: no velocity limit given; treated as unlimited"
        ));
    }
    let t = tx.get(&j.name).copied().unwrap_or_default();
    let signed = t.gear_ratio.unwrap_or(1.0);
    if !signed.is_finite() || signed == 0.0 {
        return Err(UrdfError::Transmission {
            joint: j.name.clone(),
            reason: format!("mechanicalReduction must be a finite, nonzero number, got {signed}"),
        });
    }
    let tx_el = format!("transmission of joint '{}'", j.name);
    let gear = signed.abs();
    plausible(
        &tx_el,
        "|mechanicalReduction|",
        gear,
        (GEAR_RANGE.0..=GEAR_RANGE.1).contains(&gear),
        "[1e-3, 1e5]",
    )?;
    if signed < 0.0 {
        report.reversed_motors.push(j.name.clone());
    }
    if let Some(r) = t.rotor_inertia {
        plausible(
            &tx_el,
            "rotorInertia",
            r,
            r.is_finite() && (0.0..=MAX_ROTOR_INERTIA).contains(&r),
            "[0, 100] kg m^2",
        )?;
    }
    if let Some(m) = t.motor_torque_limit {
        plausible(&tx_el, "motorTorqueLimit", m, m > 0.0, "(0, inf] N m")?;
    }
    let motor_limit = match t.motor_torque_limit {
        Some(v) => v,
        None if lim.effort > 0.0 => lim.effort / gear,
        None => f64::INFINITY,
    };
    let (viscous, coulomb) = j
        .dynamics
        .as_ref()
        .map(|d| (d.damping, d.friction))
        .unwrap_or((0.0, 0.0));
    let drive = Drive {
        gear_ratio: gear,
        rotor_inertia: t.rotor_inertia.unwrap_or(0.0),
        viscous,
        coulomb,
        motor_torque_limit: motor_limit,
    };
    let mut joint = Joint::revolute(&j.name, body.origin, axis)
        .with_limits(limits)
        .with_drive(drive);
    joint.kind = kind;
    Ok(Link {
        name: Name::new(&j.child.link),
        joint,
        inertia: body.inertia,
    })
}

impl crate::dof::AnyModel {
    /// The model of a URDF, whatever its joint count (1 to [`crate::dof::MAX_DOF`]; feature
    /// `urdf`).
    pub fn from_urdf_str(xml: &str, opts: &UrdfOptions<'_>) -> Result<Self, UrdfError> {
        Self::from_urdf_str_with_report(xml, opts).map(|(m, _)| m)
    }

    /// [`Self::from_urdf_str`] with the loader's [`UrdfReport`].
    pub fn from_urdf_str_with_report(
        xml: &str,
        opts: &UrdfOptions<'_>,
    ) -> Result<(Self, UrdfReport), UrdfError> {
        struct Urdf<'a, 'b>(&'a str, &'a UrdfOptions<'b>, &'a mut UrdfReport);
        impl crate::dof::LoadModel<UrdfError> for Urdf<'_, '_> {
            fn load<const N: usize>(self) -> Result<Model<N>, UrdfError> {
                model_from_urdf_str::<N>(self.0, self.1).map(|(m, r)| {
                    *self.2 = r;
                    m
                })
            }
        }
        let n = urdf_dof(xml, opts)?;
        let mut report = UrdfReport::default();
        match crate::dof::AnyModel::build(n, Urdf(xml, opts, &mut report)) {
            Ok(r) => r.map(|m| (m, report)),
            Err(e) => Err(UrdfError::UnsupportedDof(e)),
        }
    }
}
