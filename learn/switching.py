"""A structured model-free learner: the switching-curve policy, searched by CMA-ES on episode returns.

**What it knows, said plainly.** The policy has the structure Pontryagin's minimum
principle gives for a time-optimal motion of a double integrator with a bounded input:
full drive until the state meets a braking curve, then braking along it; one switch
(:mod:`badminton_twin.learn.switching_policy`). That structure is prior knowledge, and it
is why three parameters suffice. What the learner does **not** use is a model: no plant
parameter, no identification, no gradient through the environment, no simulated
look-ahead. The three parameters (a_c, v_c, K) are searched by CMA-ES (Hansen's
covariance matrix adaptation, pycma) from the returns of episodes alone, as on hardware.

Search: the coordinates x = (ln a_c, v_c, ln K), started at ``initial_*`` (orders of
magnitude, not the twin's values) with step ``initial_step``; each generation asks
``popsize`` candidates, runs ``episodes_per_candidate`` (m) exploring episodes of each, and
tells CMA-ES their returns (it minimizes -return); then one deterministic, unperturbed
episode of the new distribution mean: the learned policy. **Every rollout is an episode**
and is counted, the mean's evaluations included.

**Robust search.** The exploring episodes are perturbed the way a user could perturb them on
hardware (:mod:`badminton_twin.learn.switching_explore`), in two strata per candidate
(``strata_layout="split"``): a *lagging* stratum reads the velocity ``velocity_lag_steps`` =
0.5 control steps late at full drive, which is what ``badminton validate``'s
backward-difference sweep does (the difference of two angle readings is the mean velocity
over the period: measured on one policy, -0.467 rad/s of hit error with the emulated lag,
-0.450 with the twin's own backward-difference encoder); a *weakened* stratum scales the
command by g ~ U[1 - d, 1 - d/2] (``action_gain_spread`` d = 0.1; 0.15 before the third
release) with an undelayed reading. Both read with ``velocity_noise_rad_s`` of noise; a
candidate's return is its worst stratum's (``worst_stratum``). Why: the best return of the
unperturbed task sits where the hit velocity error is cheap (-100 e^2 against -1 per ms) and
braking saturates, so a weaker drive hits too fast and a lagging reading too slow; the worst
case of the two centres the hit velocity between them. Why split, not crossed (the first
robust release: each stratum both weakened and lagging, the lag drawn in U[0, L]): the lag's
effect on the hit is steep and not monotonic (one policy: -0.17, -0.47, -0.62, +0.48 rad/s
at 0.25, 0.5, 0.75, 1 step), so a lag drawn below the backward difference's half step, or
cancelled by a weaker drive in the same episode, missed it: crossed, 10 of 16 development
seeds passed ``badminton validate``, 6 failing the backward-difference sweep; split with the
lag drawn in U[0.4, 0.8], 16 of 18. The candidates of a generation share the draws of each
stratum (common random numbers, ``draw_scope``), and CMA-ES's mean moves half way each
generation (``mean_learning_rate``), averaging over the generations' draws.

**The returned policy is checked** (``final_check="shifted"``, ``check_episodes`` C = 15 in
the second release, 21 with the third's two ``check_steps`` candidates below,
:mod:`badminton_twin.learn.switching_check`): the last C episodes of the budget run C / 3
candidates (5 in the second release), the incumbent (the best-scoring other evaluated mean)
and the last mean with its v_c moved by -1, 0, +1, +2 ``check_shift_rad_s`` (0.1), three
deterministic episodes each: nominal, the velocity read as the backward difference of the
angle readings over the control period (the environment's ``dt``), and the command weakened
by 1 - d. The returned policy is the one with the best nominal return among those whose
largest |hit velocity error| of the three is within ``check_margin_rad_s`` (0.2), else the
one whose largest error is least. Why:

* on the first fresh draw of 40 seeds (``scripts/seeds/model_free_20261221-230547.json``) the
  first robust release passed ``badminton validate`` on 35; the five failing seeds failed only
  the backward-difference sweep, hitting 0.08-0.12 rad/s slow at nominal. The search's worst
  stratum is mostly the weakened one, because its motion is slower (seed 22940, last 40
  exploring episodes: 217.6 ms weakened, 211.3 ms lagging), so the worst-stratum rule centres
  on the weak drive's error and not between the two;
* the search's lag (half a step, noisy) is an estimate of the backward difference; the check's
  difference is the same computation as the twin's encoder: on seed 22940's policy both give
  -0.352 rad/s (the search's noiseless half-step lag -0.398; with its noise -0.214 on average);
* v_c moves the hit almost one to one (seed 22940: v_c +0, +0.1, +0.2 rad/s hit -0.112,
  +0.054, +0.108 at nominal and -0.352, -0.240, -0.124 read by difference), so the shifted
  candidates bracket a policy that is centred; after the change the five seeds pass (5/5);
* the margin: on development seeds 5000-5039 (training only, the choice re-derived from the
  logged check episodes) 27 of 40 were within 2 % of T* with a margin of 0.15, 32 with 0.2;
  with 0.2 the largest backward-difference error was -0.248 rad/s (the first release: 4 of
  those 40 beyond -0.3). Fully validated, seeds 5000-5024 passed 23 of 25 with 0.2; choosing
  by motion time with a margin of 0.25 was faster (34 of 40 within 2 %) but passed 22 of 25.
  The failures left (5000, 5004) fail sweeps the check does not emulate (a stronger drive, a
  noisy reading): their hit velocity jumps by about one control step of braking (0.3 rad/s)
  when a small mismatch moves the hit across a step;
* a check with two more noisy episodes per candidate (25 episodes) caught neither and passed
  26 of 30 (seeds 5000-5029).

On the second fresh draw of 40 seeds (``scripts/seeds/model_free_20261222-012736.json``) 38
passed ``badminton validate``, none failing the backward-difference sweep; 28 were within 2 %
of T* after 200 episodes (the first release: 36 on the first draw): the price of the check.

**The sampled law** (``switch_within_period``, the third release; the policy's ``period_s``
= the environment's ``dt``, h): the policy acts once per period, so its braking is a velocity
loop closed once per h. Read only at the samples, a high gain makes it a limit cycle: seed
5000's policy (K s = 0.97 V per rad/s) commanded -0.04, -0.11, +0.02, -0.20, +0.08, -0.20, ...
while braking, and its hit error jumped between drive gains 0.98 and 0.99 from -0.13 to +0.23
rad/s (with K halved: +0.113 and +0.111): that, not the switch, was the "one
control step of braking" of the failures. Two changes, both from the policy's own a_c and h
(a drive taken as strong as its braking curve, the double integrator of the structure; no
plant parameter): the gain is capped at K <= 1 / (a_c h), the gain that closes a gap of a_c h
in one period, and below the curve the command is at least u_high gap / (2 a_c h), the
fraction of full drive of the period before the estimated crossing (the gap closes at about
2 a_c at full drive), so the switch falls within the period. On the twin, K s = 1 and a_c =
32: hit errors over drive gains 0.95-1.05 jump by 0.30 rad/s between neighbours at the
samples, by 0.035 with the period (``tests/test_switching_sampled.py``).

The third release's settings, each with its figure on development seeds 5000-5079 (training
only; "screen": an episode-level screen of the hit environment, drive gain and both inertias
over 0.9-1.1, the backward difference, velocity noise, 20 combined draws: harsher than
``validate``, 1 of 6 flagged policies failed it): the second release was within 2 % of T* on
66 of 80 (7 flagged); ``action_gain_spread`` 0.15 -> 0.1 (the check's weakened episode at
0.9, validate's weakest drive; 0.15 made the slow low-a_c policies' miss spread 0.3 rad/s
and the margin left none faster) 70 (7); with the switch within the period 74 (6); with the
cap too 71 (1; those flagged with the switch alone had K s 0.78-1.02); the slow ones had
a_c <= 27 rad/s^2,
and faster policies within the margin lay along a_c and K up (seed 5041: a_c x 1.2, K x 1.5,
v_c + 0.1: T 210.9 ms against 215.8, miss 0.16 rad/s), so the check also tries the last mean
moved by ``check_steps`` (d ln a_c, d v_c, d ln K) = (0.18, 0, 0.4) and (0.18, 0.1, 0.4)
(``check_episodes`` 15 -> 21): 78 (13 flagged without the cap), **75 (3) with it**, the
default. Not taken: margin 0.25 (66, 8), ``mean_learning_rate`` 1 (61, 10), spread 0.07 (76,
10). On seeds 5100-5139, not used for any choice, the full benchmark (``bench_model_free.py
--seeds 5100-5139 --learners switching``): 40/40 validate, 40/40 within 2 %, median 13.5
episodes to 5 % (the second release's settings, training only: 37/40 within 2 %). On the
third fresh draw of 40 seeds (``scripts/seeds/model_free_20261222-042301.json``): 40 passed
``badminton validate``, 36 were within 2 % of T*, median 9 episodes to 5 %.

``final_check="pair"`` (the first release's check: the last mean and the incumbent, C / 2
perturbed episodes each, the one whose worst score is higher) is kept for its checkpoints:
on development seed 13 the last mean had drifted to T = 0.224 s while earlier means had been
within 5 % of T*. A **hit-velocity margin** on the exploring episodes (``hit_margin_weight``
(|e| - ``hit_margin_rad_s``)^2 off a perturbed episode's score) is available but off: with
it (0.15-0.2 rad/s, weights 2000-3000) the search settled on slow, low-gain policies (T up
to 0.246 s, 3 of 18 development seeds within 2 % of T* against 13 without).

**Start** at v_c = the task's hit velocity (3 rad/s, a figure of the task, not of the
plant; the first releases started at 2): the median episodes to within 5 % of T* on the
development seeds fell from 49.5 to 22.5.

The cost of robustness is paid in motion time: the learned serve brakes earlier than the
nominal optimum (about 1 % of T). It stays model-free: the perturbations scale and delay
signals the learner already has (its command, its velocity reading) and the margin and the
check use the episode's reported hit velocity error; no plant parameter is known or used.
The figures: ``docs/learning_benchmark.md`` (fresh seeds, ``scripts/bench_model_free.py``).

Randomness: CMA-ES draws its samples through our ``numpy.random.Generator`` (pycma's
``randn`` option; its own seeding is off), the environment's reset seed of episode i is
drawn from ``SeedSequence(seed, spawn_key=(i,))`` and the perturbations from keyed
``SeedSequence``s (:mod:`badminton_twin.learn.switching_explore`). So a run is a function
of the seed.

Checkpoints (npz, no pickle): the candidates and their returns, episode by episode, and
the history. Resuming replays them: the generator is re-seeded, each generation is asked
again (the checkpoint's candidates must come out, else the file is refused) and told the
logged returns without rollouts; episodes after the checkpoint run live. A resumed run is
the uninterrupted run.

Any gymnasium environment works whose observation has an angle-like and a velocity-like
entry (``angle_index``, ``velocity_index``) and whose action is a bounded scalar Box (the
bounds are read from the action space).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from badminton_twin.learn.envs import episode_step_limit
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.rollout import Episode, run_episode
from badminton_twin.learn.state import EpisodeCallback
from badminton_twin.learn.switching_check import final_check, shifted_check
from badminton_twin.learn.switching_config import (
    CHECK,
    DRAW_SCOPES,
    EXPLORE,
    LEGACY_VALUES,
    MEAN,
    STRATA_LAYOUTS,
    SwitchingConfig,
)
from badminton_twin.learn.switching_explore import Actor, Perturbation, check_actor, exploring_actor
from badminton_twin.learn.switching_policy import SwitchingPolicy, action_bounds
from badminton_twin.learn.switching_state import SwitchingState

__all__ = [
    "CHECK",
    "DRAW_SCOPES",
    "EXPLORE",
    "LEGACY_VALUES",
    "MEAN",
    "STRATA_LAYOUTS",
    "SwitchingConfig",
    "SwitchingResult",
    "episode_seed",
    "train_switching",
]


@dataclass
class SwitchingResult:
    state: SwitchingState
    policy: SwitchingPolicy  #: the last evaluated mean (the initial policy before one)


PolicyFactory = Callable[[np.ndarray], SwitchingPolicy]


def _policy_factory(env: gym.Env, config: SwitchingConfig) -> PolicyFactory:
    lo, hi = action_bounds(env)
    obs = env.observation_space
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
        raise LearnError(f"the switching learner needs a 1-D Box observation, got {obs}")
    if max(config.angle_index, config.velocity_index) >= obs.shape[0]:
        raise LearnError(f"angle_index/velocity_index beyond the observation's {obs.shape[0]} entries")
    fixed = {
        "u_low": lo,
        "u_high": hi,
        "target_angle": config.target_angle,
        "angle_index": config.angle_index,
        "velocity_index": config.velocity_index,
    }
    h = getattr(env.unwrapped, "dt", None)  # the control period, if the environment tells it
    if config.switch_within_period and isinstance(h, int | float) and math.isfinite(h) and 0 < h <= 1:
        fixed["period_s"] = float(h)
    return lambda x: SwitchingPolicy.from_search(x, **fixed)


def _make_es(config: SwitchingConfig, seed: int) -> Any:
    import cma

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31,)))

    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    opts = {
        "popsize": config.popsize,
        "CMA_cmean": config.mean_learning_rate,
        "randn": randn,
        "seed": math.nan,  # pycma seeds nothing: every draw is ours
        "verbose": -9,
        "tolfun": 0.0,
        "tolx": 0.0,
        "tolfunhist": 0.0,
        "tolstagnation": 10**9,
        "tolflatfitness": 10**9,
        "maxiter": math.inf,
    }
    return cma.CMAEvolutionStrategy(config.x0().tolist(), config.initial_step, opts)


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` (0-based) of a run seeded ``seed``."""
    return int(np.random.SeedSequence(seed, spawn_key=(episode,)).generate_state(1)[0] >> 1)


def _record(state: SwitchingState, x: np.ndarray, ep: Episode, sigma: float, kind: float) -> dict[str, float]:
    ret = ep.total_reward if np.all(np.isfinite(ep.rewards)) else -math.inf
    is_mean = kind == MEAN
    info = ep.info
    state.candidates.append([float(v) for v in x])
    state.returns.append(float(ret))
    state.kinds.append(kind)
    state.hit_errors.append(float(info.get("hit_velocity_error_rad_s", math.nan)))
    if is_mean:
        state.policy_index = state.episode
    row = {
        "total_reward": float(ret),
        "steps": float(ep.steps),
        "motion_time_s": float(info.get("motion_time_s", math.nan)),
        "hit_velocity_rad_s": float(info.get("hit_velocity_rad_s", math.nan)),
        "terminated": float(ep.terminated),
        "sigma": float(sigma),
        "angle_rad": math.nan,
        "actor_updated": float(is_mean),
    }
    h = state.history
    for key in ("total_reward", "motion_time_s", "hit_velocity_rad_s"):
        last = h[f"policy_{key}"][-1] if h[f"policy_{key}"] else math.nan
        row[f"policy_{key}"] = row[key] if is_mean else last
    for k, v in row.items():
        h[k].append(v)
    state.episode += 1
    return row


class _Episodes:
    """Runs episode i live, or replays it from the state when the state already has it."""

    def __init__(
        self,
        env: gym.Env,
        config: SwitchingConfig,
        state: SwitchingState,
        make_policy: PolicyFactory,
        callback: EpisodeCallback | None,
    ) -> None:
        self.env, self.state, self.make_policy, self.callback = env, state, make_policy, callback
        self.config = config
        self.logged = state.episode
        self.max_steps = episode_step_limit(env, config.max_episode_steps)
        p0 = make_policy(config.x0())
        self.m = config.episodes_per_candidate
        dt = getattr(env.unwrapped, "dt", None)  # the control period h, for the check's difference
        self.dt_s = float(dt) if isinstance(dt, int | float) and math.isfinite(dt) and dt > 0 else None
        self.perturbation = Perturbation(
            action_noise_v=config.action_noise * 0.5 * (p0.u_high - p0.u_low),
            action_gain_spread=config.action_gain_spread,
            velocity_noise_rad_s=config.velocity_noise_rad_s,
            velocity_lag_steps=config.velocity_lag_steps,
            layout=config.strata_layout,
        )

    def score(self, i: int) -> float:
        """Episode i's return, w_v (|e| - m_v)^2 lower when its hit velocity error e is beyond m_v."""
        st, c = self.state, self.config
        e = st.hit_errors[i] if i < len(st.hit_errors) else math.nan
        miss = max(0.0, abs(e) - c.hit_margin_rad_s) if math.isfinite(e) else 0.0
        return st.returns[i] - c.hit_margin_weight * miss * miss

    def run(self, i: int, x: np.ndarray, sigma: float, stratum: tuple[int, int, int] | None) -> float:
        """The score of episode i (0-based) with the policy of x: perturbed, its draws keyed by
        ``stratum`` = (key, j, m), or the mean's deterministic episode if ``stratum`` is None."""
        return self.run_kind(i, x, sigma, stratum, MEAN if stratum is None else EXPLORE)

    def run_kind(
        self,
        i: int,
        x: np.ndarray,
        sigma: float,
        stratum: tuple[int, int, int] | None,
        kind: float,
        condition: str | None = None,
    ) -> float:
        """Episode i as :meth:`run`; ``condition``: a final-check episode of that condition
        (:func:`~badminton_twin.learn.switching_explore.check_actor`) instead of ``stratum``."""
        st = self.state
        if i < self.logged:  # replay: the checkpoint's episode must come out again
            if not np.array_equal(x, np.array(st.candidates[i])) or st.kinds[i] != kind:
                raise LearnError(
                    f"the checkpoint does not replay at episode {i + 1} (other settings, or a run "
                    "extended past its final check?)"
                )
            return self.score(i) if kind != MEAN else st.returns[i]
        pol = self.make_policy(x)
        act: Actor = pol.action
        if condition is not None:
            c = self.config
            act = check_actor(pol, condition, 1.0 - c.action_gain_spread, self.dt_s, c.velocity_lag_steps)
        elif stratum is not None:
            key, j, m = stratum
            act = exploring_actor(pol, self.perturbation, st.seed, key, (j, m))
        ep = run_episode(self.env, act, self.max_steps, episode_seed(st.seed, i))
        row = _record(st, x, ep, sigma, kind)
        row["episode"] = st.episode
        if self.callback is not None:
            self.callback(st, row)  # type: ignore[arg-type]  # the shared callback type names TrainState
        return self.score(i) if kind != MEAN else row["total_reward"]


def train_switching(
    env: gym.Env,
    config: SwitchingConfig,
    episodes: int,
    *,
    seed: int = 0,
    state: SwitchingState | None = None,
    callback: EpisodeCallback | None = None,
) -> SwitchingResult:
    """Search the switching policy's parameters until ``episodes`` episodes are done in total.

    Each generation: ``episodes_per_candidate`` perturbed exploring episodes of each of the
    ``popsize`` candidates, CMA-ES told their returns (the worst stratum's, or the mean), then
    one deterministic, unperturbed episode of the new mean (the learned policy). ``state``
    continues a run (its logged episodes are replayed; ``seed`` then is the state's).
    """
    make_policy = _policy_factory(env, config)
    if state is None:
        state = SwitchingState(algo="switching", episode=0, seed=int(seed))
    es = _make_es(config, state.seed)
    runner = _Episodes(env, config, state, make_policy, callback)
    m, shared = config.episodes_per_candidate, config.draw_scope == "generation"
    C = config.check_episodes if episodes >= config.check_episodes + config.popsize * m + 1 else 0
    search = episodes - C
    if 0 < search < runner.logged and state.kinds[search - 1] == CHECK == state.kinds[search]:
        raise LearnError(
            f"a finished run is extended by at least its {C} check episodes and a generation "
            f"({C + config.popsize * m + 1} episodes)"
        )
    if C and 0 < search < runner.logged and CHECK not in state.kinds:  # too short for a check before
        raise LearnError(
            f"a finished run of {runner.logged} episodes (too short for a final check) is extended "
            f"to at least {runner.logged + C} episodes, its search and the {C} check episodes"
        )
    i = generation = 0  # episodes consumed, replayed or live

    def skip(i: int) -> int:  # a finished run extended: its earlier check's episodes are spent
        while i < min(runner.logged, search) and state.kinds[i] == CHECK:
            i += 1
        return i

    while i < search:
        sigma = float(es.sigma)
        X = [np.asarray(x, dtype=np.float64) for x in es.ask()]
        fitness = []
        for x in X:
            returns = []
            for j in range(m):  # stratum j: the draws of (generation, j) or of i
                i = skip(i)
                if i >= search:
                    break
                returns.append(runner.run(i, x, sigma, (generation * m + j if shared else i, j, m)))
                i += 1
            if len(returns) < m:
                break
            fitness.append(-float(np.min(returns) if config.worst_stratum else np.mean(returns)))
        if len(fitness) < len(X):
            break
        es.tell(X, [f if math.isfinite(f) else 1e12 for f in fitness])
        i = skip(i)
        if i < search:
            runner.run(i, np.asarray(es.mean, dtype=np.float64), float(es.sigma), None)
            i += 1
        generation += 1
    if C:
        first = max(search, i)  # the episodes of a cut generation are spent (counted), not told
        check = shifted_check if config.final_check == "shifted" else final_check
        check(runner, state, first, C, float(es.sigma))
    x_policy = state.policy_x
    return SwitchingResult(state=state, policy=make_policy(config.x0() if x_policy is None else x_policy))
