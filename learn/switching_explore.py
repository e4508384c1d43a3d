"""The exploring episodes of the switching learner: its policy under perturbations.

Stratum j (of m = ``episodes_per_candidate``) of an exploring episode of candidate x applies

    u_k = clip(g (pi_x(q_k, qdot_k - lambda (qdot_k - qdot_{k-1}) + e_k) + sigma n_k), u_low, u_high)

with perturbations of a kind a user can apply on hardware too (a scaled command, a delayed
or noisy velocity reading; nothing of the plant is known or modelled):

* ``g = 1 - d (j + u) / m``, u ~ U[0, 1] (``action_gain_spread`` = d): the command scaled
  down, as a weaker drive (drive gain or rotor inertia off by up to d) looks to the policy. A
  stronger drive cannot be emulated: the command is bounded, and at the bound a gain above 1
  does nothing;
* ``lambda = L (m - 1 - j + u') / m`` control steps (``velocity_lag_steps`` = L): the velocity
  reading lags (a backward difference over one period lags about half a step). The strata
  run the two the other way round: the weakest drive with the least lag, so that a candidate
  meets both directions of hit-velocity error (a weaker drive hits too fast, a lagging reading
  brakes too early);
* ``e_k`` ~ N(0, s^2) per step (``velocity_noise_rad_s`` = s): noise on the velocity reading;
* ``sigma n_k``, n_k ~ N(0, 1) per step (``action_noise``): Gaussian noise on the action.

The draws are keyed: ``SeedSequence(seed, spawn_key=(key, 1))`` for n_k, ``(key, 2)`` for u
and u', ``(key, 3)`` for e_k, with key the episode's index or, when the candidates of a
generation share their conditions, ``generation * m + j``. So an episode is a function of
the run's seed and its place in the run (a resumed run replays it exactly), and with
d = L = s = 0 it is the exploring episode of the first release, draw for draw.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from badminton_twin.learn.switching_policy import SwitchingPolicy

Actor = Callable[[np.ndarray], float]


@dataclass(frozen=True)
class Perturbation:
    """The sizes of the perturbations of an exploring episode (see the module); all in the
    units of the action and the observation, ``action_gain_spread`` a fraction."""

    action_noise_v: float = 0.0  #: sigma, in the action's unit
    action_gain_spread: float = 0.0  #: d: g ~ U[1 - d, 1 + d]
    velocity_noise_rad_s: float = 0.0  #: s, the velocity reading's noise, in the velocity's unit
    velocity_lag_steps: float = 0.0  #: L: the velocity reading lags by lambda ~ U[0, L] steps
    #: "crossed" (the first releases): every stratum both weakened and lagging, in opposite
    #: orders; "split": even strata lag by lambda = L at full drive, odd strata are weakened
    #: by g ~ U[1 - d, 1 - d/2] with an undelayed reading
    layout: str = "crossed"

    @property
    def active(self) -> bool:
        return any(v > 0 for k, v in asdict(self).items() if k != "layout")


def stratum_conditions(
    p: Perturbation, stratum: tuple[int, int], rng: np.random.Generator
) -> tuple[float, float]:
    """(g, lambda) of stratum j of m = ``stratum``, drawn from ``rng`` (see the module)."""
    j, m = stratum
    u, u2 = float(rng.uniform()), float(rng.uniform())
    if p.layout == "split":
        if j % 2 == 0:
            return 1.0, p.velocity_lag_steps
        return 1.0 - p.action_gain_spread * (1.0 + u) / 2.0, 0.0
    # crossed: the gain's weakening from the j-th m-th, the lag's reversed
    return 1.0 - p.action_gain_spread * (j + u) / m, p.velocity_lag_steps * (m - 1 - j + u2) / m


def exploring_actor(
    policy: SwitchingPolicy, p: Perturbation, seed: int, key: int, stratum: tuple[int, int] = (0, 1)
) -> Actor:
    """The actor of an exploring episode of a run seeded ``seed``; its draws are keyed by
    ``key`` (the episode's index, or its generation's when the candidates share them)."""
    if not p.active:
        return policy.action
    noise_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, 1)))
    shared_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, 2)))
    reading_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, 3)))
    gain, lag = stratum_conditions(p, stratum, shared_rng)
    lo, hi, iv = policy.u_low, policy.u_high, policy.velocity_index
    previous: list[float] = []  # the velocity of the step before

    def act(obs: np.ndarray) -> float:
        if lag > 0 or p.velocity_noise_rad_s > 0:
            obs = np.array(obs, dtype=np.float64)
            v = float(obs[iv])
            obs[iv] = v - lag * (v - (previous[0] if previous else v))
            previous[:] = [v]
            if p.velocity_noise_rad_s > 0:
                obs[iv] += p.velocity_noise_rad_s * float(reading_rng.standard_normal())
        u = policy.action(obs)
        if p.action_noise_v > 0:
            u += p.action_noise_v * float(noise_rng.standard_normal())
        return min(hi, max(lo, gain * u))

    return act


def check_actor(
    policy: SwitchingPolicy, condition: str, gain: float, dt_s: float | None, lag_steps: float
) -> Actor:
    """The deterministic actor of a final-check episode (no noise, as ``badminton validate``'s
    sweeps): ``"nominal"``; ``"difference"``, the velocity read as the backward difference
    (q_k - q_{k-1}) / h of the angle readings over the control period h = ``dt_s`` (the first
    step: the reading as is; no h: the reading lagged ``lag_steps`` as in the search); or
    ``"weak"``, the command scaled by ``gain``."""
    lo, hi, iq, iv = policy.u_low, policy.u_high, policy.angle_index, policy.velocity_index
    if condition == "weak":
        return lambda obs: min(hi, max(lo, gain * policy.action(obs)))
    if condition != "difference":
        return policy.action
    previous: list[float] = []  # the angle and velocity of the step before

    def act(obs: np.ndarray) -> float:
        obs = np.array(obs, dtype=np.float64)
        q, v = float(obs[iq]), float(obs[iv])
        if previous:
            obs[iv] = (q - previous[0]) / dt_s if dt_s else v - lag_steps * (v - previous[1])
        previous[:] = [q, v]
        return policy.action(obs)

    return act
