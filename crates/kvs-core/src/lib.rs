#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod camera;
pub mod controller;
pub mod data;
pub mod dof;
pub mod dsc;
pub mod dynamics;
mod error;
pub mod imaging;
pub mod kinematics;
pub mod kvs;
mod math;
pub mod model;
pub mod name;
#[cfg(feature = "qp")]
pub mod optimal;
pub mod presets;
#[cfg(feature = "qp")]
pub mod qp;
pub mod rdc;
pub mod reduced;
pub mod so3;
pub mod spatial;
#[cfg(feature = "urdf")]
pub mod urdf;
pub mod vsdc;
pub mod wrist;

pub use controller::{
    ActiveLaw, Controller, ControllerConfig, ControllerError, Fault, FaultCounts, Input, Law, Mode,
    Output, Telemetry,
};
pub use data::Data;
pub use error::FieldError;
pub use model::{
    Drive, Frame, FrameId, FrameParent, Joint, JointKind, JointLimits, Link, Model, ModelError,
};
pub use name::Name;
pub use spatial::{Force, Motion, SpatialInertia, Transform};
pub use vsdc::{CameraMount, CameraObservation, Estimate};

/// What a 1 kHz loop needs, in one import: `use kvs_core::prelude::*;`.
pub mod prelude {
    pub use crate::controller::{
        ActiveLaw, Controller, ControllerConfig, ControllerError, Fault, Input, Law, Mode, Output,
        Telemetry, Vision,
    };
    pub use crate::kinematics::{forward_kinematics, frame_pose};
    pub use crate::model::{FrameId, Model};
    pub use crate::nalgebra::{Matrix3, SVector, Vector3};
    pub use crate::presets;
    pub use crate::spatial::Transform;
    pub use crate::vsdc::{CameraMount, CameraObservation, Estimate};
    pub use crate::Data;
}

/// Re-export of the linear-algebra crate used in the API.
pub use nalgebra;
