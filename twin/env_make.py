"""The entry point of ``BadmintonHit-v0`` and ``BadmintonHitMinTime-v0`` (gymnasium's TimeLimit
around :class:`.env.HitMotionEnv`) and their registration, done on ``import twin``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from badminton_twin.twin.env import ENV_ID, MIN_TIME_ENV_ID, HitEnvConfig, HitMotionEnv
from badminton_twin.twin.errors import TwinError
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import MinTimeReward

#: The values of the option ``sensing`` (control.vision_env.SENSING, whose environment has both).
SENSING = ("drop-sensor", "vision")
VISION_ENV = "badminton_twin.control.vision_env:BadmintonHitVision-v0"


def make_env(
    config: HitEnvConfig | None = None,
    twin: Twin | None = None,
    render_mode: str | None = None,
    sensing: str = "drop-sensor",
    **kwargs: Any,
) -> gym.Env:
    """The environment with gymnasium's TimeLimit at ``config.max_episode_s``; the entry point
    of the registered ids (``gym.make`` passes its keyword options, ``kwargs``: HitMotionEnv's).
    ``sensing``: "drop-sensor", what these ids are; "vision" is another id's (the shuttle filter
    lives in ``control/``), named in the error, as the vision id's own option offers both."""
    if sensing == "vision":
        raise TwinError(
            f"sensing='vision' is the environment {VISION_ENV}; this one is sensing='drop-sensor'"
        )
    if sensing != "drop-sensor":
        raise TwinError(
            f"sensing must be one of {', '.join(SENSING)}, got {sensing!r} ('vision': gym.make('{VISION_ENV}'))"
        )
    env = HitMotionEnv(config, twin, render_mode, **kwargs)
    return gym.wrappers.TimeLimit(env, max_episode_steps=env.max_episode_steps)


def register() -> None:
    """Register ``BadmintonHit-v0`` and ``BadmintonHitMinTime-v0`` with gymnasium; done on
    ``import twin``. Their entry point adds the TimeLimit itself, from the options' episode
    duration and control period (a fixed ``max_episode_steps`` would double the 3 s limit
    at ``control_dt_s=0.02``)."""
    entry = "badminton_twin.twin.env_make:make_env"
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=entry, max_episode_steps=None)
    if MIN_TIME_ENV_ID not in gym.registry:
        gym.register(
            id=MIN_TIME_ENV_ID,
            entry_point=entry,
            max_episode_steps=None,
            kwargs={"config": HitEnvConfig(min_time=MinTimeReward())},
        )
