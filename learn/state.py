"""The training state of mNAC and eNAC: everything a run needs to continue exactly where it
stopped (saved in checkpoints), and the per-episode bookkeeping both algorithms do."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy
from badminton_twin.learn.rollout import Episode


@dataclass
class TrainState:
    """Everything a run needs to continue exactly where it stopped (saved in checkpoints)."""

    algo: str
    episode: int  #: episodes completed
    theta: np.ndarray
    eta: float
    A: np.ndarray  #: statistics of the critic's linear system (A_0 = delta I)
    b: np.ndarray
    z: np.ndarray  #: eligibility trace (mNAC; unused by eNAC)
    w_prev: np.ndarray | None  #: previous natural-gradient estimate (the gate compares with it)
    rng_state: dict[str, Any]  #: numpy bit_generator.state at the start of the next episode
    history: dict[str, list[float]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)

    HISTORY_KEYS = (
        "total_reward",  # sum of r_k over the episode (Figure 6)
        "steps",
        "motion_time_s",  # info["motion_time_s"] when the target was reached, else NaN
        "hit_velocity_rad_s",  # info["hit_velocity_rad_s"] when given, else NaN
        "terminated",  # 1.0 if an absorbing state was reached
        "sigma",  # exploration used in the episode
        "angle_rad",  # angle between consecutive w (NaN if none)
        "actor_updated",  # 1.0 if theta was updated after the episode
    )

    def __post_init__(self) -> None:
        for key in self.HISTORY_KEYS:
            self.history.setdefault(key, [])

    def record(self, ep: Episode, sigma: float, angle: float, updated: bool) -> dict[str, float]:
        row = {
            "total_reward": ep.total_reward,
            "steps": float(ep.steps),
            "motion_time_s": float(ep.info.get("motion_time_s", math.nan)),
            "hit_velocity_rad_s": float(ep.info.get("hit_velocity_rad_s", math.nan)),
            "terminated": float(ep.terminated),
            "sigma": float(sigma),
            "angle_rad": float(angle),
            "actor_updated": float(updated),
        }
        for k, v in row.items():
            self.history[k].append(v)
        return row


@dataclass
class TrainResult:
    state: TrainState
    policy: GaussianPolicy  #: the last good policy


#: Called after every episode with the state (already advanced) and that episode's record.
EpisodeCallback = Callable[[TrainState, dict[str, Any]], None]


def initial_state(
    algo: str, policy: GaussianPolicy, n_critic: int, delta: float, rng: np.random.Generator
) -> TrainState:
    """The state before the first episode: A_0 = delta I, b_0 = 0, z_0 = 0, no previous w."""
    return TrainState(
        algo=algo,
        episode=0,
        theta=policy.theta.copy(),
        eta=policy.eta,
        A=delta * np.eye(n_critic),
        b=np.zeros(n_critic),
        z=np.zeros(n_critic),
        w_prev=None,
        rng_state=dict(rng.bit_generator.state),
    )


def resume_state(state: TrainState, policy: GaussianPolicy, rng: np.random.Generator, n_critic: int) -> None:
    """Continue from ``state``: its policy parameters into ``policy``, its generator state into ``rng``."""
    if state.A.shape != (n_critic, n_critic) or state.theta.shape != policy.theta.shape:
        raise LearnError("the checkpoint does not match this configuration (feature sizes differ)")
    policy.theta, policy.eta = state.theta.copy(), state.eta
    rng.bit_generator.state = state.rng_state


def reject_nonfinite_samples(state: TrainState, ep: Episode) -> bool:
    """True (and an event logged, the gradient history reset) if ``ep`` holds non-finite samples."""
    if np.all(np.isfinite(ep.rewards)) and np.all(np.isfinite(ep.obs)):
        return False
    log_event(state, "samples", "non-finite rewards or states; episode not used")
    state.w_prev = None
    return True


def log_event(state: TrainState, kind: str, detail: str) -> None:
    """Record a refusal (``kind`` critic, actor or samples) for the episode being processed."""
    state.events.append({"episode": state.episode + 1, "kind": kind, "detail": detail})


def finish_episode(
    state: TrainState,
    policy: GaussianPolicy,
    rng: np.random.Generator,
    ep: Episode,
    sigma: float,
    angle: float,
    updated: bool,
    callback: EpisodeCallback | None,
) -> None:
    """Store the policy, advance the episode counter and generator state, record, call back."""
    state.theta, state.eta = policy.theta.copy(), policy.eta
    state.episode += 1
    state.rng_state = dict(rng.bit_generator.state)
    row = state.record(ep, sigma, angle, updated)
    row["episode"] = state.episode
    if callback is not None:
        callback(state, row)
