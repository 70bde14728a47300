#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod camera;
pub mod controller;
pub mod data;
pub mod dsc;
pub mod dynamics;
pub mod imaging;
pub mod kinematics;
pub mod kvs;
pub mod model;
pub mod name;
#[cfg(feature = "qp")]
pub mod optimal;
pub mod presets;
#[cfg(feature = "qp")]
pub mod qp;
pub mod rdc;
pub mod reduced;
pub mod spatial;
#[cfg(feature = "urdf")]
pub mod urdf;
pub mod vsdc;
pub mod wrist;

pub use controller::{Controller, ControllerConfig, Input, Output};
pub use data::Data;
pub use model::{
    Drive, Frame, FrameId, FrameParent, Joint, JointKind, JointLimits, Link, Model, ModelError,
};
pub use name::Name;
pub use spatial::{Force, Motion, SpatialInertia, Transform};

/// Re-export of the linear-algebra crate used in the API.
pub use nalgebra;
