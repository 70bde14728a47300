"""The simulator as a gymnasium environment: your controller in the loop of kvs's plant, target
and camera.

>>> import gymnasium as gym, kvs
>>> env = gym.make("kvs/M16ibSwinging-v0")                   # or kvs.sim.Env(...)
>>> obs, info = env.reset(seed=3)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0)

``Env(scenario="m16ib_swinging", *, case=None, action="torque", hold=1, config=None,
estimate=False, duration=None, options=None, record=None)``

- ``scenario``: ``"m16ib_swinging"`` (the 6-DOF arm and the swinging workpiece),
  ``"planar2_conveyor"`` or ``"planar2_hand"`` (the 2-DOF planar arm).
- ``case``: one of the robustness suite's cases (``kvs.sweep``; 6-DOF only), or a case file
  (``"my_case.toml"``, the format of ``crates/kvs-sim/cases/``; M-16iB cases): the nominal
  scenario with that change. ``reset(seed=s)`` seeds the camera and plant noise as the suite
  does (without a seed, one is drawn from the environment's generator: see :meth:`Env.reset`).
- ``action``: ``"torque"`` (link-side joint torque, N·m, saturated by the plant's motors),
  ``"velocity"`` (a joint velocity reference, rad/s) or ``"position"`` (a joint position set
  point, rad), the references turned into torque by kvs's DSC and RDC (``config.dsc``,
  ``config.rdc``: computed torque with the controller's model). For set points held at rest
  turn ``config.rdc.friction`` off: its ``f_c·sign(q̇)`` compensation flips with every sign
  change of the velocity at rest and the joints hunt around the set point (measured ±2e-2 rad
  on the wrist); the PID's integral then takes the friction.
- ``hold``: ticks (1 ms each) one action is held for; a step returns after them.
- ``estimate``: add kvs's VSDC estimate of the target to the observation (the VSDC of
  ``config``, on the measured joints and the camera measurements).
- ``options``: the scenario changes of :func:`kvs.sim.run` (``{"camera": {"latency": 0.066}}``).
- ``record``: a path: each finished episode is written there as MCAP (Foxglove).
- ``observation``: ``"pose"`` (the camera's measured pose, below) or ``"image"``: the camera's
  frame instead (``image``, H×W ``uint8``, the newest capture's; :mod:`kvs.vision` renders the
  workpiece's AprilTag from its true pose with blur and noise, the simulated pose noise off),
  for policies that learn from pixels; ``camera`` and ``marker``: :class:`kvs.vision.Camera`
  and :class:`kvs.vision.Marker` (default: :func:`kvs.vision.default_camera`, an 8 cm tag). The
  built-in :class:`KvsPolicy` needs the pose: detect it (:func:`kvs.vision.detect`) into the
  observation, as :func:`kvs.vision.suite_run` does.

Observations (a dict; shapes fixed): ``t`` (1,) s; ``q``, ``qd`` (N,) the encoder readings
(rad, rad/s, link side); ``vision_new``: how many camera measurements arrived since the last
observation (each is ``latency`` old: it describes the target at ``vision_capture_time``);
``vision_position`` (3,) m and ``vision_rotation`` (3, 3): the newest measurement, the target
in the camera frame (zeros and the identity before the first); ``vision_capture_time`` (1,),
``vision_seq`` (1,); with ``estimate=True``: ``estimate_position``, ``estimate_velocity`` (3,)
in the base frame *now*, ``estimate_valid`` (0/1).

The reward is ``−Σ ‖e_p‖`` over the held ticks (m, the true target − tool position error).
``terminated``: the plant diverged; ``truncated``: the scenario's duration is over. ``info``:
``position_error`` (m, last tick). After an episode, :meth:`Env.result` gives what
:func:`kvs.sim.run` returns and :meth:`Env.suite_record` the robustness suite's judgement.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Optional, Union

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - gymnasium is a dependency of the package
    raise ImportError("kvs.sim.Env needs gymnasium: pip install gymnasium") from e

from . import _kvs
from ._config import ControllerConfig
from ._control import _config

__all__ = ["Env", "KvsPolicy", "register"]


class Env(gym.Env):
    """See the module docstring."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str = "m16ib_swinging",
        *,
        case: Optional[str] = None,
        action: str = "torque",
        hold: int = 1,
        config: Union[ControllerConfig, Dict[str, Any], str, None] = None,
        estimate: bool = False,
        duration: Optional[float] = None,
        options: Optional[Dict[str, Dict[str, Any]]] = None,
        record: Optional[Union[str, os.PathLike]] = None,
        observation: str = "pose",
        camera=None,
        marker=None,
    ):
        if not isinstance(hold, (int, np.integer)) or isinstance(hold, bool) or hold < 1:
            raise ValueError(f"hold: a number of ticks >= 1, got {hold!r}")
        if options is not None and not isinstance(options, dict):
            raise ValueError("options: expected a dict of option groups")
        self.scenario = scenario
        self.case = case
        self.action_kind = action
        self.hold = int(hold)
        self.config = _config(config, ControllerConfig, "config")
        self.estimate = bool(estimate)
        self.duration = duration
        if observation not in ("pose", "image"):
            raise ValueError(f"observation: 'pose' or 'image', got {observation!r}")
        self.observation = observation
        self._frames = None
        if observation == "image":
            from . import vision

            if scenario != "m16ib_swinging":
                raise ValueError("observation='image': the 6-DOF scenario's workpiece carries the marker")
            # The frame is rendered from the true pose: the simulated camera's own noise is off.
            options = dict(options or {})
            options["camera"] = {**options.get("camera", {}), "position_noise": 0.0, "orientation_noise": 0.0}
            self._camera = camera or vision.default_camera()
            self._marker = marker or vision.Marker(size=0.08)
        self._options = None if options is None else json.dumps(options)
        self.record = None if record is None else os.fspath(record)
        self._seed: Optional[int] = None
        self._annotate = None
        self._written = False
        self._ep = self._episode(None)
        n = self._ep.dof
        tau, vel, lo, hi = (np.asarray(x, dtype=np.float64) for x in self._ep.limits())
        if action == "torque":
            self.action_space = spaces.Box(-tau, tau, dtype=np.float64)
        elif action == "velocity":
            self.action_space = spaces.Box(-vel, vel, dtype=np.float64)
        else:
            self.action_space = spaces.Box(lo, hi, dtype=np.float64)
        inf = np.inf
        obs = {
            "t": spaces.Box(0.0, inf, (1,), np.float64),
            "q": spaces.Box(-inf, inf, (n,), np.float64),
            "qd": spaces.Box(-inf, inf, (n,), np.float64),
            "vision_new": spaces.Discrete(1 << 20),
            "vision_position": spaces.Box(-inf, inf, (3,), np.float64),
            "vision_rotation": spaces.Box(-1.0, 1.0, (3, 3), np.float64),
            "vision_capture_time": spaces.Box(0.0, inf, (1,), np.float64),
            "vision_seq": spaces.Box(0.0, inf, (1,), np.float64),
        }
        if self.observation == "image":
            del obs["vision_position"], obs["vision_rotation"]
            obs["image"] = spaces.Box(0, 255, (self._camera.height, self._camera.width), np.uint8)
        if self.estimate:
            obs["estimate_position"] = spaces.Box(-inf, inf, (3,), np.float64)
            obs["estimate_velocity"] = spaces.Box(-inf, inf, (3,), np.float64)
            obs["estimate_valid"] = spaces.Discrete(2)
        self.observation_space = spaces.Dict(obs)

    def _episode(self, seed: Optional[int]):
        return _kvs.Episode(
            self.scenario,
            self.case,
            seed,
            self.action_kind,
            self.config.to_json(),
            self.estimate,
            self.duration,
            self._options,
        )

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self._ep.dt

    @property
    def dof(self) -> int:
        """Joints of the robot."""
        return self._ep.dof

    @property
    def seed(self) -> Optional[int]:
        """The seed of the current episode (drawn by :meth:`reset` when none was given; None
        before the first reset)."""
        return self._seed

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        """Starts a new episode; ``seed`` seeds the camera and plant noise (the suite's
        seeding: the same seed gives the same episode). Without a seed the episode's seed is
        drawn from the environment's generator (Gymnasium's convention: seeded from OS entropy
        on first use, or from the last ``reset(seed=...)``), so unseeded episodes differ;
        :attr:`seed` tells which one ran."""
        if options:
            raise ValueError("reset: options are given to Env(...), not to reset()")
        if seed is not None:
            seed = int(seed)
            if seed < 0:
                raise ValueError(f"seed: must be >= 0, got {seed}")
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seed = seed
        self._written = False
        self._ep = self._episode(seed)
        if self.observation == "image":
            from . import vision

            self._frames = vision.FrameSource(self._camera, self._marker, seed=seed)
            self._frame = np.zeros((self._camera.height, self._camera.width), dtype=np.uint8)
        return self._observe(self._ep.observe()), {}

    def _observe(self, obs):
        """With ``observation="image"``: the newest frame in place of the measured pose."""
        if self.observation != "image":
            return obs
        if obs["vision_new"]:
            T = np.eye(4)
            T[:3, :3] = obs["vision_rotation"]
            T[:3, 3] = obs["vision_position"]
            self._frame = self._frames.frame(float(obs["vision_capture_time"][0]), T)
        obs = dict(obs)
        del obs["vision_position"], obs["vision_rotation"]
        obs["image"] = self._frame
        return obs

    def step(self, action):
        """Runs ``hold`` ticks with ``action``: ``(obs, reward, terminated, truncated, info)``."""
        obs, reward, terminated, truncated, err = self._ep.step(action, self.hold, self._annotate)
        obs = self._observe(obs)
        if (terminated or truncated) and self.record and not self._written:
            self._ep.write_mcap(self.record, self._controller_name())
            self._written = True
        return obs, reward, terminated, truncated, {"position_error": err}

    def _controller_name(self) -> str:
        return "kvs" if self._annotate is not None else "user"

    def result(self, converge_threshold: float = 0.005):
        """The episode so far as :func:`kvs.sim.run` returns it: a :class:`kvs.sim.Result`."""
        from .sim import Result

        d = self._ep.result(self._controller_name(), self._annotate, converge_threshold)
        return Result._from_dict(d)

    def suite_record(self, law: str = "user") -> Dict[str, Any]:
        """The robustness suite's record of the finished episode (``case=`` only): the same
        criteria and fields as ``kvs-sim sweep --json`` and :func:`kvs.sweep`."""
        return json.loads(self._ep.record(law, self._annotate))

    def write_mcap(self, path: Union[str, os.PathLike]) -> None:
        """Writes the episode so far as MCAP (parent folders created)."""
        self._ep.write_mcap(os.fspath(path), self._controller_name())


class KvsPolicy:
    """kvs's own cascade (VSDC → KVS → DSC → RDC) as a policy of an :class:`Env` with
    ``action="torque"``, ``hold=1``: ``tau = policy(obs)``. ``config``: a preset name
    (``"tailored"``, ``"optimal"``, ``"jacobian"``, ``"fig6"``...), a
    :class:`kvs.ControllerConfig` or a dict. The environment logs the cascade's references,
    estimate and mode, so :meth:`Env.result` and :meth:`Env.suite_record` are those of
    :func:`kvs.sim.run` and the suite."""

    def __init__(self, env: Env, config: Union[ControllerConfig, Dict[str, Any], str, None] = "tailored", name: str = "kvs"):
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, Env):
            raise ValueError("env: expected a kvs.sim.Env")
        if env.action_kind != "torque" or env.hold != 1:
            raise ValueError("env: the built-in cascade acts every tick on torque (action='torque', hold=1)")
        self.config = _config(config, ControllerConfig, "config")
        self._env = env
        self._name = name
        self._inner = env._ep.builtin(self.config.to_json(), name)
        env._annotate = self._inner

    def reset(self) -> None:
        """Starts the cascade afresh. Not needed between episodes: the cascade resets itself
        when the observation's time goes back (a new episode)."""
        self._inner = self._env._ep.builtin(self.config.to_json(), self._name)
        self._env._annotate = self._inner

    @property
    def mode(self) -> str:
        """The cascade's mode after the last call."""
        return self._inner.mode

    def __call__(self, obs: Dict[str, Any]) -> np.ndarray:
        return self._inner(obs)


def register() -> None:
    """Registers ``kvs/M16ibSwinging-v0`` and ``kvs/Planar2Hand-v0`` with gymnasium (done on
    ``import kvs``)."""
    for name, scenario in (("kvs/M16ibSwinging-v0", "m16ib_swinging"), ("kvs/Planar2Hand-v0", "planar2_hand")):
        if name not in gym.registry:
            gym.register(id=name, entry_point="kvs.env:Env", kwargs={"scenario": scenario})
