//! Why a URDF was not loaded.

use std::string::String;
use std::vec::Vec;

use crate::model::ModelError;

/// Why a URDF could not be turned into a model. Every variant names the element at fault.
#[derive(Clone, Debug, PartialEq)]
pub enum UrdfError {
    /// The file could not be read.
    Io {
        /// Path.
        path: String,
        /// OS message.
        message: String,
    },
    /// Not well-formed XML or not a URDF `<robot>`.
    Parse {
        /// Parser message (with position where the parser gives one).
        message: String,
    },
    /// A joint type kvs does not handle (`floating`, `planar`, `spherical`, or unknown).
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The `type` attribute.
        kind: String,
        /// Line in the file (1-based), 0 if unknown.
        line: u32,
    },
    /// Two links or two joints share a name.
    Duplicate {
        /// `"link"` or `"joint"`.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// Two link or joint names that differ only after [`crate::name::NAME_CAPACITY`] bytes, the
    /// length a model keeps.
    NameCapacity {
        /// `"link"` or `"joint"`.
        what: &'static str,
        /// The names.
        names: [String; 2],
    },
    /// A joint refers to a link that does not exist.
    UnknownLink {
        /// Joint name.
        joint: String,
        /// Missing link.
        link: String,
    },
    /// A link is the child of two joints.
    TwoParents {
        /// Link name.
        link: String,
    },
    /// Not exactly one root link (several trees, or a cycle).
    Root {
        /// Links without a parent.
        roots: Vec<String>,
    },
    /// Joints that form a cycle: these links are not below the root.
    Cycle {
        /// The links not reached from the root (up to 8).
        links: Vec<String>,
    },
    /// The moving joints do not form one chain: `link`'s body has several moving children.
    NonSerial {
        /// Body (link) where the chain branches.
        link: String,
        /// Moving joints leaving it.
        joints: Vec<String>,
    },
    /// The number of moving joints differs from `N`.
    DofMismatch {
        /// `N` asked for.
        expected: usize,
        /// Moving joints found, base to tip.
        found: Vec<String>,
    },
    /// A number is NaN or infinite where it must be finite.
    NonFinite {
        /// Element (`joint 'x'` or `link 'y'`).
        element: String,
        /// Field.
        field: &'static str,
    },
    /// A link's mass is negative or its inertia tensor is not positive semi-definite.
    BadInertia {
        /// Link name.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A `<transmission>` value is invalid.
    Transmission {
        /// Joint name.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A locked joint or the tool frame was not found, or the tool is not on the last link.
    Option {
        /// What is wrong.
        reason: String,
    },
    /// The URDF's moving joints are more than kvs's run-time models hold
    /// ([`crate::dof::MAX_DOF`]), or none.
    UnsupportedDof(crate::dof::DofError),
    /// A value is finite but outside what any robot has (a hostile or corrupted file): it
    /// would overflow the dynamics.
    Implausible {
        /// Element (`joint 'x'`, `link 'y'`, `transmission of joint 'z'`).
        element: String,
        /// Field.
        field: &'static str,
        /// The value.
        value: f64,
        /// The accepted range.
        bound: &'static str,
    },
    /// The chain's joint-space mass matrix is not positive definite (a massless chain, or
    /// links whose masses do not load some joint): forward dynamics would divide by zero.
    SingularMass {
        /// The first joint, base to tip, whose pivot fails.
        joint: String,
    },
    /// The assembled model failed validation; `element` says where.
    Model {
        /// Element (joint name).
        element: String,
        /// The model error.
        error: ModelError,
    },
}

impl core::fmt::Display for UrdfError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            UrdfError::Io { path, message } => write!(f, "cannot read '{path}': {message}"),
            UrdfError::Parse { message } => write!(f, "URDF parse error: {message}"),
            UrdfError::UnsupportedJoint { joint, kind, line } => {
                write!(f, "joint '{joint}' (line {line}): unsupported joint type '{kind}'")
            }
            UrdfError::Duplicate { what, name } => write!(f, "duplicate {what} name '{name}'"),
            UrdfError::NameCapacity { what, names: [a, b] } => write!(
                f,
                "{what} names '{a}' and '{b}' share their first {} bytes, the length kvs keeps (NAME_CAPACITY): rename one",
                crate::name::NAME_CAPACITY
            ),
            UrdfError::UnknownLink { joint, link } => write!(f, "joint '{joint}' refers to unknown link '{link}'"),
            UrdfError::TwoParents { link } => write!(f, "link '{link}' is the child of more than one joint"),
            UrdfError::Root { roots } if roots.is_empty() => write!(
                f,
                "no root link: the URDF has no links, or its joints form a cycle"
            ),
            UrdfError::Cycle { links } => write!(
                f,
                "the joints form a cycle: links {links:?} are not below the root"
            ),
            UrdfError::Root { roots } => write!(
                f,
                "expected exactly one root link (a link no joint has as its child), found {}: {roots:?}",
                roots.len()
            ),
            UrdfError::NonSerial { link, joints } => write!(
                f,
                "not a serial chain: link '{link}' has moving child joints {joints:?} (name the tool link — `tool=` in Python, `UrdfOptions::tool_frame` in Rust — to control the chain to it with the rest locked, or lock the extra joints: `locked=` / `UrdfOptions::locked_joints`)"
            ),
            UrdfError::DofMismatch { expected, found } => {
                write!(f, "expected {expected} moving joints, found {}: {found:?}", found.len())
            }
            UrdfError::NonFinite { element, field } => write!(f, "{element}: {field} is not finite"),
            UrdfError::BadInertia { link, reason } => write!(f, "link '{link}': {reason}"),
            UrdfError::Transmission { joint, reason } => write!(f, "transmission of joint '{joint}': {reason}"),
            UrdfError::Option { reason } => write!(f, "{reason}"),
            UrdfError::UnsupportedDof(e) => write!(f, "{e}"),
            UrdfError::Model { element, error } => write!(f, "{element}: {error}"),
            UrdfError::Implausible { element, field, value, bound } => {
                write!(f, "{element}: {field} {value:e} is outside {bound}")
            }
            UrdfError::SingularMass { joint } => write!(
                f,
                "the mass matrix is not positive definite at joint '{joint}': no mass moves with it (give the links their inertials)"
            ),
        }
    }
}

impl std::error::Error for UrdfError {}
