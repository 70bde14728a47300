"""The exception tree of kvs. Every error the Rust core reports arrives as one of these."""

from __future__ import annotations

__all__ = [
    "KvsError",
    "ModelError",
    "UrdfError",
    "ConfigError",
    "EstimatorError",
    "KinematicsError",
    "ControllerError",
    "SimError",
    "IpcError",
]


class KvsError(Exception):
    """Base class of every kvs error."""


class ModelError(KvsError):
    """A robot model is invalid or a change to it was rejected (inertia, limits, tool)."""


class UrdfError(ModelError):
    """A URDF file could not be read or turned into a model; the message names the element."""


class ConfigError(KvsError, ValueError):
    """A configuration value is out of range or has the wrong type; the message names the field."""


class EstimatorError(KvsError):
    """The VSDC estimator rejected its configuration or an input."""


class KinematicsError(KvsError, ValueError):
    """A pose the closed-form inverse kinematics cannot reach, or a model without one."""


class ControllerError(KvsError):
    """The controller rejected its configuration, model or an input."""


class SimError(KvsError):
    """A scenario could not be built or run."""


class IpcError(KvsError):
    """Shared-memory transport errors (the standalone controller process)."""
