#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod arms;
pub mod camera;
pub mod controller;
pub mod episode;
pub mod estimation;
#[cfg(feature = "mcap")]
pub mod mcap_json;
pub mod metrics;
pub mod paper;
pub mod plant;
#[cfg(feature = "plot")]
pub mod plot;
#[cfg(feature = "rapier")]
pub mod rapier;
#[cfg(feature = "mcap")]
pub mod record;
pub mod rendered;
pub mod rng;
pub mod scenario;
pub mod suite;
pub mod target;
mod target_paths;

pub use camera::{CameraConfig, CameraSensor, Features, VisionMeasurement};
pub use controller::{
    ControlInput, ControlOutput, Controller, JointPd, KvsController, TargetEstimate, VisionIkPd,
};
pub use episode::{Episode, JointReference, ReferenceServo, Tick};
pub use estimation::{compare_estimators, EstimatorComparison, EstimatorProbe};
pub use metrics::{Clearance, Metrics, MetricsConfig};
pub use plant::{FlexibleJoints, FrictionTruth, JointMeasurement, Plant, PlantConfig, PlantState};
pub use scenario::{RunLog, RunOutcome, Scenario, TickRecord};
pub use target::{HandHeld, Pendulum, PendulumConfig, Tabulated, Target, TargetState};

pub use kvs_core;

/// Errors of configuration and construction. Run-time outcomes are in [`RunOutcome`].
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// A configuration field is out of range.
    Config {
        /// Field name (dotted path).
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
        /// Joint, sample or marker index where it applies.
        index: Option<usize>,
    },
    /// A non-finite number where a finite one is needed.
    NonFinite {
        /// What was not finite.
        what: &'static str,
    },
    /// The robot model rejected a change (payload, inertia).
    Model(kvs_core::ModelError),
    /// A pose the inverse kinematics cannot reach.
    Unreachable,
    /// The plant state became non-finite; the step was undone.
    Diverged,
    /// An I/O error while writing a recording or a plot.
    Io(String),
    /// The rendered camera or its detector refused a setting or an input.
    Vision(String),
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config {
                field,
                reason,
                index: Some(i),
            } => write!(f, "{field}[{i}]: {reason}"),
            Self::Config { field, reason, .. } => write!(f, "{field}: {reason}"),
            Self::NonFinite { what } => write!(f, "{what}: not finite"),
            Self::Model(e) => write!(f, "model: {e}"),
            Self::Unreachable => write!(f, "pose not reachable by the inverse kinematics"),
            Self::Diverged => write!(f, "plant state diverged (non-finite)"),
            Self::Io(e) => write!(f, "i/o: {e}"),
            Self::Vision(e) => write!(f, "camera.imaging: {e}"),
        }
    }
}

impl std::error::Error for SimError {}

impl SimError {
    /// A [`SimError::Config`] for `field` without an index.
    pub fn config(field: &'static str, reason: &'static str) -> Self {
        Self::Config {
            field,
            reason,
            index: None,
        }
    }
}

impl From<kvs_core::ModelError> for SimError {
    fn from(e: kvs_core::ModelError) -> Self {
        Self::Model(e)
    }
}

impl From<std::io::Error> for SimError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e.to_string())
    }
}
