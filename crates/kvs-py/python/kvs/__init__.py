"""kvs: kinematic visual servoing for vision-guided robot manipulators.

The Rust controller of Wang, Lin and Tomizuka, *Design of Kinematic Controller for Real-time
Vision Guided Robot Manipulators*, from Python:

- :class:`Model` — robot models (presets, URDF), kinematics and dynamics on numpy arrays,
  batched over many states.
- :class:`Vsdc`, :class:`JacobianKvs`, :class:`OptimalKvs`, :class:`Rdc` — the pieces;
  :class:`Controller` — the whole 1 kHz cascade.
- :mod:`kvs.sim` — the paper's scenarios simulated in Rust; :class:`kvs.sim.Env`, the same
  simulator as a gymnasium environment for your own controller (registered as
  ``kvs/M16ibSwinging-v0`` and ``kvs/Planar2Hand-v0``).
- :func:`sweep` — the robustness suite's cases × laws × seeds (yours beside kvs's) on threads
  or a Ray cluster, into a pandas DataFrame.
- :mod:`kvs.ipc` — publish vision measurements to, and read the status of, a running
  ``kvs-controller`` process (shared memory).
- Config objects (:class:`ControllerConfig`, ...) with units in their docstrings.
- Errors: :class:`KvsError` and subclasses; bad arrays raise ``ValueError``.
"""

from __future__ import annotations

from . import _kvs
from ._config import ControllerConfig, KvsGains, OptimalConfig, QpConfig, RdcConfig, VsdcConfig
from ._control import Controller, JacobianKvs, Model, Observation, OptimalKvs, Rdc, Vsdc
from ._errors import (
    ConfigError,
    ControllerError,
    EstimatorError,
    IpcError,
    KinematicsError,
    KvsError,
    ModelError,
    SimError,
    UrdfError,
)
from . import ipc, sim
from .env import register as _register
from .sweep import sweep, sweep_summary

_register()

__version__ = _kvs.__version__

__all__ = [
    "Model",
    "Observation",
    "Controller",
    "Vsdc",
    "Rdc",
    "JacobianKvs",
    "OptimalKvs",
    "ControllerConfig",
    "VsdcConfig",
    "RdcConfig",
    "OptimalConfig",
    "QpConfig",
    "KvsGains",
    "KvsError",
    "ModelError",
    "UrdfError",
    "ConfigError",
    "EstimatorError",
    "KinematicsError",
    "ControllerError",
    "SimError",
    "IpcError",
    "sim",
    "ipc",
    "sweep",
    "sweep_summary",
]
