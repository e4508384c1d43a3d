"""One episode of interaction: the samples (x_k, u_k, r_k, x_{k+1}) of the Gaussian policy."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np

from badminton_twin.learn.features import GaussianPolicy


@dataclass
class Episode:
    """One episode of samples (x_k, u_k, r_k, x_{k+1}), k = 0..N-1."""

    obs: np.ndarray  #: (N + 1, dim): x_0 .. x_N
    actions: np.ndarray  #: (N,)
    rewards: np.ndarray  #: (N,)
    psi: np.ndarray  #: (N, n): policy features psi(x_k), computed while acting
    terminated: bool  #: x_N is absorbing (its value is 0)
    truncated: bool
    info: dict[str, Any]  #: info of the last step

    @property
    def total_reward(self) -> float:
        return float(self.rewards.sum())

    @property
    def steps(self) -> int:
        return int(self.actions.size)


def collect_episode(
    env: gym.Env,
    policy: GaussianPolicy,
    rng: np.random.Generator,
    max_steps: int,
    *,
    deterministic: bool = False,
    env_seed: int | None = None,
) -> Episode:
    """Run one episode from ``env.reset``: u_k = psi(x_k)^T theta + sigma * eps_k, eps_k ~ N(0, 1).

    Every random draw comes from ``rng`` (the reset seed too, unless ``env_seed`` is given),
    so an episode is a function of the generator state.
    """
    seed = int(rng.integers(0, 2**31 - 1)) if env_seed is None else int(env_seed)
    feats, theta, sigma = policy.features, policy.theta, policy.sigma
    psis: list[np.ndarray] = []

    def act(x: np.ndarray) -> float:
        psi = feats(x)
        psis.append(psi)
        u = float(psi @ theta)
        if not deterministic:
            u += sigma * float(rng.standard_normal())
        return u

    ep = run_episode(env, act, max_steps, seed)
    return replace(ep, psi=np.array(psis).reshape(ep.steps, feats.n_features))


def evaluate_policy(env: gym.Env, policy: GaussianPolicy, max_steps: int, env_seed: int = 0) -> Episode:
    """One deterministic episode with the policy's mean action (no exploration)."""
    return collect_episode(
        env, policy, np.random.default_rng(0), max_steps, deterministic=True, env_seed=env_seed
    )


def run_episode(env: gym.Env, act: Callable[[np.ndarray], float], max_steps: int, env_seed: int) -> Episode:
    """One episode of the policy ``act`` (x -> u; the Gaussian one of :func:`collect_episode` or a
    deterministic one) from ``env.reset(seed=env_seed)``."""
    x, _ = env.reset(seed=int(env_seed))
    xs, us, rs = [np.asarray(x, dtype=np.float64).copy()], [], []
    terminated = truncated = False
    info: dict[str, Any] = {}
    u_buf = np.zeros(1)
    for _ in range(max_steps):
        u_buf[0] = act(xs[-1])
        x, r, terminated, truncated, info = env.step(u_buf)
        us.append(float(u_buf[0]))
        rs.append(float(r))
        xs.append(np.asarray(x, dtype=np.float64).copy())
        if terminated or truncated:
            break
    else:
        truncated = True
    return Episode(
        obs=np.array(xs),
        actions=np.array(us),
        rewards=np.array(rs),
        psi=np.zeros((len(us), 0)),
        terminated=bool(terminated),
        truncated=bool(truncated),
        info=dict(info),
    )
