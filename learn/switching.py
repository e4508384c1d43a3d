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
``popsize`` candidates, runs one episode of each with exploration noise on the action
(``action_noise`` of the half range, Gaussian: 0.02 V on the twin, mNAC's lowest sigma) and
tells CMA-ES their returns (it minimizes -return); then one deterministic episode of the
new distribution mean, the learned policy. **Every rollout is an episode** and is counted,
the mean's evaluations included. Why the noise: on a deterministic environment the best
noise-free return sits on a knife edge (measured on the twin: T = 0.214 s but 70-92 % of
validation's combined serves, failing the drive-gain and velocity-noise sweeps); the returns
of perturbed episodes favour policies that are insensitive to perturbations (0.216 s, 100 %).

Randomness: CMA-ES draws its samples through our ``numpy.random.Generator`` (pycma's
``randn`` option; its own seeding is off), the environment's reset seed of episode i is
drawn from ``SeedSequence(seed, spawn_key=(i,))`` and its action noise from
``SeedSequence(seed, spawn_key=(i, 1))``. So a run is a function of the seed.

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

import io
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from badminton_twin.atomic import write_bytes_atomic
from badminton_twin.learn.envs import episode_step_limit
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.rollout import Episode, run_episode
from badminton_twin.learn.state import EpisodeCallback
from badminton_twin.learn.switching_policy import SwitchingPolicy, action_bounds

CHECKPOINT_FORMAT = "badminton-twin/switching-checkpoint"
VERSION = 1
#: Per-episode history (the learning curve); the ``best_*`` entries are the incumbent's.
HISTORY_KEYS = (
    "total_reward",
    "steps",
    "motion_time_s",
    "hit_velocity_rad_s",
    "terminated",
    "sigma",  # CMA-ES step size when the candidate was drawn
    "angle_rad",  # NaN (no gradient): kept for the shared learning-curve tools
    "actor_updated",  # 1.0 for the deterministic episode of a new mean (the learned policy)
    "policy_total_reward",
    "policy_motion_time_s",
    "policy_hit_velocity_rad_s",
)


@dataclass(frozen=True)
class SwitchingConfig:
    """Settings of the switching learner. The initial values are orders of magnitude."""

    initial_accel_rad_s2: float = 20.0  #: a_c at the start
    initial_velocity_rad_s: float = 2.0  #: v_c at the start
    initial_gain_per_rad_s: float = 2.0  #: K at the start (saturates at 0.5 rad/s of error)
    initial_step: float = 0.5  #: CMA-ES sigma_0 in the coordinates (ln a_c, v_c, ln K)
    popsize: int = 6  #: candidates (episodes) per generation
    target_angle: float = 0.0  #: q_c, where the braking curve ends (the hit angle)
    angle_index: int = 0
    velocity_index: int = 1
    #: exploration noise on the candidates' actions, a fraction of the half range (0.1: 0.02 V,
    #: mNAC's sigma_min): the returns then favour policies insensitive to perturbations
    action_noise: float = 0.1
    max_episode_steps: int = 1000  #: used only if the environment has no TimeLimit

    def __post_init__(self) -> None:
        for name in ("initial_accel_rad_s2", "initial_gain_per_rad_s", "initial_step"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise LearnError(f"{name} must be > 0, got {v}")
        for name in ("initial_velocity_rad_s", "target_angle"):
            if not math.isfinite(getattr(self, name)):
                raise LearnError(f"{name} must be finite")
        if not (isinstance(self.popsize, int) and self.popsize >= 2):
            raise LearnError(f"popsize must be an integer >= 2, got {self.popsize}")
        if self.angle_index == self.velocity_index or min(self.angle_index, self.velocity_index) < 0:
            raise LearnError("angle_index and velocity_index must be two different entries")
        if not (math.isfinite(self.action_noise) and 0.0 <= self.action_noise <= 1.0):
            raise LearnError(f"action_noise must be in [0, 1], got {self.action_noise}")
        if self.max_episode_steps < 1:
            raise LearnError("max_episode_steps must be >= 1")

    def x0(self) -> np.ndarray:
        return np.array(
            [
                math.log(self.initial_accel_rad_s2),
                self.initial_velocity_rad_s,
                math.log(self.initial_gain_per_rad_s),
            ]
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SwitchingConfig:
        try:
            return cls(**d)
        except TypeError as exc:
            raise LearnError(f"bad switching configuration: {exc}") from None


@dataclass
class SwitchingState:
    """The run so far: every candidate and its return (what a resume replays), and the history."""

    algo: str
    episode: int
    seed: int
    candidates: list[list[float]] = field(default_factory=list)  #: search vector of each episode
    returns: list[float] = field(default_factory=list)
    kinds: list[float] = field(default_factory=list)  #: 0 an exploring candidate, 1 a mean's evaluation
    policy_index: int | None = None  #: the episode (0-based) of the learned policy's evaluation
    history: dict[str, list[float]] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        for key in HISTORY_KEYS:
            self.history.setdefault(key, [])

    @property
    def policy_x(self) -> np.ndarray | None:
        """The search vector of the learned policy (the last evaluated mean), None before one."""
        return None if self.policy_index is None else np.array(self.candidates[self.policy_index])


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
    return lambda x: SwitchingPolicy.from_search(x, **fixed)


def _make_es(config: SwitchingConfig, seed: int) -> Any:
    import cma

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31,)))

    def randn(*shape: int) -> np.ndarray:
        return rng.standard_normal(shape)

    opts = {
        "popsize": config.popsize,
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


def _record(
    state: SwitchingState, x: np.ndarray, ep: Episode, sigma: float, is_mean: bool
) -> dict[str, float]:
    ret = ep.total_reward if np.all(np.isfinite(ep.rewards)) else -math.inf
    state.candidates.append([float(v) for v in x])
    state.returns.append(float(ret))
    state.kinds.append(1.0 if is_mean else 0.0)
    if is_mean:
        state.policy_index = state.episode
    info = ep.info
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
        self.logged = state.episode
        self.max_steps = episode_step_limit(env, config.max_episode_steps)
        self.noise = (
            config.action_noise * 0.5 * (make_policy(config.x0()).u_high - make_policy(config.x0()).u_low)
        )

    def run(self, i: int, x: np.ndarray, sigma: float, is_mean: bool) -> float:
        """The return of episode i (0-based) with the policy of x (exploring unless ``is_mean``)."""
        st = self.state
        if i < self.logged:  # replay: the checkpoint's episode must come out again
            if not np.array_equal(x, np.array(st.candidates[i])) or st.kinds[i] != float(is_mean):
                raise LearnError(f"the checkpoint does not replay at episode {i + 1} (other settings?)")
            return st.returns[i]
        pol = self.make_policy(x)
        act = pol.action
        if not is_mean and self.noise > 0:  # exploration on the action, as mNAC's sigma
            rng = np.random.default_rng(np.random.SeedSequence(st.seed, spawn_key=(i, 1)))
            lo, hi = pol.u_low, pol.u_high

            def act(obs: np.ndarray) -> float:
                return min(hi, max(lo, pol.action(obs) + self.noise * float(rng.standard_normal())))

        ep = run_episode(self.env, act, self.max_steps, episode_seed(st.seed, i))
        row = _record(st, x, ep, sigma, is_mean)
        row["episode"] = st.episode
        if self.callback is not None:
            self.callback(st, row)  # type: ignore[arg-type]  # the shared callback type names TrainState
        return row["total_reward"]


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

    Each generation: ``popsize`` exploring episodes of the candidates, CMA-ES told their
    returns, then one deterministic episode of the new mean (the learned policy). ``state``
    continues a run (its logged episodes are replayed; ``seed`` then is the state's).
    """
    make_policy = _policy_factory(env, config)
    if state is None:
        state = SwitchingState(algo="switching", episode=0, seed=int(seed))
    es = _make_es(config, state.seed)
    runner = _Episodes(env, config, state, make_policy, callback)
    i = 0  # episodes consumed, replayed or live
    while i < episodes:
        sigma = float(es.sigma)
        X = [np.asarray(x, dtype=np.float64) for x in es.ask()]
        fitness = []
        for x in X[: episodes - i]:
            fitness.append(-runner.run(i, x, sigma, False))
            i += 1
        if len(fitness) < len(X):
            break
        es.tell(X, [f if math.isfinite(f) else 1e12 for f in fitness])
        if i < episodes:
            runner.run(i, np.asarray(es.mean, dtype=np.float64), float(es.sigma), True)
            i += 1
    x_policy = state.policy_x
    return SwitchingResult(state=state, policy=make_policy(config.x0() if x_policy is None else x_policy))


# ---------------------------------------------------------------------- checkpoints (npz, no pickle)
def save_switching_checkpoint(path: Path, state: SwitchingState, **meta: Any) -> Path:
    """The state as npz (atomically): ``candidates``, ``returns``, ``history_<key>``, ``meta`` (JSON)."""
    m = {
        "format": CHECKPOINT_FORMAT,
        "version": VERSION,
        "algo": state.algo,
        "episode": state.episode,
        "seed": state.seed,
        "policy_index": state.policy_index,
        "events": state.events,
    }
    m.update(meta)
    arrays = {
        "candidates": np.asarray(state.candidates, dtype=np.float64).reshape(-1, 3),
        "returns": np.asarray(state.returns, dtype=np.float64),
        "kinds": np.asarray(state.kinds, dtype=np.float64),
        "meta": np.array(json.dumps(m, allow_nan=False)),
    }
    for key in HISTORY_KEYS:
        arrays[f"history_{key}"] = np.asarray(state.history[key], dtype=np.float64)
    buf = io.BytesIO()
    np.savez(buf, **cast("dict[str, Any]", arrays))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(Path(path), buf.getvalue())
    return Path(path)


def is_switching_checkpoint(meta: Any) -> bool:
    return isinstance(meta, dict) and meta.get("format") == CHECKPOINT_FORMAT


def switching_state_from_npz(
    arrays: dict[str, np.ndarray], meta: dict[str, Any], where: str
) -> SwitchingState:
    """The state of a checkpoint's arrays and meta (validated)."""
    if meta.get("version") != VERSION:
        raise LearnError(f"checkpoint {where}: unsupported version {meta.get('version')!r}")
    need = {"candidates", "returns", "kinds"} | {f"history_{k}" for k in HISTORY_KEYS}
    missing = sorted(need - set(arrays))
    if missing:
        raise LearnError(f"checkpoint {where} lacks {', '.join(missing)}")
    n = meta.get("episode")
    if not isinstance(n, int) or n < 0:
        raise LearnError(f"checkpoint {where}: bad episode count {n!r}")
    X, R, K = arrays["candidates"], arrays["returns"], arrays["kinds"]
    if (
        X.dtype != np.float64
        or R.dtype != np.float64
        or X.shape != (n, 3)
        or R.shape != (n,)
        or K.shape != (n,)
    ):
        raise LearnError(
            f"checkpoint {where}: candidates {X.shape} / returns {R.shape} do not match {n} episodes"
        )
    if not np.all(np.isfinite(X)):
        raise LearnError(f"checkpoint {where}: non-finite candidates")
    history = {k: arrays[f"history_{k}"].tolist() for k in HISTORY_KEYS}
    if any(len(v) != n for v in history.values()):
        raise LearnError(f"checkpoint {where}: history length differs from the episode count {n}")
    best = meta.get("policy_index")
    if best is not None and not (isinstance(best, int) and 0 <= best < n):
        raise LearnError(f"checkpoint {where}: bad policy_index {best!r}")
    seed = meta.get("seed")
    if not isinstance(seed, int):
        raise LearnError(f"checkpoint {where}: bad seed {seed!r}")
    return SwitchingState(
        algo="switching",
        episode=n,
        seed=seed,
        candidates=X.tolist() if n else [],
        returns=R.tolist(),
        kinds=K.tolist(),
        policy_index=best,
        history=history,
        events=list(meta.get("events", [])),
    )
