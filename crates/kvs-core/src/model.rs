//! The immutable robot description: a serial chain of 1-DOF joints with link inertias, drives and
//! limits.
//!
//! # Coordinates and units
//!
//! Every algorithm in this crate works in **link-side joint coordinates**: `q` is the joint angle
//! (rad) or travel (m) of the URDF, torques are at the joint output (N·m or N). The paper's `q` is
//! the motor rotation; with gear ratio `r` the two are related exactly by
//! `q_motor = r q`, `τ_motor = τ / r` (see [`Drive`]). Motor torque limits are stored motor side, as
//! robot makers publish them, and converted with [`Drive::link_torque_limit`]. Keeping kinematics
//! link side avoids dividing every Jacobian by the gear ratios and matches URDF and other libraries.

use core::fmt;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::name::Name;
use crate::spatial::{SpatialInertia, Transform};

/// Capacity for named extra frames (fixed links merged into a body, sensor and tool frames).
pub const MAX_FRAMES: usize = 32;

/// Kind of a 1-DOF joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis (rad). URDF `revolute` and `continuous`.
    Revolute,
    /// Translation along the joint axis (m). URDF `prismatic`.
    Prismatic,
}

/// Position, velocity and effort limits of a joint, link side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m); `-inf` for a continuous joint.
    pub lower: f64,
    /// Upper position limit (rad or m); `+inf` for a continuous joint.
    pub upper: f64,
    /// Velocity limit (rad/s or m/s), link side. `+inf` when unknown.
    pub velocity: f64,
}

impl Default for JointLimits {
    fn default() -> Self {
        Self {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
        }
    }
}

/// The drive train of a joint: gear, motor rotor, friction and the motor torque limit.
///
/// `gear_ratio` `r` relates motor and joint: `q_motor = r q`, `τ_joint = r τ_motor` (ideal gear).
/// The rotor inertia `J_m` appears at the joint as `r² J_m` on the diagonal of the mass matrix
/// (the usual reflected-inertia model; gyroscopic coupling of the rotors is neglected).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drive {
    /// Gear ratio `r` (motor turns per joint turn), > 0 (default: 1).
    pub gear_ratio: f64,
    /// Rotor inertia, motor side (kg·m²), ≥ 0 (default: 0).
    pub rotor_inertia: f64,
    /// Viscous friction, joint side (N·m·s/rad or N·s/m), ≥ 0 (default: 0).
    pub viscous: f64,
    /// Coulomb friction, joint side (N·m or N), ≥ 0 (default: 0).
    pub coulomb: f64,
    /// Motor torque limit, motor side (N·m), > 0 (default: +inf).
    pub motor_torque_limit: f64,
}

impl Default for Drive {
    fn default() -> Self {
        Self {
            gear_ratio: 1.0,
            rotor_inertia: 0.0,
            viscous: 0.0,
            coulomb: 0.0,
            motor_torque_limit: f64::INFINITY,
        }
    }
}

impl Drive {
    /// Reflected rotor inertia at the joint, `r² J_m` (kg·m²).
    #[inline]
    pub fn armature(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.rotor_inertia
    }

    /// Joint-side torque limit `r τ_max,motor` (N·m).
    #[inline]
    pub fn link_torque_limit(&self) -> f64 {
        self.gear_ratio * self.motor_torque_limit
    }

    /// Converts a joint torque to motor torque, `τ / r`.
    #[inline]
    pub fn to_motor_torque(&self, tau_joint: f64) -> f64 {
        tau_joint / self.gear_ratio
    }

    /// Converts a joint position or velocity to the motor side, `r x`.
    #[inline]
    pub fn to_motor(&self, x_joint: f64) -> f64 {
        x_joint * self.gear_ratio
    }

    /// Friction torque at joint velocity `qd`: `b q̇ + f_c sign(q̇)` (sign(0) = 0).
    #[inline]
    pub fn friction(&self, qd: f64) -> f64 {
        let s = if qd > 0.0 {
            1.0
        } else if qd < 0.0 {
            -1.0
        } else {
            0.0
        };
        self.viscous * qd + self.coulomb * s
    }
}

/// One 1-DOF joint of the chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Joint {
    /// Joint name (URDF joint name).
    pub name: Name,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Pose of the joint frame in the previous link's frame (the base for joint 0) at `q = 0`.
    pub origin: Transform,
    /// Unit joint axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position and velocity limits.
    pub limits: JointLimits,
    /// Gear, rotor, friction and motor limit.
    pub drive: Drive,
}

impl Joint {
    /// A revolute joint with default limits and drive.
    pub fn revolute(name: &str, origin: Transform, axis: Vector3<f64>) -> Self {
        Self {
            name: Name::new(name),
            kind: JointKind::Revolute,
            origin,
            axis,
            limits: JointLimits::default(),
            drive: Drive::default(),
        }
    }

    /// A prismatic joint with default limits and drive.
    pub fn prismatic(name: &str, origin: Transform, axis: Vector3<f64>) -> Self {
        Self {
            kind: JointKind::Prismatic,
            ..Self::revolute(name, origin, axis)
        }
    }

    /// Sets the limits.
    pub fn with_limits(mut self, limits: JointLimits) -> Self {
        self.limits = limits;
        self
    }

    /// Sets the drive.
    pub fn with_drive(mut self, drive: Drive) -> Self {
        self.drive = drive;
        self
    }

    /// `Some(k)` when this is a revolute joint whose origin has no rotation and whose axis is
    /// `±e_k`: then `X(q).rot` is an elementary rotation about axis `k`, which the dynamics
    /// exploit (most industrial arm descriptions, the shipped presets included, are like this).
    #[inline]
    pub fn elementary_axis(&self) -> Option<usize> {
        if self.kind != JointKind::Revolute || self.origin.rot != Matrix3::identity() {
            return None;
        }
        let a = &self.axis;
        (0..3).find(|&k| a[k].abs() == 1.0 && a[(k + 1) % 3] == 0.0 && a[(k + 2) % 3] == 0.0)
    }

    /// The joint transform `X(q)`: pose of the moving link frame in the previous link frame.
    #[inline]
    pub fn transform(&self, q: f64) -> Transform {
        if let Some(k) = self.elementary_axis() {
            return Transform {
                rot: crate::spatial::elementary_rotation(k, self.axis[k] * q),
                trans: self.origin.trans,
            };
        }
        match self.kind {
            JointKind::Revolute => Transform {
                rot: self.origin.rot * crate::spatial::axis_angle(&self.axis, q),
                trans: self.origin.trans,
            },
            JointKind::Prismatic => Transform {
                rot: self.origin.rot,
                trans: self.origin.trans + self.origin.rot * (self.axis * q),
            },
        }
    }
}

/// A moving link: the joint that drives it and its inertia in the joint frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// Link name (URDF child link of the joint).
    pub name: Name,
    /// The joint between the previous link and this one.
    pub joint: Joint,
    /// Spatial inertia in the joint (= link) frame, including every link rigidly attached to it.
    pub inertia: SpatialInertia,
}

/// Which body a frame is attached to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameParent {
    /// The fixed base.
    Base,
    /// Moving link `i` (0-based, link `i` is driven by joint `i`).
    Link(usize),
}

/// A named frame rigidly attached to a body (a merged fixed link, a sensor, a tool).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Frame name.
    pub name: Name,
    /// Body it moves with.
    pub parent: FrameParent,
    /// Pose in the parent body's frame.
    pub placement: Transform,
}

/// Which frame to evaluate kinematics for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameId {
    /// The frame of moving link `i` (its joint frame).
    Link(usize),
    /// The tool / TCP frame (see [`Model::with_tool`]).
    Tool,
    /// Extra frame number `k` (see [`Model::frame_id`]).
    Extra(usize),
}

/// What went wrong building or changing a [`Model`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelError {
    /// A number of joint `joint` (0-based) is not finite; `field` names it.
    NonFinite {
        /// Joint index, or `usize::MAX` for a model-level field.
        joint: usize,
        /// Which field.
        field: &'static str,
    },
    /// A joint axis has zero length.
    ZeroAxis {
        /// Joint index.
        joint: usize,
    },
    /// A joint origin rotation is not orthonormal with determinant +1.
    NotARotation {
        /// Joint index.
        joint: usize,
    },
    /// A negative mass.
    NegativeMass {
        /// Link index.
        link: usize,
    },
    /// The inertia tensor about the centre of mass has a negative eigenvalue.
    InertiaNotPositive {
        /// Link index.
        link: usize,
        /// The smallest eigenvalue found (kg·m²).
        min_eigenvalue: f64,
    },
    /// A value outside its domain (`lower > upper`, gear ratio ≤ 0, negative friction, …).
    OutOfRange {
        /// Joint index.
        joint: usize,
        /// Which field.
        field: &'static str,
    },
    /// No room for another extra frame (capacity [`MAX_FRAMES`]).
    TooManyFrames,
    /// A frame refers to a link that does not exist.
    NoSuchLink {
        /// The index asked for.
        link: usize,
    },
    /// A reduced model asked for more joints than the full model has, or the frozen angles do not
    /// match the number of removed joints.
    BadReduction {
        /// Joints of the full model.
        full: usize,
        /// Joints asked for.
        reduced: usize,
        /// Frozen values given.
        frozen: usize,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ModelError::NonFinite { joint, field } => {
                write!(f, "joint {joint}: {field} is not finite")
            }
            ModelError::ZeroAxis { joint } => write!(f, "joint {joint}: axis has zero length"),
            ModelError::NotARotation { joint } => {
                write!(f, "joint {joint}: origin rotation is not a proper rotation matrix")
            }
            ModelError::NegativeMass { link } => write!(f, "link {link}: negative mass"),
            ModelError::InertiaNotPositive {
                link,
                min_eigenvalue,
            } => write!(
                f,
                "link {link}: inertia tensor is not positive semi-definite (smallest eigenvalue {min_eigenvalue:e} kg m^2)"
            ),
            ModelError::OutOfRange { joint, field } => {
                write!(f, "joint {joint}: {field} is out of range")
            }
            ModelError::TooManyFrames => {
                write!(f, "too many extra frames (capacity {MAX_FRAMES})")
            }
            ModelError::NoSuchLink { link } => write!(f, "no link {link}"),
            ModelError::BadReduction {
                full,
                reduced,
                frozen,
            } => write!(
                f,
                "cannot reduce a {full}-joint model to {reduced} joints with {frozen} frozen values"
            ),
        }
    }
}

impl core::error::Error for ModelError {}

/// An immutable serial-chain robot model with `N` joints.
///
/// Link `i` is driven by joint `i`; link `i`'s parent is link `i - 1` (the fixed base for `i = 0`).
/// Build with [`Model::new`], then attach a tool with [`Model::with_tool`] and named frames with
/// [`Model::with_frame`]. Algorithms take `&Model<N>` and a [`crate::Data`] workspace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model<const N: usize> {
    name: Name,
    base_name: Name,
    links: [Link; N],
    armature: [f64; N],
    gravity: Vector3<f64>,
    tool: Transform,
    frames: [Frame; MAX_FRAMES],
    n_frames: usize,
}

/// Standard gravity (m/s²) along −z of the base frame.
pub const STANDARD_GRAVITY: f64 = 9.80665;

impl<const N: usize> Model<N> {
    /// Validates `links` and builds the model. Joint axes are normalised; gravity is
    /// `(0, 0, −9.80665)` m/s² in the base frame and the tool frame is the last link's frame.
    pub fn new(name: &str, mut links: [Link; N]) -> Result<Self, ModelError> {
        for (i, l) in links.iter_mut().enumerate() {
            validate_link(i, l)?;
            l.joint.axis /= l.joint.axis.norm();
        }
        let blank = Frame {
            name: Name::EMPTY,
            parent: FrameParent::Base,
            placement: Transform::IDENTITY,
        };
        Ok(Self {
            name: Name::new(name),
            base_name: Name::new("base"),
            armature: core::array::from_fn(|i| links[i].joint.drive.armature()),
            links,
            gravity: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
            tool: Transform::IDENTITY,
            frames: [blank; MAX_FRAMES],
            n_frames: 0,
        })
    }

    /// Model name.
    pub fn name(&self) -> &str {
        self.name.as_str()
    }

    /// Name of the fixed base link.
    pub fn base_name(&self) -> &str {
        self.base_name.as_str()
    }

    /// Sets the name of the base link.
    pub fn with_base_name(mut self, name: &str) -> Self {
        self.base_name = Name::new(name);
        self
    }

    /// The links, base to tip.
    pub fn links(&self) -> &[Link; N] {
        &self.links
    }

    /// Link `i`.
    pub fn link(&self, i: usize) -> &Link {
        &self.links[i]
    }

    /// Joint `i`.
    pub fn joint(&self, i: usize) -> &Joint {
        &self.links[i].joint
    }

    /// Reflected rotor inertia `r² J_m` of every joint (kg·m²).
    pub fn armature(&self) -> &[f64; N] {
        &self.armature
    }

    /// Gravity acceleration in the base frame (m/s²).
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }

    /// Sets gravity (m/s², base frame).
    pub fn with_gravity(mut self, g: Vector3<f64>) -> Result<Self, ModelError> {
        if !g.iter().all(|x| x.is_finite()) {
            return Err(ModelError::NonFinite {
                joint: usize::MAX,
                field: "gravity",
            });
        }
        self.gravity = g;
        Ok(self)
    }

    /// Attaches the tool / TCP frame at `placement` in the last link's frame.
    pub fn with_tool(mut self, placement: Transform) -> Result<Self, ModelError> {
        check_transform(usize::MAX, &placement, "tool placement")?;
        self.tool = placement;
        Ok(self)
    }

    /// The tool frame placement in the last link's frame.
    pub fn tool(&self) -> &Transform {
        &self.tool
    }

    /// Adds a named frame rigidly attached to a body.
    pub fn with_frame(mut self, frame: Frame) -> Result<Self, ModelError> {
        if let FrameParent::Link(i) = frame.parent {
            if i >= N {
                return Err(ModelError::NoSuchLink { link: i });
            }
        }
        check_transform(usize::MAX, &frame.placement, "frame placement")?;
        if self.n_frames == MAX_FRAMES {
            return Err(ModelError::TooManyFrames);
        }
        self.frames[self.n_frames] = frame;
        self.n_frames += 1;
        Ok(self)
    }

    /// The extra frames.
    pub fn frames(&self) -> &[Frame] {
        &self.frames[..self.n_frames]
    }

    /// Finds a frame by name: a link name, `"tool"` for the tool frame, or an extra frame. A name
    /// longer than [`NAME_CAPACITY`](crate::name::NAME_CAPACITY) finds the frame kept under its
    /// prefix (the URDF loader refuses two names that share it).
    pub fn frame_id(&self, name: &str) -> Option<FrameId> {
        let key = Name::new(name);
        if let Some(i) = self.links.iter().position(|l| l.name == key) {
            return Some(FrameId::Link(i));
        }
        if let Some(k) = self.frames().iter().position(|f| f.name == key) {
            return Some(FrameId::Extra(k));
        }
        (name == "tool").then_some(FrameId::Tool)
    }

    /// Index of the joint called `name` (a long name as in [`Model::frame_id`]).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        let key = Name::new(name);
        self.links.iter().position(|l| l.joint.name == key)
    }

    /// Joint-side torque limits `r τ_max,motor` (N·m).
    pub fn link_torque_limits(&self) -> [f64; N] {
        core::array::from_fn(|i| self.links[i].joint.drive.link_torque_limit())
    }

    /// Motor-side torque limits (N·m).
    pub fn motor_torque_limits(&self) -> [f64; N] {
        core::array::from_fn(|i| self.links[i].joint.drive.motor_torque_limit)
    }

    /// Joint velocity limits, link side (rad/s).
    pub fn velocity_limits(&self) -> [f64; N] {
        core::array::from_fn(|i| self.links[i].joint.limits.velocity)
    }

    /// Total mass of the moving links (kg).
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.inertia.mass).sum()
    }

    /// Replaces the inertia of link `i` (payload changes, identification results).
    pub fn with_link_inertia(
        mut self,
        i: usize,
        inertia: SpatialInertia,
    ) -> Result<Self, ModelError> {
        if i >= N {
            return Err(ModelError::NoSuchLink { link: i });
        }
        let mut l = self.links[i];
        l.inertia = inertia;
        validate_link(i, &l)?;
        self.links[i] = l;
        Ok(self)
    }

    /// Replaces the drive of joint `i`.
    pub fn with_drive(mut self, i: usize, drive: Drive) -> Result<Self, ModelError> {
        if i >= N {
            return Err(ModelError::NoSuchLink { link: i });
        }
        let mut l = self.links[i];
        l.joint.drive = drive;
        validate_link(i, &l)?;
        self.links[i] = l;
        self.armature[i] = drive.armature();
        Ok(self)
    }

    /// True when `q` lies within the position limits (inclusive).
    pub fn within_position_limits(&self, q: &[f64; N]) -> bool {
        (0..N).all(|i| {
            let l = &self.links[i].joint.limits;
            q[i] >= l.lower && q[i] <= l.upper
        })
    }
}

fn check_finite(joint: usize, x: f64, field: &'static str) -> Result<(), ModelError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(ModelError::NonFinite { joint, field })
    }
}

fn check_transform(joint: usize, t: &Transform, field: &'static str) -> Result<(), ModelError> {
    if !t.is_finite() {
        return Err(ModelError::NonFinite { joint, field });
    }
    let e = t.rot.transpose() * t.rot - Matrix3::identity();
    if e.norm() > 1e-6 || t.rot.determinant() < 0.0 {
        return Err(ModelError::NotARotation { joint });
    }
    Ok(())
}

/// Checks that a rotational inertia about the centre of mass is positive semi-definite.
pub(crate) fn check_inertia(link: usize, inertia: &SpatialInertia) -> Result<(), ModelError> {
    if !inertia.is_finite() {
        return Err(ModelError::NonFinite {
            joint: link,
            field: "inertia",
        });
    }
    if inertia.mass < 0.0 {
        return Err(ModelError::NegativeMass { link });
    }
    let i_c = crate::spatial::symmetrize(&inertia.inertia_about_com());
    let eig = SymmetricEigen::new(i_c).eigenvalues;
    let min = eig.min();
    // Relative to the quantities the tensor about the centre of mass is computed from (the
    // inertia about the link origin holds m|c|²): a point mass off the origin comes out of
    // `I_o − m [c]ₓᵀ[c]ₓ` as zero ± rounding of that size, not of its own (zero) size.
    let scale = eig
        .iter()
        .chain(inertia.i_o.iter())
        .fold(0.0f64, |a, &b| a.max(b.abs()))
        .max(1e-12);
    if min < -1e-9 * scale {
        return Err(ModelError::InertiaNotPositive {
            link,
            min_eigenvalue: min,
        });
    }
    Ok(())
}

fn validate_link(i: usize, l: &Link) -> Result<(), ModelError> {
    let j = &l.joint;
    check_transform(i, &j.origin, "origin")?;
    if !j.axis.iter().all(|x| x.is_finite()) {
        return Err(ModelError::NonFinite {
            joint: i,
            field: "axis",
        });
    }
    if j.axis.norm() < 1e-9 {
        return Err(ModelError::ZeroAxis { joint: i });
    }
    let lim = &j.limits;
    if lim.lower.is_nan() || lim.upper.is_nan() {
        return Err(ModelError::NonFinite {
            joint: i,
            field: "position limit",
        });
    }
    if lim.lower > lim.upper {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "position limits (lower > upper)",
        });
    }
    if lim.velocity.is_nan() || lim.velocity <= 0.0 {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "velocity limit",
        });
    }
    let d = &j.drive;
    check_finite(i, d.gear_ratio, "gear_ratio")?;
    check_finite(i, d.rotor_inertia, "rotor_inertia")?;
    check_finite(i, d.viscous, "viscous friction")?;
    check_finite(i, d.coulomb, "coulomb friction")?;
    if d.gear_ratio <= 0.0 {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "gear_ratio",
        });
    }
    if d.rotor_inertia < 0.0 {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "rotor_inertia",
        });
    }
    if d.viscous < 0.0 || d.coulomb < 0.0 {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "friction",
        });
    }
    if d.motor_torque_limit.is_nan() || d.motor_torque_limit <= 0.0 {
        return Err(ModelError::OutOfRange {
            joint: i,
            field: "motor_torque_limit",
        });
    }
    check_inertia(i, &l.inertia)
}
