"""The controller pieces: VSDC, the KVS laws, RDC, and the cascade."""

from __future__ import annotations

import json
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np

from . import _kvs
from ._config import ControllerConfig, KvsGains, QpConfig, RdcConfig, VsdcConfig
from ._errors import ConfigError, KvsError

Model = _kvs.Model
Observation = _kvs.Observation

__all__ = ["Model", "Observation", "Controller", "Vsdc", "Rdc", "JacobianKvs", "OptimalKvs"]

ArrayLike = Any


def _config(value: Any, cls: type, name: str):
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        return cls.from_dict(value)
    if isinstance(value, str) and cls is ControllerConfig:
        return ControllerConfig.preset(value)
    raise ConfigError(f"{name}: expected a {cls.__name__}, a dict or None, got {type(value).__name__}")


class Controller:
    """The 1 kHz cascade VSDC → KVS → DSC → RDC for one robot.

    ``Controller(model, config=None, camera=None, camera_frame="tool")``

    - ``model``: a :class:`kvs.Model`.
    - ``config``: a :class:`kvs.ControllerConfig`, a dict, a preset name (``"fig6"``...), or
      ``None`` for the Fig. 6 defaults.
    - ``camera``: the camera pose (4×4) in ``camera_frame`` (a frame name of the model: the
      eye-in-hand camera); with ``camera_frame=None`` the camera is fixed in the cell and
      ``camera`` is its pose in the base frame.

    Call :meth:`update` once per control period with the measured joints and, when a camera
    measurement arrived, a :class:`kvs.Observation`. Wrong shapes or dtypes raise
    ``ValueError``; non-finite, stale or backwards-in-time joint data is a sensor fault the
    controller handles itself: it commands the gravity hold (``mode == "safe_stop"``, latched
    until :meth:`engage`) and counts it in ``telemetry["bad_joint_ticks"]``.
    """

    def __init__(
        self,
        model: Model,
        config: Union[ControllerConfig, Dict[str, Any], str, None] = None,
        camera: Optional[ArrayLike] = None,
        camera_frame: Optional[str] = "tool",
    ):
        self.config = _config(config, ControllerConfig, "config")
        self.model = model
        self._inner = _kvs.Controller(model, self.config.to_json(), camera, camera_frame)

    def update(
        self,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        vision: Union[None, Observation, Sequence[Observation]] = None,
        joint_stamp: Optional[float] = None,
    ) -> Dict[str, Any]:
        """One tick at time ``t`` (s, monotonic) with measured ``q`` (rad), ``qd`` (rad/s), each
        shape (N,). ``vision``: the measurement that arrived since the last tick, or a sequence
        of up to four (several cameras; synchronised ones may share a capture time).
        ``joint_stamp``: when the joint sample was taken (default ``t``).

        Returns a dict: ``tau`` (N·m, link side, within the limits), ``q_d``, ``qd_d``,
        ``qdd_d`` (the references), ``estimate`` (the VSDC estimate, or ``None``) and
        ``telemetry`` (mode, active law, errors, clipping, estimator status, ...).
        """
        return self._inner.update(t, q, qd, vision, joint_stamp)

    def tick(
        self,
        t: float,
        q: ArrayLike,
        qd: ArrayLike,
        vision: Union[None, Observation, Sequence[Observation]] = None,
        joint_stamp: Optional[float] = None,
    ) -> np.ndarray:
        """One tick like :meth:`update`, returning only the torque (N·m, shape (N,)): the call for
        a 1 kHz loop (no dict built per tick). :meth:`output` gives the rest of this tick's
        output when it is wanted."""
        return self._inner.tick(t, q, qd, vision, joint_stamp)

    def output(self) -> Dict[str, Any]:
        """The last tick's output: the dict :meth:`update` returns."""
        return self._inner.output()

    @property
    def mode(self) -> str:
        """``idle``, ``approach``, ``track``, ``hold`` or ``safe_stop``."""
        return self._inner.mode

    @property
    def dof(self) -> int:
        return self._inner.dof

    def engage(self) -> None:
        """Engages the law (also the way out of a latched safe stop)."""
        self._inner.engage()

    def disengage(self) -> None:
        """Back to the hold law."""
        self._inner.disengage()

    def reset(self) -> None:
        """Forgets all state: estimator, references, mode."""
        self._inner.reset()

    def set_gains(self, gains: Union[KvsGains, Dict[str, Any]]) -> None:
        """Replaces the KVS gains between ticks (validated; on error nothing changes)."""
        g = _config(gains, KvsGains, "gains")
        self._inner.set_gains_json(g.to_json())
        self.config = self.config.replace(gains=g.to_dict())


class Vsdc:
    """Visual sensing dynamics compensation: a target estimator fed by a slow, late camera that
    gives the current target pose, velocity and acceleration at every tick.

    ``Vsdc(model, config=None, camera=None, camera_frame="tool")``: the camera pose as for
    :class:`Controller`. Each measurement is moved to the base frame with the camera pose at its
    capture time (the joint history is interpolated), then fused; between measurements the
    motion model predicts. Rejected measurements (NaN, from the future, duplicate, out of order,
    too old, outliers) are counted and reported in ``estimate["event"]``; nothing is lost.
    """

    def __init__(
        self,
        model: Model,
        config: Union[VsdcConfig, Dict[str, Any], None] = None,
        camera: Optional[ArrayLike] = None,
        camera_frame: Optional[str] = "tool",
    ):
        self.config = _config(config, VsdcConfig, "config")
        self._inner = _kvs.Vsdc(model, self.config.to_json(), camera, camera_frame)

    def step(self, t: float, q: ArrayLike, observation: Optional[Observation] = None) -> Dict[str, Any]:
        """One tick at ``t`` (s) with the measured joints ``q`` (N,); returns the estimate."""
        return self._inner.step(t, q, observation)

    def estimate(self) -> Dict[str, Any]:
        """The current estimate: ``position``, ``velocity``, ``acceleration`` (base frame),
        ``rotation``, ``angular_velocity``, variances, ``status``, ``staleness``..."""
        return self._inner.estimate()

    def predict(self, dt: float, n: int) -> Dict[str, np.ndarray]:
        """The mean prediction at ``now + i·dt`` for ``i < n``."""
        return self._inner.predict(dt, n)

    def reset(self) -> None:
        self._inner.reset()


class Rdc:
    """Robot dynamics compensation: computed torque by RNEA with the reference acceleration
    plus the robust term (6) or a PID, clipped to the torque limits.

    ``Rdc(model, config=None)``; :meth:`compute` per tick."""

    def __init__(self, model: Model, config: Union[RdcConfig, Dict[str, Any], None] = None):
        self.config = _config(config, RdcConfig, "config")
        self._inner = _kvs.Rdc(model, self.config.to_json())

    def compute(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        q_d: ArrayLike,
        qd_d: ArrayLike,
        qdd_d: ArrayLike,
        dt: float = 1e-3,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Torque (N·m) for measured ``q``, ``qd`` and references ``q_d``, ``qd_d``, ``qdd_d``;
        returns ``(tau, clipping)`` with the requested torque, what was clipped and the
        margins."""
        return self._inner.compute(q, qd, q_d, qd_d, qdd_d, dt)

    def reset(self) -> None:
        """Clears the PID integral."""
        self._inner.reset()


class JacobianKvs:
    """The Jacobian-based KVS laws: ``law="tailored"`` is eq. (9) for a 6-DOF arm with a
    spherical wrist (J1..J3 through the wrist-point Jacobian, J4..J6 by the spherical-wrist
    solution); ``law="jacobian"`` is the generic sliding law (3) through the camera's
    interaction matrix (any arm; ``features="pose"`` or ``"position"``); ``law="pose"`` is the
    pose law for any arm (the sliding law on the tool's pose error through the damped inverse
    of the tool Jacobian, with a null-space posture and joint-limit task on redundant arms);
    ``law="auto"`` picks ``"tailored"`` for a spherical wrist and ``"pose"`` otherwise.

    ``JacobianKvs(model, gains=None, law="tailored", camera=None, camera_frame="tool",
    features="pose")``; ``gains`` a :class:`KvsGains` (default: the Fig. 6 boundary layer).
    """

    def __init__(
        self,
        model: Model,
        gains: Union[KvsGains, Dict[str, Any], None] = None,
        law: str = "tailored",
        camera: Optional[ArrayLike] = None,
        camera_frame: str = "tool",
        features: str = "pose",
    ):
        self.gains = _config(gains, KvsGains, "gains")
        base = ControllerConfig()
        if law == "auto":
            try:
                self.law = "tailored"
                self._inner = _kvs.JacobianKvs(
                    model, json.dumps(base.law.to_dict()), self.gains.to_json(), camera, camera_frame
                )
                return
            except KvsError:
                law = "pose"  # no spherical wrist
        if law == "tailored":
            law_cfg = base.law.to_dict()
        elif law == "jacobian":
            law_cfg = {"kind": "jacobian", "features": features}
            law_cfg = ControllerConfig(law=law_cfg).law.to_dict()
        elif law == "pose":
            law_cfg = ControllerConfig(law={"kind": "pose"}).law.to_dict()
        else:
            raise ConfigError(f'law: "tailored", "jacobian", "pose" or "auto", got {law!r}')
        self.law = law
        self._inner = _kvs.JacobianKvs(model, json.dumps(law_cfg), self.gains.to_json(), camera, camera_frame)

    def velocity(
        self,
        q: ArrayLike,
        pose: ArrayLike,
        velocity: Optional[ArrayLike] = None,
        angular_velocity: Optional[ArrayLike] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """q̇_d (rad/s) that drives the tool onto the target ``pose`` (4×4, base frame) moving at
        ``velocity`` (m/s) and ``angular_velocity`` (rad/s); returns ``(qd_d, report)``."""
        return self._inner.velocity(q, pose, velocity, angular_velocity)


class OptimalKvs:
    """The constrained-optimal KVS planner: the QP (10)–(12) over one vision period solved with
    Clarabel (built once, updated in place each period).

    ``OptimalKvs(joints=3, config=None)`` — ``joints`` is the number of planned joints (J1..J3
    of a 6-DOF arm, or the 2 joints of a planar arm); ``config`` a :class:`QpConfig`."""

    def __init__(self, joints: int = 3, config: Union[QpConfig, Dict[str, Any], None] = None):
        self.config = _config(config, QpConfig, "config")
        self._inner = _kvs.OptimalKvs(joints, self.config.to_json())

    @property
    def horizon(self) -> int:
        return int(self.config.horizon)

    def solve(
        self,
        dt: float,
        q0: ArrayLike,
        qd0: ArrayLike,
        q_tgt: ArrayLike,
        qd_tgt: ArrayLike,
        mass: ArrayLike,
        coriolis: ArrayLike,
        gravity: ArrayLike,
        v_max: ArrayLike,
        tau_max: ArrayLike,
        q_lower: Optional[ArrayLike] = None,
        q_upper: Optional[ArrayLike] = None,
        soft: Optional[ArrayLike] = None,
    ) -> Dict[str, Any]:
        """One period's plan (GIL released while solving).

        ``q0``, ``qd0`` (M,): the period-start state; ``q_tgt``, ``qd_tgt`` (N, M): the target
        joint positions/velocities at steps 1..N; ``mass``, ``coriolis`` (M, M), ``gravity``
        (M,): the frozen model of (12); ``v_max``, ``tau_max`` (M,): limits; ``q_lower``,
        ``q_upper`` (M,), finite, or ``None`` for none: bounds on the plan's terminal position
        (the optimal law passes its joint limits less a margin, widened to include the start;
        a start outside them can make the period infeasible). ``soft`` (k, M + 3), or ``None``:
        soft bounds ``gᵀ q(end·block) ≤ h`` on the plan's positions at block ends (the field of
        view's and the approach cone's kind), one row ``[end, g_1..g_M, h, penalty]`` each with
        ``end`` in ``1..N/block``: the plan may break one at ``penalty`` per unit of excess (an
        exact penalty: kept whenever keeping it costs less). Returns ``status``,
        ``solved``, ``path`` (``"unconstrained"``: no bound active, solved exactly without
        Clarabel; ``"warmstart"``: the last period's active bounds and those the unconstrained
        plan breaks, corrected, gave the exact plan without Clarabel; ``"polished"``: Clarabel
        found the active bounds, the plan is exact with them; ``"interiorpoint"``: Clarabel's own
        solution), ``iterations``, ``solve_time`` (s, the wall
        time of the solve inside the extension), ``acc`` (N, M), ``q``, ``qd`` (N+1, M) and the
        affine torque estimate ``torque`` (N, M), and ``soft_excess``, the largest
        ``gᵀq − h`` over the soft rows (0 when the plan keeps them all).
        """
        return self._inner.solve(
            dt, q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max, q_lower, q_upper, soft
        )

    def problem(
        self,
        dt: float,
        q0: ArrayLike,
        qd0: ArrayLike,
        q_tgt: ArrayLike,
        qd_tgt: ArrayLike,
        mass: ArrayLike,
        coriolis: ArrayLike,
        gravity: ArrayLike,
        v_max: ArrayLike,
        tau_max: ArrayLike,
        q_lower: Optional[ArrayLike] = None,
        q_upper: Optional[ArrayLike] = None,
        soft: Optional[ArrayLike] = None,
    ) -> Dict[str, Any]:
        """The QP :meth:`solve` solves for the same arguments, in dense condensed form, for
        another solver: ``min ½ uᵀHu + fᵀu`` s.t. ``lower ≤ A u ≤ upper``, with ``u`` the block
        accelerations (``N/block · M``, block-major: ``u[k*M + j]`` is joint ``j`` in block
        ``k``; ``acc`` of :meth:`solve` repeats each block's value ``block`` times). The cost is
        the QP's scaled by a positive constant (same minimiser); the rows are the velocity at
        every block end (÷ v̄), then the torque at each block's first (and, with move blocking,
        last) step (÷ τ̄), then, with position bounds, the terminal position of each bounded
        joint. Returns ``H``, ``f``, ``A``, ``lower``, ``upper``, ``block`` and the soft rows:
        ``soft_A`` (k, vars), ``soft_upper`` (k,) and ``soft_weight`` (k,), the cost adding
        ``soft_weight[r] · max(0, (soft_A u)[r] − soft_upper[r])`` in the cost's units."""
        return self._inner.problem(
            dt, q0, qd0, q_tgt, qd_tgt, mass, coriolis, gravity, v_max, tau_max, q_lower, q_upper, soft
        )
