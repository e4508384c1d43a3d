"""The gymnasium environment with ``sensing = "vision"``: the hit motion while the shuttle falls,
seen by the stereo camera, its crossing of the sweep predicted by the shuttle filter (issue 24).

``BadmintonHitVision-v0`` (registered on ``import badminton_twin.control.vision_env``;
``gym.make("badminton_twin.control.vision_env:BadmintonHitVision-v0")`` imports it for you)
is ``BadmintonHit-v0`` (:mod:`badminton_twin.twin.env`: the same action, reward, episode
end, options and encoder) with the serve's other half in it. At ``reset`` the drop
mechanism releases the shuttle (from the options' release point, tilt and untold drop
height error); every 1 ms physics step of the twin (its aerodynamics and racket contacts,
as in a serve) the camera (:class:`~badminton_twin.twin.camera.StereoCamera`, drawing from
the environment's generator) exposes the frame due, and at the end of each step the frames
that arrived (after the camera's latency) update the :class:`.ShuttleFilter`, which knows
neither the release time nor the point. The observation gains the filter's prediction:

| index | meaning                                                      | unit | range         |
|-------|--------------------------------------------------------------|------|---------------|
| 0, 1  | q, qdot (encoder), as ``BadmintonHit-v0``                    | rad, rad/s | as there |
| 2     | time from now until the cork crosses the sweep's plane       | s    | [-0.5, 2]     |
| 3     | the hit angle at which the sweet spot meets it (rail at home) | rad  | [-pi/2, pi/4] |
| 4     | std of 2 (the filter's covariance through the prediction)    | s    | [0, 1]        |
| 5     | std of 3                                                     | rad  | [0, 1]        |

Until the filter has ``min_frames`` frames, 2-5 are (0, the task's hit angle, 1, 1): nothing
known. Values are clipped to the box. ``info`` adds ``frames`` (the frames the filter has
had) and, once the racket touched the shuttle, ``contact_offset_m`` (the first contact's
distance from the sweet spot).

The option ``sensing`` (:data:`SENSING`) chooses: ``"vision"`` (this environment, the
default of this id) or ``"drop-sensor"`` (``BadmintonHit-v0`` itself: the shuttle held,
2-D observation); anything else is a ValueError naming both. Beside HitMotionEnv's
keywords, :class:`VisionHitEnv` takes ``fall`` (a :class:`FallConfig`) and its fields as
keywords, and ``reset(options=...)`` takes the three release keys of :data:`FALL_OPTIONS`
for one episode. The twin lives in ``twin/`` and the filter in ``control/``, so this
environment is registered here: ``twin`` imports nothing of ``control``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from badminton_twin.control.errors import ControlError
from badminton_twin.control.shuttle_filter import ShuttleFilter, ShuttleFilterConfig
from badminton_twin.control.vision_mpc import sweep_geometry
from badminton_twin.twin.camera import CameraConfig, StereoCamera
from badminton_twin.twin.env import OBS_HIGH, OBS_LOW, HitEnvConfig, HitMotionEnv
from badminton_twin.twin.model import Twin
from badminton_twin.twin.serve_vision import cork_position

__all__ = ["FALL_OPTIONS", "SENSING", "VISION_ENV_ID", "FallConfig", "VisionHitEnv", "make_env", "register"]

#: the values of the option ``sensing`` (as ``serve --sensing`` and study files)
SENSING = ("drop-sensor", "vision")
VISION_ENV_ID = "BadmintonHitVision-v0"
#: the ``reset(options=...)`` keys of the fall (one episode each; else the config's)
FALL_OPTIONS = ("release_offset_m", "release_tilt_deg", "drop_height_error_m")
VISION_OBS_LOW = np.array([*OBS_LOW, -0.5, OBS_LOW[0], 0.0, 0.0])
VISION_OBS_HIGH = np.array([*OBS_HIGH, 2.0, OBS_HIGH[0], 1.0, 1.0])


@dataclass(frozen=True)
class FallConfig:
    """The fall the environment releases, and what watches it (defaults: the serve's)."""

    release_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: world, from the drop mechanism
    release_tilt_deg: float = 0.0  #: about world x (``Twin.release_shuttle``)
    drop_height_error_m: float = 0.0  #: released this much higher than the robot is told (untold)
    camera: CameraConfig = field(default_factory=CameraConfig)
    shuttle_filter: ShuttleFilterConfig = field(default_factory=ShuttleFilterConfig)
    min_frames: int = 5  #: frames before the observation carries a prediction

    def __post_init__(self) -> None:
        off = self.release_offset_m
        if not (
            isinstance(off, tuple | list)
            and len(off) == 3
            and all(isinstance(v, int | float) and math.isfinite(v) for v in off)
        ):
            raise ControlError(f"release_offset_m must be 3 finite numbers (m), got {off!r}")
        for name in ("release_tilt_deg", "drop_height_error_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ControlError(f"{name} must be a finite number, got {v!r}")
        if abs(self.release_tilt_deg) > 90.0:
            raise ControlError(f"release_tilt_deg must be within +-90, got {self.release_tilt_deg!r}")
        if abs(self.drop_height_error_m) > 0.5:
            raise ControlError(
                f"drop_height_error_m must be within +-0.5 m, got {self.drop_height_error_m!r}"
            )
        if isinstance(self.min_frames, bool) or not isinstance(self.min_frames, int) or self.min_frames < 1:
            raise ControlError(f"min_frames must be an integer >= 1, got {self.min_frames!r}")


class VisionHitEnv(HitMotionEnv):
    """``BadmintonHit-v0`` with the shuttle falling and the filter's prediction observed
    (module doc)."""

    def __init__(
        self,
        config: HitEnvConfig | None = None,
        twin: Twin | None = None,
        render_mode: str | None = None,
        *,
        fall: FallConfig | None = None,
        **kwargs: Any,
    ) -> None:
        names = {f.name for f in dataclasses.fields(FallConfig)}
        own = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
        self.fall = dataclasses.replace(fall if fall is not None else FallConfig(), **own)
        super().__init__(config, twin, render_mode, **kwargs)
        self.observation_space = spaces.Box(VISION_OBS_LOW.copy(), VISION_OBS_HIGH.copy(), dtype=np.float64)
        self.geometry = sweep_geometry(self.twin)
        self.camera = StereoCamera(self.fall.camera, np.random.default_rng(0))
        self.filter = ShuttleFilter(self.fall.shuttle_filter)
        self._episode_fall = self.fall

    # ------------------------------------------------------------------ the fall
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        rest: Any = options
        fall = self.fall
        if isinstance(options, Mapping):
            rest = {k: v for k, v in options.items() if k not in FALL_OPTIONS}
            mine = {k: options[k] for k in FALL_OPTIONS if k in options}
            if "release_offset_m" in mine and isinstance(mine["release_offset_m"], list):
                mine["release_offset_m"] = tuple(mine["release_offset_m"])
            fall = dataclasses.replace(fall, **mine)  # FallConfig checks the values
        self._episode_fall = fall
        self.filter.reset()
        obs, info = super().reset(seed=seed, options=rest)
        off = np.asarray(fall.release_offset_m, dtype=float) + np.array([0.0, 0.0, fall.drop_height_error_m])
        self.twin.release_shuttle(off, fall.release_tilt_deg)
        self.camera.rng = self.np_random
        self.camera.reset()
        return self._with_prediction(obs), {**info, "frames": 0}

    def advance(self) -> None:
        """One step's physics, a physics step at a time: the camera exposes the frames due,
        and the frames that arrived by the step's end update the filter."""
        twin, cam, d = self.twin, self.camera, self._d
        for _ in range(self._nsub):
            t = float(d.time)
            if cam.due(t):
                cam.expose(t, cork_position(twin, d.qpos))
            twin.step(1)
        for fr in cam.available(float(d.time)):
            self.filter.update(fr.time_s, fr.position_m, fr.covariance_m2)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        info["frames"] = self.filter.frames
        first = self.twin.first_racket_contact()
        if first is not None:
            info["contact_offset_m"] = float(np.linalg.norm(first.point_m - first.sweet_spot_m))
        return self._with_prediction(obs), reward, terminated, truncated, info

    def _with_prediction(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` (q, qdot) with the predicted crossing (module doc's table)."""
        pred = [0.0, self.task.hit_angle_rad, 1.0, 1.0]
        cross = self.filter.crossing(self.geometry.cork_hit_m[2])
        if cross is not None and self.filter.frames >= self._episode_fall.min_frames:
            g = self.geometry
            dx, dy = float(cross.point_m[0]) - g.axis_xy_m[0], float(cross.point_m[1]) - g.axis_xy_m[1]
            r2 = dx * dx + dy * dy
            grad = np.array([-dy / r2, dx / r2])  # d(angle)/d(x, y)
            angle_var = float(grad @ cross.covariance[1:, 1:] @ grad)
            pred = [
                cross.time_s - float(self._d.time),
                g.angle_for(cross.point_m, 0.0),
                cross.time_std_s,
                math.sqrt(max(angle_var, 0.0)),
            ]
        out = np.concatenate([obs, pred])
        return np.clip(out, VISION_OBS_LOW, VISION_OBS_HIGH)


def make_env(
    sensing: str = "vision",
    config: HitEnvConfig | None = None,
    twin: Twin | None = None,
    render_mode: str | None = None,
    **kwargs: Any,
) -> gym.Env:
    """The environment of ``sensing`` (:data:`SENSING`) with gymnasium's TimeLimit: the entry
    point of ``BadmintonHitVision-v0`` (``gym.make`` passes its keyword options)."""
    if sensing not in SENSING:
        raise ControlError(f"sensing must be one of {', '.join(SENSING)}, got {sensing!r}")
    env = (VisionHitEnv if sensing == "vision" else HitMotionEnv)(config, twin, render_mode, **kwargs)
    return gym.wrappers.TimeLimit(env, max_episode_steps=env.max_episode_steps)


def register() -> None:
    """Register ``BadmintonHitVision-v0`` with gymnasium; done on import of this module."""
    if VISION_ENV_ID not in gym.registry:
        gym.register(
            id=VISION_ENV_ID, entry_point="badminton_twin.control.vision_env:make_env", max_episode_steps=None
        )


register()
