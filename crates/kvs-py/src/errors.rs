//! Raising the `kvs` exception tree (defined in Python, `kvs/_errors.py`) from Rust.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyType;

/// The classes of `kvs._errors`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Kind {
    Model,
    Urdf,
    Config,
    Estimator,
    Kinematics,
    Controller,
    Sim,
    Ipc,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::Model => "ModelError",
            Kind::Urdf => "UrdfError",
            Kind::Config => "ConfigError",
            Kind::Estimator => "EstimatorError",
            Kind::Kinematics => "KinematicsError",
            Kind::Controller => "ControllerError",
            Kind::Sim => "SimError",
            Kind::Ipc => "IpcError",
        }
    }
}

/// A `kvs.<Kind>Error` carrying `msg`. Falls back to `RuntimeError` if the Python package is
/// not importable (the extension used on its own).
pub(crate) fn kvs_err(kind: Kind, msg: impl Into<String>) -> PyErr {
    let msg = msg.into();
    Python::attach(|py| {
        let class = py
            .import("kvs._errors")
            .and_then(|m| m.getattr(kind.class_name()))
            .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
        match class {
            Ok(c) => PyErr::from_type(c, msg),
            Err(_) => PyRuntimeError::new_err(format!("{}: {msg}", kind.class_name())),
        }
    })
}

/// `ValueError(msg)`.
pub(crate) fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
