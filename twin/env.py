"""Gymnasium environment of the hit motion as the agent sees it (Section IV-B).

``BadmintonHit-v0``: the racket starts at rest at x_0 = (-pi/4, 0) and must reach the
target chi = (0, 3 rad/s). Each step holds the drive voltage for h = 0.01 s (ten 1 ms
MuJoCo steps of the full twin: flexible racket, bearing friction, locked axes; the
shuttle waits in the drop mechanism).

Action space ``Box(-0.2, 0.2, (1,), float32)``

| index | meaning                          | unit | range                                        |
|-------|----------------------------------|------|----------------------------------------------|
| 0     | drive voltage u of the hit motor | V    | [-0.2, 0.2], the drive's limit (hit_motor's ctrlrange) |

The bounds are the drive's: a command outside them is accepted and clipped exactly as the
drive saturates it (``info["applied_voltage_v"]``), so an exploring learner whose Gaussian
noise leaves the box (mNAC) sees the paper's environment unchanged. Any real array of
shape (1,) is a valid action (float64 too, it is not rounded to float32); anything else,
a wrong shape, NaN or infinity, a complex number, None or a string, raises
:class:`InvalidActionError` (a TwinError, so a ValueError) naming the shape and range.

Observation space ``Box([-pi/2, -5 pi], [pi/4, 5 pi], (2,), float64)``

| index | meaning                      | unit  | range            |
|-------|------------------------------|-------|------------------|
| 0     | hit angle q (encoder)        | rad   | [-pi/2, pi/4]    |
| 1     | hit angular velocity qdot    | rad/s | [-5 pi, 5 pi]    |

Readings come from the encoder model (ideal by default) and are clipped to the box.

Reward, eq. (9): ``r_k = -(chi - x_k)^T Q (chi - x_k) - R u_k^2`` with Q = diag(1, 10),
R = 0.2, x_k the state at the start of step k and u_k the commanded action. ``info``
holds the two terms, ``reward_state`` and ``reward_action``; they sum to the reward.

| term            | computed on                                   | as in                  |
|-----------------|-----------------------------------------------|------------------------|
| reward_state    | x_k = (q, qdot) of the twin (not the encoder) | eq. (9)                |
| reward_action   | u_k as the learner sent it, before clipping   | eq. (9), the paper     |

so a command beyond the drive's limit costs R u_k^2 although only +-0.2 V is applied.

``BadmintonHitMinTime-v0`` (``HitEnvConfig(min_time=MinTimeReward())``), the time-optimal
task, is the same environment with the reward of :class:`MinTimeReward` instead: -10 per
step (the fraction before the hit on the last), -100 (qdot_hit - 3)^2 at the hit, -500 on
entering a buffer or at the 3 s time-out (``info["timed_out"]``), and -R u^2; ``info``
holds ``reward_time``, ``reward_hit``, ``reward_failure`` and ``reward_action``, which sum
to the reward.

Episode end (the absorbing set of eq. 8):

* terminated, target reached: q crosses the hit angle (0 rad) from below during the
  step. "x = chi" is detected as this crossing; the velocity at the crossing
  (interpolated between the two samples) is reported as ``info["hit_velocity_rad_s"]``
  and its error ``info["hit_velocity_error_rad_s"]``, the crossing time as
  ``info["motion_time_s"]``.
* terminated, buffer entered: q <= -3 pi/8 or q >= pi/8 (``info["buffer_entered"]``).
* truncated: ``max_episode_s`` (3 s) of simulated time without either, by gymnasium's
  ``TimeLimit`` wrapper at ``max_episode_s / control_dt_s`` steps (``gym.make`` and
  :func:`make_env` add it, so the limit stays 3 s whatever the control period; a bare
  ``HitMotionEnv`` never truncates). ``gym.make``'s ``max_episode_steps`` can only shorten
  it: pass ``max_episode_s`` to change it.

Stepping a terminated episode raises TwinError until the next ``reset``.

Options, as MuJoCo's v5 environments take them: every field of :class:`HitEnvConfig` is a
keyword of ``gym.make`` and of ``HitMotionEnv`` (``gym.make("BadmintonHit-v0",
control_dt_s=0.02, max_episode_s=2.0)``), beside ``config=`` (the fields override its
values) and ``calibration="calibration.json"`` (the calibrated twin of ``badminton
calibrate``: its factors; the environment has no drive delay to apply its dead time to). ``env.unwrapped`` has ``dt`` (the control period h, s), ``model`` and ``data``
(the twin's MjModel and MjData). The environment can be deep-copied (the copy steps
exactly as the original) and pickled in memory, as vector environments need; files stay
JSON/npz.

``reset(options=...)``, every key optional, each for that episode only (an unknown key is
a TwinError; the task's checks of :class:`ServeTask` apply):

| option               | meaning                                                  | default            |
|----------------------|----------------------------------------------------------|--------------------|
| start_angle_rad      | q at the start, eq. (1)                                  | task: -pi/4        |
| start_velocity_rad_s | qdot at the start                                        | task: 0            |
| hit_angle_rad        | target angle of chi, eq. (2): ends the episode, reward   | task: 0            |
| hit_velocity_rad_s   | target velocity of chi, eq. (2): reward                  | task: 3            |
| variation            | dict of :class:`ModelVariation` scales by field name, e.g. ``{"racket_inertia_scale": 1.2}`` | nominal twin |

Rendering: ``render_mode`` "rgb_array" (``render()`` returns an (H, W, 3) uint8 frame)
or "human" (MuJoCo's viewer window, drawn every step; a TwinError on ``render`` or
``step`` where no display is set), from the scene's camera ``camera`` ("side" or
"shuttle_fall", twin/render.py); ``metadata["render_fps"]`` = 1 / h. Headless frames need
``MUJOCO_GL=egl`` (or osmesa), see docs/twin.md (the test run selects EGL itself).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from badminton_twin.twin.calibration_doc import read_calibration
from badminton_twin.twin.errors import TwinError, require_positive
from badminton_twin.twin.model import Twin
from badminton_twin.twin.render import (
    CAMERAS,
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    FrameRenderer,
    WindowViewer,
    display_available,
)
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD, MinTimeReward, ServeTask
from badminton_twin.twin.sensors import Encoder, EncoderConfig
from badminton_twin.twin.variation import ModelVariation, VariationApplier

OBS_LOW = np.array([-math.pi / 2.0, -5.0 * math.pi])
OBS_HIGH = np.array([math.pi / 4.0, 5.0 * math.pi])

#: The ``reset(options=...)`` keys that override the task for one episode.
TASK_OPTIONS = ("start_angle_rad", "start_velocity_rad_s", "hit_angle_rad", "hit_velocity_rad_s")
RESET_OPTIONS = (*TASK_OPTIONS, "variation")
RENDER_MODES = ("human", "rgb_array")


class InvalidActionError(TwinError):
    """An action that is not a finite real array of the action space's shape."""


@dataclass(frozen=True)
class HitEnvConfig:
    """Settings of the hit-motion environment (defaults: the paper's, Section IV-B)."""

    task: ServeTask = field(default_factory=ServeTask)
    control_dt_s: float = 0.01  #: h, the RL sampling time
    max_episode_s: float = 3.0  #: truncation (applied by the TimeLimit wrapper)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    #: None: eq. (9) (``BadmintonHit-v0``); a MinTimeReward: the time-optimal task (``BadmintonHitMinTime-v0``)
    min_time: MinTimeReward | None = None

    def __post_init__(self) -> None:
        require_positive("control_dt_s", self.control_dt_s)
        require_positive("max_episode_s", self.max_episode_s)


class HitMotionEnv(gym.Env[np.ndarray, np.ndarray]):
    """The serve's hit motion on the MuJoCo twin. See the module docstring."""

    # gymnasium.Env declares metadata as a plain (instance-overridable) class attribute
    # the modes that can work here: "human" only with a display (gymnasium's check_env builds
    # the env once per offered mode); render_mode="human" without one still names the problem
    metadata = {  # noqa: RUF012
        "render_modes": [m for m in RENDER_MODES if m != "human" or display_available()],
        "render_fps": 100,
    }

    def __init__(
        self,
        config: HitEnvConfig | None = None,
        twin: Twin | None = None,
        render_mode: str | None = None,
        *,
        camera: str = CAMERAS[0],
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        calibration: str | None = None,
        **fields: Any,
    ) -> None:
        """``fields``: any of HitEnvConfig's, overriding ``config``'s (v5-style options).
        ``calibration``: a calibration file (``badminton calibrate --out``): the twin is the
        calibrated one (its factors; the environment models no drive delay)."""
        super().__init__()
        self.config = config_with(config, fields)
        if calibration is not None:
            if not isinstance(calibration, str | os.PathLike):
                raise TwinError(
                    "calibration must be the path of a calibration file (badminton calibrate --out), "
                    f"got {type(calibration).__name__} {calibration!r}"
                )
            if twin is not None:
                raise TwinError("give the environment either a twin or a calibration, not both")
            factors, _delay, fingerprint = read_calibration(str(calibration))
            twin = Twin()
            twin.warn_if_other_physics(str(calibration), fingerprint, made="calibrated")
            factors.apply(twin.model)
        #: the calibration file the twin was calibrated by (None: the base twin)
        self.calibration = None if calibration is None else str(calibration)
        self.twin = twin if twin is not None else Twin()
        dt = self.twin.timestep_s
        self._nsub = round(self.config.control_dt_s / dt)
        if self._nsub < 1 or abs(self._nsub * dt - self.config.control_dt_s) > 1e-9:
            raise TwinError(
                f"control_dt_s {self.config.control_dt_s} is not a multiple of the physics step {dt} s"
            )
        self.observation_space = spaces.Box(OBS_LOW.copy(), OBS_HIGH.copy(), dtype=np.float64)
        self._limit = self.twin.drive_limit_v
        self.action_space = spaces.Box(-self._limit, self._limit, shape=(1,), dtype=np.float32)
        self._set_task(self.config.task)
        self._buf_lo, self._buf_hi = LOWER_BUFFER_RAD[1], UPPER_BUFFER_RAD[0]
        m = self.twin.model
        self._m, self._d = m, self.twin.data
        a = self.twin.addresses
        self._hq, self._hv, self._act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
        self._encoder = Encoder(self.config.encoder, np.random.default_rng(0), self.config.control_dt_s)
        self._obs = np.zeros(2)
        self._k = 0
        self._q = self._v = 0.0
        self._ended: str | None = "reset() has not been called yet"
        self._variations = VariationApplier(self._m)  # the reset option's scales, undone on every reset
        self.metadata = {**type(self).metadata, "render_fps": round(1.0 / self.config.control_dt_s)}
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise TwinError(
                f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._frames = FrameRenderer(m, camera=camera, width=width, height=height)
        self._window = WindowViewer(m, camera=camera) if render_mode == "human" else None

    @property
    def dt(self) -> float:
        """The control period h (s): one ``step``, as gymnasium's MuJoCo envs define ``dt``."""
        return self.config.control_dt_s

    @property
    def model(self) -> mujoco.MjModel:
        """The twin's MjModel."""
        return self._m

    @property
    def data(self) -> mujoco.MjData:
        """The twin's MjData."""
        return self._d

    @property
    def max_episode_steps(self) -> int:
        """The TimeLimit's steps: ``max_episode_s`` at the control period."""
        return max(1, round(self.config.max_episode_s / self.config.control_dt_s))

    # ------------------------------------------------------------------ task and options
    def _set_task(self, task: ServeTask) -> None:
        self.task = task  #: the task of the current episode (the config's, with the reset options)
        self._reward_terms = task.reward_terms  # eq. (9): ServeTask is its one home
        self._q_hit, self._v_hit = task.hit_angle_rad, task.hit_velocity_rad_s

    def _apply_options(self, options: dict[str, Any] | None) -> None:
        if options is not None and not isinstance(options, Mapping):
            raise TwinError(
                f"reset options must be a mapping (dict) of option names, got {type(options).__name__}"
            )
        opts = dict(options or {})
        for k in TASK_OPTIONS:  # numbers only: a boolean is not 1 rad/s, "3" is not 3
            v = opts.get(k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise TwinError(f"reset option {k} must be a number, got {type(v).__name__} {v!r:.40}")
        unknown = sorted(str(k) for k in opts if k not in RESET_OPTIONS)
        if unknown:
            raise TwinError(
                f"unknown reset option(s) {', '.join(unknown)}; known: {', '.join(RESET_OPTIONS)}"
            )
        task = self.config.task
        overrides = {k: opts[k] for k in TASK_OPTIONS if k in opts}
        if overrides:
            task = dataclasses.replace(task, **overrides)  # ServeTask checks the values
            lo, hi = self.twin.hit_range_rad
            if not lo <= task.start_angle_rad <= hi:
                raise TwinError(
                    f"start_angle_rad {task.start_angle_rad} outside the hit joint range [{lo}, {hi}]"
                )
        self._set_task(task)
        self._set_variation(opts.get("variation"))

    def _set_variation(self, scales: Any) -> None:
        if scales is None:
            if self._variations.current != ModelVariation():  # nominal again
                self._variations.restore()
            return
        if not isinstance(scales, dict):
            raise TwinError(f"reset option variation must be a dict of ModelVariation scales, got {scales!r}")
        names = [f.name for f in dataclasses.fields(ModelVariation)]
        bad = sorted(str(k) for k in scales if k not in names)
        if bad:
            raise TwinError(f"unknown variation scale(s) {', '.join(bad)}; known: {', '.join(names)}")
        self._variations.apply(ModelVariation(**scales))  # checks the scales are positive

    # ------------------------------------------------------------------ gymnasium API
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
        self._ended = "the last reset() failed"
        self._apply_options(options)
        self._encoder.rng = self.np_random
        self._encoder.reset()
        t = self.task
        self.twin.reset(t.start_angle_rad)
        self.twin.set_hit_state(t.start_angle_rad, t.start_velocity_rad_s)
        self.twin.lock_axes(True)
        mujoco.mj_forward(self._m, self._d)
        self._k = 0
        self._ended = None
        self._q = float(self._d.qpos[self._hq])
        self._v = float(self._d.qvel[self._hv])
        if self._window is not None:
            self._window.show(self._d)
        return self._observe(self._q, self._v), {"time_s": 0.0}

    def _command(self, action: Any) -> float:
        """u from ``action``: a finite real array of shape (1,), else InvalidActionError."""
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):  # ragged sequences
            a = np.asarray(None)
        if a.shape == (1,) and a.dtype.kind in "iuf":
            u = float(a[0])
            if math.isfinite(u):
                return u
        lim = self._limit
        raise InvalidActionError(
            f"action must be a finite real array of shape (1,), the drive voltage in V (range "
            f"[{-lim}, {lim}]; beyond it the drive saturates), got {action!r}"
        )

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended is not None:
            raise TwinError(f"cannot step: {self._ended}; call reset() first")
        u = self._command(action)
        q0, v0 = self._q, self._v
        r_state, r_action = self._reward_terms(q0, v0, u)  # R u^2 on the command as sent (eq. 9)
        if not math.isfinite(r_action):  # refused, never a non-finite reward
            raise InvalidActionError(
                f"action {u:g} V makes the reward's R u^2 overflow; send |u| near [{-self._limit}, {self._limit}] V"
            )
        u_applied = max(-self._limit, min(self._limit, u))  # the drive's saturation
        d = self._d
        d.ctrl[self._act] = u_applied
        self.advance()
        q = float(d.qpos[self._hq])
        v = float(d.qvel[self._hv])
        self._q, self._v = q, v
        self._k += 1
        h = self.config.control_dt_s
        info: dict[str, Any] = {
            "reward_state": r_state,
            "reward_action": r_action,
            "applied_voltage_v": u_applied,
            "time_s": self._k * h,
        }
        terminated, frac = False, 1.0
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
        if terminated:
            self._ended = "the episode has terminated"
        if self._window is not None:
            self._window.show(d)
        reward = r_state + r_action
        if self.config.min_time is not None:
            reward = self._min_time_reward(u, frac, info)
        return self._observe(q, v), reward, terminated, False, info

    def _min_time_reward(self, u: float, frac: float, info: dict[str, Any]) -> float:
        """The time-optimal task's reward of this step; its terms replace eq. (9)'s in ``info``."""
        timed_out = self._k == self.max_episode_steps
        failed = bool(info.get("buffer_entered")) or (timed_out and "target_reached" not in info)
        if failed and "buffer_entered" not in info:
            info["timed_out"] = True
        assert self.config.min_time is not None
        terms = self.config.min_time.terms(
            u, step_fraction=frac, hit_velocity_error=info.get("hit_velocity_error_rad_s"), failed=failed
        )
        del info["reward_state"]
        info.update(terms)
        return sum(terms.values())

    def advance(self) -> None:
        """One step's physics, ``control_dt_s`` of MuJoCo steps (a subclass may watch each)."""
        mujoco.mj_step(self._m, self._d, nstep=self._nsub)

    def render(self) -> np.ndarray | None:
        """The frame of the current state ("rgb_array"), or draw it in the window ("human")."""
        if self.render_mode == "rgb_array":
            return self._frames.render(self._d)
        if self._window is not None:
            self._window.show(self._d)
        return None

    def close(self) -> None:
        self._frames.close()
        if self._window is not None:
            self._window.close()


ENV_ID = "BadmintonHit-v0"
#: The time-optimal task: the same twin, observation and action, the reward of MinTimeReward.
MIN_TIME_ENV_ID = "BadmintonHitMinTime-v0"


def config_with(config: HitEnvConfig | None, fields: dict[str, Any]) -> HitEnvConfig:
    """``config`` (default: the paper's) with ``fields`` replaced; an unknown name is a TypeError
    listing the known ones, as for any keyword argument."""
    base = config if config is not None else HitEnvConfig()
    known = [f.name for f in dataclasses.fields(HitEnvConfig)]
    unknown = sorted(k for k in fields if k not in known)
    if unknown:
        raise TypeError(
            f"unknown option(s) {', '.join(unknown)} of {MIN_TIME_ENV_ID if base.min_time else ENV_ID}; known: "
            f"config, twin, calibration, render_mode, camera, width, height, {', '.join(known)} (gym.make: also sensing)"
        )
    return dataclasses.replace(base, **fields) if fields else base
