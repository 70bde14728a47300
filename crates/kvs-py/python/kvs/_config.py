"""Dataclass-like configuration objects.

Each config is the Rust struct's serde form (the keys of ``configs/m16ib_fig6.toml``), held as
nested dicts and validated by the Rust core on every change: an invalid value raises
:class:`kvs.ConfigError` naming the field, and the object keeps its previous, valid value.
Nested groups are reached by attribute (``cfg.gains.position``) or item (``cfg["gains"]``).
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any, Dict, Iterator, List

from . import _kvs
from ._errors import ConfigError

__all__ = [
    "ControllerConfig",
    "VsdcConfig",
    "RdcConfig",
    "OptimalConfig",
    "QpConfig",
    "KvsGains",
]


def _merge(base: Dict[str, Any], changes: Dict[str, Any], path: str = "") -> None:
    for k, v in changes.items():
        if isinstance(v, _Group):
            v = v.to_dict()
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            # A change of variant ("kind") replaces the group; otherwise merge key by key.
            if "kind" in v and v.get("kind") != base[k].get("kind"):
                base[k] = copy.deepcopy(v)
            else:
                _merge(base[k], v, f"{path}{k}.")
        else:
            if hasattr(v, "tolist"):
                v = v.tolist()
            base[k] = copy.deepcopy(v)


class _Group:
    """A view of one nested group of a configuration."""

    __slots__ = ("_root", "_path")

    def __init__(self, root: "_Config", path: List[str]):
        object.__setattr__(self, "_root", root)
        object.__setattr__(self, "_path", path)

    def _node(self) -> Dict[str, Any]:
        d = self._root._data
        for k in self._path:
            d = d[k]
        return d

    def __getattr__(self, name: str) -> Any:
        node = self._node()
        if name not in node:
            where = ".".join(self._path)
            raise AttributeError(f"{where} has no field {name!r}; fields: {sorted(node)}")
        v = node[name]
        return _Group(self._root, self._path + [name]) if isinstance(v, dict) else copy.deepcopy(v)

    def __setattr__(self, name: str, value: Any) -> None:
        change: Dict[str, Any] = {name: value}
        for k in reversed(self._path):
            change = {k: change}
        self._root._apply(change)

    __getitem__ = __getattr__
    __setitem__ = __setattr__

    def __iter__(self) -> Iterator[str]:
        return iter(self._node())

    def __dir__(self) -> List[str]:
        return sorted(self._node())

    def to_dict(self) -> Dict[str, Any]:
        """A deep copy of the group as plain dicts and lists."""
        return copy.deepcopy(self._node())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, _Group):
            return self.to_dict() == other.to_dict()
        if isinstance(other, dict):
            return self.to_dict() == other
        return NotImplemented

    def __repr__(self) -> str:
        return f"{'.'.join(self._path)}={self._node()!r}"


def _first_bad(x: Any, path: List[str]):
    """The first value a configuration cannot hold (NaN, infinity, a non-number), by its dotted
    key: ``("gains.position[1]", "not finite (nan)")``, or None."""
    where = ".".join(path).replace(".[", "[") or "(root)"
    if isinstance(x, dict):
        for k, v in x.items():
            if not isinstance(k, str):
                return (where, f"key {k!r} is not a string")
            r = _first_bad(v, path + [k])
            if r is not None:
                return r
        return None
    if isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            r = _first_bad(v, path + [f"[{i}]"])
            if r is not None:
                return r
        return None
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return None
    if isinstance(x, (int, float)):
        return None if math.isfinite(x) else (where, f"not finite ({x})")
    try:
        f = float(x)  # numpy scalars
    except (TypeError, ValueError):
        return (where, f"expected a number, a bool, a string or a list, got {type(x).__name__}")
    return None if math.isfinite(f) else (where, f"not finite ({f})")


def _builtin(x: Any):
    """numpy scalars and arrays as the plain numbers and lists JSON holds."""
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} is not a configuration value")


class _Config:
    _kind = ""
    __slots__ = ("_data",)

    def __init__(self, **fields: Any):
        data = json.loads(_kvs.config_default(self._kind))
        _merge(data, fields)
        object.__setattr__(self, "_data", self._normalized(data))

    def _normalized(self, data: Dict[str, Any]) -> Dict[str, Any]:
        bad = _first_bad(data, [])
        if bad is not None:
            where, why = bad
            raise ConfigError(f"{self._kind} config: {where}: {why}")
        text = json.dumps(data, allow_nan=False, default=_builtin)
        return json.loads(_kvs.config_normalize(self._kind, text))

    def _apply(self, changes: Dict[str, Any]) -> None:
        data = copy.deepcopy(self._data)
        _merge(data, changes)
        # Validate first: on error the object keeps its previous (valid) value.
        object.__setattr__(self, "_data", self._normalized(data))

    @classmethod
    def from_dict(cls, d: Dict[str, Any]):
        """From a (possibly partial) dict in the serde/TOML layout; missing keys take defaults."""
        return cls(**d)

    def to_dict(self) -> Dict[str, Any]:
        """The full configuration as plain dicts and lists."""
        return copy.deepcopy(self._data)

    def to_json(self) -> str:
        """The full configuration as JSON (the Rust core's serde form)."""
        return json.dumps(self._data)

    def replace(self, **changes: Any):
        """A validated copy with ``changes`` merged in (nested dicts merge key by key)."""
        new = copy.copy(self)
        object.__setattr__(new, "_data", copy.deepcopy(self._data))
        new._apply(changes)
        return new

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        if name not in self._data:
            raise AttributeError(
                f"{type(self).__name__} has no field {name!r}; fields: {sorted(self._data)}"
            )
        v = self._data[name]
        return _Group(self, [name]) if isinstance(v, dict) else copy.deepcopy(v)

    def __setattr__(self, name: str, value: Any) -> None:
        self._apply({name: value})

    __getitem__ = __getattr__
    __setitem__ = __setattr__

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __dir__(self) -> List[str]:
        return sorted(set(self._data) | set(type(self).__dict__) | {"to_dict", "replace"})

    def __eq__(self, other: object) -> bool:
        if type(other) is type(self):
            return self._data == other._data  # type: ignore[attr-defined]
        return NotImplemented

    def __copy__(self):
        new = object.__new__(type(self))
        object.__setattr__(new, "_data", copy.deepcopy(self._data))
        return new

    def __deepcopy__(self, memo: Dict[int, Any]):
        return self.__copy__()

    def __repr__(self) -> str:
        return f"kvs.{type(self).__name__}({self._data!r})"


class ControllerConfig(_Config):
    """Configuration of the cascade :class:`kvs.Controller` (Rust ``kvs_core::ControllerConfig``).

    SI units throughout (m, rad, s, N·m link side). Fields (nested groups by attribute):

    - ``dt`` (s): nominal control period, 0.001.
    - ``lead`` (s): lead of the target-velocity feedforward, 0.016.
    - ``law``: ``{"kind": "tailored", "wrist_gain" (1/s), "arm_damping", "wrist_damping"}`` —
      eq. (9) for 6-DOF spherical-wrist arms; ``{"kind": "jacobian", "features": "pose" |
      "position", "damping"}`` — eq. (3), any arm; ``{"kind": "pose", "damping", "posture_gain"
      (1/s), "limit_gain" (1/s), "limit_band"}`` — the pose law for any arm (offset wrists, 7
      joints: a null-space posture and limit task); ``{"kind": "optimal", "tailored", "optimal"}``
      — the QP law (10)–(13): J1..J3 planned on a spherical-wrist arm, every joint of any other
      6- or 7-joint arm.
    - ``look_at``: ``enabled``, ``far`` (m), ``near`` (m) — during the approach, turn the camera
      toward the target (off by default).
    - ``search``: ``enabled``, ``watch_point`` [3] (m, base frame), ``gain`` (1/s), ``max_rate``
      (rad/s), ``max_speed`` (m/s), ``ramp`` (s) — engaged without an estimate, turn the camera
      toward where the target was last seen, or toward ``watch_point`` before that (off by
      default: it moves the arm while nothing is seen).
    - ``gains``: ``position`` [3], ``rotation`` [3] per axis of ``frame`` (``"base"`` or
      ``"target"``); with ``switching.kind = "linear"`` in 1/s, with ``"boundary_layer"`` the
      largest speeds (m/s, rad/s) and ``position_width`` (m), ``rotation_width`` (rad) the linear
      zone.
    - ``dsc``: ``time_constant`` (s), ``max_deviation`` (rad).
    - ``rdc``: ``law`` = ``{"kind": "robust", "gain" (rad/s²), "width" (rad/s)}`` or ``{"kind":
      "pid", "kp" (1/s²), "kd" (1/s), "ki" (1/s³), "integral_limit" (rad·s)}``; ``friction``;
      ``torque_fraction`` (of the limits).
    - ``limits``: ``velocity_fraction``, ``position_margin`` (rad), ``position_gain`` (1/s),
      ``reference_torque_fraction`` (of the torque limits the references may ask; 0: off).
    - ``modes``: ``auto_engage``, ``track_enter``/``track_exit`` (m), ``hold_gain`` (1/s),
      ``stop_time`` (s), ``joint_timeout`` (s), ``safe_torque_fraction``, ``engage_ramp`` (s).
    - ``vsdc``: the estimator, see :class:`VsdcConfig`.

    Presets of the paper: :meth:`fig6`, :meth:`fig7_equal`, :meth:`fig7_reduced`, :meth:`fig8`,
    :meth:`optimal`. TOML: :meth:`from_toml`, :meth:`to_toml` (the ``kvs-controller`` format).
    """

    _kind = "controller"
    __slots__ = ()

    @classmethod
    def preset(cls, name: str) -> "ControllerConfig":
        """A preset by name: ``fig6``, ``fig7_equal``, ``fig7_reduced``, ``fig8``, ``fig10``,
        ``fig10_jacobian``, ``fig12``, ``fig12_frozen``, ``fig12_baseline``."""
        return cls.from_dict(json.loads(_kvs.config_preset(name)))

    @classmethod
    def fig6(cls) -> "ControllerConfig":
        """Fig. 6: boundary-layer sliding law, tailored (9), robust RDC, pendulum VSDC."""
        return cls.preset("fig6")

    @classmethod
    def fig7_equal(cls) -> "ControllerConfig":
        """Fig. 7: linear law at 3 1/s in the workpiece frame, equal on all axes."""
        return cls.preset("fig7_equal")

    @classmethod
    def fig7_reduced(cls) -> "ControllerConfig":
        """Fig. 7: as :meth:`fig7_equal` with the approach-axis gain reduced to 1 1/s."""
        return cls.preset("fig7_reduced")

    @classmethod
    def fig8(cls) -> "ControllerConfig":
        """Fig. 8: a blindly set high linear gain (25 1/s), engaged without the ramp."""
        return cls.preset("fig8")

    @classmethod
    def fig10(cls) -> "ControllerConfig":
        """Fig. 10: the optimal law on the planar arm (80 % torque budget, RDC robust gain
        20 rad/s², Singer VSDC); for the ``planar2_hand`` scenario."""
        return cls.preset("fig10")

    @classmethod
    def fig10_jacobian(cls) -> "ControllerConfig":
        """Fig. 10's comparison: the generic Jacobian position law at a linear 8 1/s."""
        return cls.preset("fig10_jacobian")

    @classmethod
    def fig12(cls) -> "ControllerConfig":
        """Fig. 12: the Fig. 8 settings with the optimal law (one re-linearisation pass, plans
        once the estimate settled, J1..J3 planned to 85 % of the torque limits), RDC's feedback
        scaled into the torque headroom, VSDC at 3 mm position noise (the camera's 1 mm plus
        the flexible joints' camera-pose error)."""
        return cls.preset("fig12")

    @classmethod
    def fig12_frozen(cls) -> "ControllerConfig":
        """:meth:`fig12` with ``M, C, G`` frozen at each period's start (the paper's (12))."""
        return cls.preset("fig12_frozen")

    @classmethod
    def fig12_baseline(cls) -> "ControllerConfig":
        """Fig. 12's baseline: the tailored law of :meth:`fig6` with Fig. 12's VSDC noise and a
        1.2 s engagement ramp, hand-tuned to just avoid saturation."""
        return cls.preset("fig12_baseline")

    @classmethod
    def optimal(cls, **optimal: Any) -> "ControllerConfig":
        """The constrained-optimal law (10)–(13) with its defaults (``optimal`` overrides them)."""
        cfg = cls()
        law = {"kind": "optimal", "tailored": cfg.law.to_dict(), "optimal": OptimalConfig(**optimal).to_dict()}
        law["tailored"].pop("kind", None)
        return cls(law=law)

    @classmethod
    def from_toml(cls, text: str) -> "ControllerConfig":
        """Parses TOML text (unknown keys are errors)."""
        return cls.from_dict(json.loads(_kvs.config_from_toml(text)))

    @classmethod
    def load(cls, path: str) -> "ControllerConfig":
        """Reads a TOML file."""
        with open(path, encoding="utf-8") as f:
            return cls.from_toml(f.read())

    def to_toml(self) -> str:
        """The configuration as TOML."""
        return _kvs.config_to_toml(self.to_json())


class VsdcConfig(_Config):
    """Configuration of the VSDC estimator (Rust ``kvs_core::vsdc::VsdcConfig``).

    Fields: ``meas_pos_std`` [3] (m, camera axes), ``init_vel_std`` (m/s), ``init_accel_std``
    (m/s²), ``gate`` (χ², 3 dof), ``max_outliers``, ``max_latency`` (s), ``future_tolerance``
    (s), ``stale_after`` (s), ``restart_after`` (s), ``max_substep`` (s); ``model`` =
    ``{"kind": "oscillator" | "pendulum" | "singer" | "constant_velocity", ...}`` (the target
    motion model; frequencies in rad/s); ``orientation`` (rotation filter: ``meas_std`` rad,
    ``ang_accel_psd`` rad²/s³, ``swing``) or ``null`` for position only.
    """

    _kind = "vsdc"
    __slots__ = ()


class RdcConfig(_Config):
    """Configuration of :class:`kvs.Rdc`: ``law`` (``robust``: ``gain`` rad/s², ``width``
    rad/s; ``pid``: ``kp`` 1/s², ``kd`` 1/s, ``ki`` 1/s³, ``integral_limit`` rad·s),
    ``friction`` (add the model's friction), ``torque_fraction`` (of the link-side limits)."""

    _kind = "rdc"
    __slots__ = ()


class OptimalConfig(_Config):
    """Configuration of the optimal law: ``qp`` (:class:`QpConfig`), ``feedback`` [k_p 1/s²,
    k_d 1/s] of eq. (13), ``torque_share`` (of RDC's ``torque_fraction`` of the limits, the
    plans' torque bound; their velocity bound is ``limits.velocity_fraction``)."""

    _kind = "optimal"
    __slots__ = ()


class QpConfig(_Config):
    """The QP of eqs. (10)–(12): ``horizon`` N (steps), ``lambda`` terminal weight, ``mu``
    velocity weight (s²), ``sliding_gain`` Λ (1/s; the velocity term on ``ė + Λe``, 0: the
    paper's), ``regularization`` ε on q̈ (s⁴), ``rate_weight`` ρ on the changes of q̈ (s⁴; 0:
    off), Clarabel ``tolerance`` and
    ``max_iter``, ``block``: move blocking (q̈ held over this many steps; must divide the
    horizon; the optimal law uses 11), ``slack_penalty`` (0: hard torque limits),
    ``unconstrained_path`` (default on: a period with no active bound is solved exactly from a
    cached factorisation, without Clarabel)."""

    _kind = "qp"
    __slots__ = ()


class KvsGains(_Config):
    """KVS gains: ``position`` [3], ``rotation`` [3] per axis of ``frame`` (``base`` /
    ``target``); ``switching`` ``linear`` (gains in 1/s) or ``boundary_layer`` (gains are the
    largest speeds, m/s and rad/s; ``position_width`` m, ``rotation_width`` rad)."""

    _kind = "gains"
    __slots__ = ()

    @classmethod
    def linear(cls, k: float) -> "KvsGains":
        """The linear law at ``k`` 1/s on every axis, base frame."""
        return cls(position=[k] * 3, rotation=[k] * 3, switching={"kind": "linear"})
