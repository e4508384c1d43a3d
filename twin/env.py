"""Gymnasium environment of the hit motion as the agent sees it (Section IV-B).

``BadmintonHit-v0``: the racket starts at rest at x_0 = (-pi/4, 0) and must reach the
target chi = (0, 3 rad/s). Each step holds the drive voltage for h = 0.01 s (ten 1 ms
MuJoCo steps of the full twin: flexible racket, bearing friction, locked axes; the
shuttle waits in the drop mechanism).

Action space ``Box(-inf, inf, (1,), float64)``

| index | meaning                       | unit | range |
|-------|-------------------------------|------|-------|
| 0     | drive voltage u of the hit motor | V | any real; the drive saturates it to [-0.2, 0.2] V |

No bound is imposed on the action: as in the paper, the drive's limit is part of the
environment, to be learned by interaction. The reward penalizes the commanded u.

Observation space ``Box([-pi/2, -5 pi], [pi/4, 5 pi], (2,), float64)``

| index | meaning                      | unit  | range            |
|-------|------------------------------|-------|------------------|
| 0     | hit angle q (encoder)        | rad   | [-pi/2, pi/4]    |
| 1     | hit angular velocity qdot    | rad/s | [-5 pi, 5 pi]    |

Readings come from the encoder model (ideal by default) and are clipped to the box.

Reward, eq. (9): ``r_k = -(chi - x_k)^T Q (chi - x_k) - R u_k^2`` with Q = diag(1, 10),
R = 0.2, x_k the state at the start of step k and u_k the commanded action. ``info``
holds the two terms, ``reward_state`` and ``reward_action``; they sum to the reward.

Episode end (the absorbing set of eq. 8):

* terminated, target reached: q crosses the hit angle (0 rad) from below during the
  step. "x = chi" is detected as this crossing; the velocity at the crossing
  (interpolated between the two samples) is reported as ``info["hit_velocity_rad_s"]``
  and its error ``info["hit_velocity_error_rad_s"]``, the crossing time as
  ``info["motion_time_s"]``.
* terminated, buffer entered: q <= -3 pi/8 or q >= pi/8 (``info["buffer_entered"]``).
* truncated: 3 s of simulated time without either, by gymnasium's ``TimeLimit`` wrapper
  (``gym.make("BadmintonHit-v0")`` or :func:`make_env` add it; a bare ``HitMotionEnv``
  never truncates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from badminton_twin.twin.errors import TwinError, require_positive
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD, ServeTask
from badminton_twin.twin.sensors import Encoder, EncoderConfig

OBS_LOW = np.array([-math.pi / 2.0, -5.0 * math.pi])
OBS_HIGH = np.array([math.pi / 4.0, 5.0 * math.pi])


@dataclass(frozen=True)
class HitEnvConfig:
    """Settings of the hit-motion environment (defaults: the paper's, Section IV-B)."""

    task: ServeTask = field(default_factory=ServeTask)
    control_dt_s: float = 0.01  #: h, the RL sampling time
    max_episode_s: float = 3.0  #: truncation (applied by the TimeLimit wrapper)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)

    def __post_init__(self) -> None:
        require_positive("control_dt_s", self.control_dt_s)
        require_positive("max_episode_s", self.max_episode_s)


class HitMotionEnv(gym.Env[np.ndarray, np.ndarray]):
    """The serve's hit motion on the MuJoCo twin. See the module docstring."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, config: HitEnvConfig | None = None, twin: Twin | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else HitEnvConfig()
        self.twin = twin if twin is not None else Twin()
        dt = self.twin.timestep_s
        self._nsub = round(self.config.control_dt_s / dt)
        if self._nsub < 1 or abs(self._nsub * dt - self.config.control_dt_s) > 1e-9:
            raise TwinError(
                f"control_dt_s {self.config.control_dt_s} is not a multiple of the physics step {dt} s"
            )
        self.observation_space = spaces.Box(OBS_LOW.copy(), OBS_HIGH.copy(), dtype=np.float64)
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64)
        t = self.config.task
        self._reward_terms = t.reward_terms
        self._q_hit, self._v_hit = t.hit_angle_rad, t.hit_velocity_rad_s
        self._buf_lo, self._buf_hi = LOWER_BUFFER_RAD[1], UPPER_BUFFER_RAD[0]
        m = self.twin.model
        self._m, self._d = m, self.twin.data
        a = self.twin.addresses
        self._hq, self._hv, self._act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
        self._limit = self.twin.drive_limit_v
        self._encoder = Encoder(self.config.encoder, np.random.default_rng(0), self.config.control_dt_s)
        self._obs = np.zeros(2)
        self._k = 0
        self._q = self._v = 0.0

    def _observe(self, q: float, v: float) -> np.ndarray:
        qm, vm = self._encoder.read(q, v)
        obs = self._obs
        obs[0] = min(max(qm, OBS_LOW[0]), OBS_HIGH[0])
        obs[1] = min(max(vm, OBS_LOW[1]), OBS_HIGH[1])
        return obs.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._encoder.rng = self.np_random
        self._encoder.reset()
        t = self.config.task
        self.twin.reset(t.start_angle_rad)
        self.twin.set_hit_state(t.start_angle_rad, t.start_velocity_rad_s)
        self.twin.lock_axes(True)
        mujoco.mj_forward(self._m, self._d)
        self._k = 0
        self._q = float(self._d.qpos[self._hq])
        self._v = float(self._d.qvel[self._hv])
        return self._observe(self._q, self._v), {"time_s": 0.0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        u = float(action[0])
        if not math.isfinite(u):
            raise TwinError(f"action must be finite, got {u}")
        q0, v0 = self._q, self._v
        r_state, r_action = self._reward_terms(q0, v0, u)
        d = self._d
        d.ctrl[self._act] = u
        mujoco.mj_step(self._m, d, nstep=self._nsub)
        q = float(d.qpos[self._hq])
        v = float(d.qvel[self._hv])
        self._q, self._v = q, v
        self._k += 1
        h = self.config.control_dt_s
        info: dict[str, Any] = {
            "reward_state": r_state,
            "reward_action": r_action,
            "applied_voltage_v": max(-self._limit, min(self._limit, u)),
            "time_s": self._k * h,
        }
        terminated = False
        if q >= self._q_hit > q0:
            frac = (self._q_hit - q0) / (q - q0)
            v_hit = v0 + frac * (v - v0)
            info["target_reached"] = True
            info["motion_time_s"] = (self._k - 1 + frac) * h
            info["hit_velocity_rad_s"] = v_hit
            info["hit_velocity_error_rad_s"] = v_hit - self._v_hit
            terminated = True
        elif q <= self._buf_lo or q >= self._buf_hi:
            info["buffer_entered"] = True
            terminated = True
        return self._observe(q, v), r_state + r_action, terminated, False, info


ENV_ID = "BadmintonHit-v0"


def make_env(config: HitEnvConfig | None = None, twin: Twin | None = None) -> gym.Env:
    """The environment with gymnasium's TimeLimit at ``config.max_episode_s``."""
    env = HitMotionEnv(config, twin)
    steps = round(env.config.max_episode_s / env.config.control_dt_s)
    return gym.wrappers.TimeLimit(env, max_episode_steps=steps)


def register() -> None:
    """Register ``BadmintonHit-v0`` (3 s TimeLimit) with gymnasium; done on ``import twin``."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="badminton_twin.twin.env:HitMotionEnv", max_episode_steps=300)
