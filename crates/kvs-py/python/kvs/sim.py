"""Scenarios of the paper, simulated in Rust (flexible joints, friction and inertia errors,
torque saturation, an eye-in-hand camera at 30 Hz with 33 ms latency), results as numpy arrays.

>>> import kvs
>>> r = kvs.sim.run("m16ib_swinging", kvs.ControllerConfig.fig6(), duration=2.0)
>>> r.metrics["rms_position"]  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _kvs
from ._config import ControllerConfig
from ._control import _config

__all__ = ["run", "scenarios", "Result", "presets", "Env", "KvsPolicy"]


def scenarios() -> List[str]:
    """Names of the built-in scenarios."""
    return list(_kvs.scenario_names())


def presets() -> List[str]:
    """Controller presets of the paper's figures."""
    return ["fig6", "fig7_equal", "fig7_reduced", "fig8"]


@dataclass
class Result:
    """One run: ``log`` (per-tick arrays, first axis time), ``metrics`` (dict), and scalars."""

    scenario: str
    controller: str
    dt: float
    outcome: str
    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    log: Dict[str, Any] = field(repr=False)
    metrics: Dict[str, Any] = field(repr=False)
    #: The main job's measures, the same window as ``m16ib_swinging`` prints: ``engaged_at``,
    #: ``time_to_5mm`` (after engagement), ``rms_position``, ``max_position`` (m),
    #: ``rms_orientation`` (rad) from 2 s after engagement, ``fraction_within_5mm``.
    engagement: Dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.log["t"]

    def columns(self) -> Dict[str, np.ndarray]:
        """The log as flat 1-D columns (``q_0``, ``q_1``, ..., ``position_error_x``...), the
        layout ``pandas.DataFrame(result.columns())`` wants."""
        out: Dict[str, np.ndarray] = {}
        axes = "xyz"
        for k, v in self.log.items():
            a = np.asarray(v)
            if a.ndim == 1:
                out[k] = a
            elif a.ndim == 2:
                n = a.shape[1]
                names = axes if n == 3 and ("position" in k or "velocity" in k or "error" in k) else None
                for i in range(n):
                    out[f"{k}_{names[i] if names else i}"] = a[:, i]
            elif a.ndim == 3:
                for i in range(a.shape[1]):
                    for j in range(a.shape[2]):
                        out[f"{k}_{i}{j}"] = a[:, i, j]
        return out

    @classmethod
    def _from_dict(cls, d: Dict[str, Any]) -> "Result":
        return cls(
            scenario=d["scenario"],
            controller=d["controller"],
            dt=d["dt"],
            outcome=d["outcome"],
            torque_limits=np.asarray(d["torque_limits"]),
            velocity_limits=np.asarray(d["velocity_limits"]),
            log=d["log"],
            metrics=d["metrics"],
            engagement=d.get("engagement", {}),
        )

    def to_pandas(self):
        """A ``pandas.DataFrame`` of :meth:`columns`, indexed by time (needs pandas)."""
        import pandas as pd  # optional dependency

        df = pd.DataFrame(self.columns())
        return df.set_index("t")


def run(
    scenario: str = "m16ib_swinging",
    config: Union[ControllerConfig, Dict[str, Any], str, None] = None,
    *,
    controller: str = "kvs",
    duration: Optional[float] = None,
    start: Optional[Tuple[float, Sequence[float], float]] = None,
    mcap: Optional[Union[str, os.PathLike]] = None,
    converge_threshold: float = 0.005,
    options: Optional[Dict[str, Dict[str, Any]]] = None,
) -> Result:
    """Runs a scenario (GIL released) and returns its log and metrics.

    - ``scenario``: ``"m16ib_swinging"`` (the 6-DOF arm and the swinging workpiece, Figs. 6–8)
      or ``"planar2_conveyor"`` (the 2-DOF planar arm with a point sensor), or ``"planar2_hand"``
      (the same arm following a target moved by hand, Fig. 10).
    - ``config``: the controller configuration (default: Fig. 6), or a preset name.
    - ``controller``: ``"kvs"`` (the cascade) or ``"baseline"`` (the delayed measurement held,
      IK and a joint PD: no latency compensation).
    - ``duration`` (s): default the scenario's (8 s for the 6-DOF case).
    - ``start``: ``(back (m), side [3] (m), yaw (deg))`` start offset from the workpiece.
    - ``mcap``: also write the run as an MCAP file (open it in Foxglove).
    - ``converge_threshold`` (m): the convergence threshold of the metrics.
    - ``options``: changes to the scenario, by group —
      ``plant``: ``ideal`` (rigid, exact model), ``flexible``, ``saturate``, ``actuation_delay``
      (bools), ``seed``; ``camera``: ``period`` (s), ``latency`` (s), ``latency_jitter`` (s),
      ``position_noise`` (m), ``orientation_noise`` (rad), ``dropout`` (probability), ``seed``;
      ``target`` (the pendulum): ``damping_ratio``, ``spin_rate`` (rad/s), ``theta_dot0``
      (rad/s). Unknown keys and out-of-range values raise ``ValueError``.

    Example: ``run(options={"camera": {"latency": 0.066}, "plant": {"flexible": False}})``.
    """
    cfg = _config(config, ControllerConfig, "config")
    if duration is not None:
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise ValueError(f"duration: expected a number of seconds, got {duration!r}") from None
    try:
        converge_threshold = float(converge_threshold)
    except (TypeError, ValueError):
        raise ValueError(f"converge_threshold: expected a number (m), got {converge_threshold!r}") from None
    st = None
    if start is not None:
        back, side, yaw = start
        side = [float(x) for x in side]
        if len(side) != 3:
            raise ValueError("start: side must have 3 components (m)")
        st = (float(back), side, float(yaw))
    d = _kvs.run_scenario(
        scenario,
        cfg.to_json(),
        controller,
        duration,
        st,
        None if mcap is None else os.fspath(mcap),
        converge_threshold,
        None if options is None else json.dumps(options),
    )
    return Result._from_dict(d)


from .env import Env, KvsPolicy  # noqa: E402  (Env uses Result)
