"""What mNAC and eNAC share: the environment, one episode of interaction, the training state,
safe linear algebra and the natural-gradient angle.

Only gymnasium is used: any environment with a low-dimensional ``Box`` observation and a
one-dimensional ``Box`` action works (``module:EnvId-v0`` imports ``module`` first).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.linalg

from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF

#: Observation spaces larger than this get too many grid features (n_centres ** dim).
MAX_OBS_DIM = 4


def make_env(env_id: str) -> gym.Env:
    """``gym.make(env_id)``; ``"module:EnvId-v0"`` imports ``module`` first (it registers the id)."""
    if not isinstance(env_id, str) or not env_id.strip():
        raise LearnError("--env needs an environment id such as 'badminton_twin.twin:BadmintonHit-v0'")
    module, sep, name = env_id.rpartition(":")
    if sep:
        if not module or not name:
            raise LearnError(f"bad environment id {env_id!r}: use 'module:EnvId-v0' or 'EnvId-v0'")
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise LearnError(f"cannot import the environment module {module!r}: {exc}") from None
    else:
        name = env_id
    try:
        env = gym.make(name)
    except gym.error.Error as exc:
        raise LearnError(f"cannot make environment {env_id!r}: {exc}") from None
    check_env_spaces(env)
    return env


def check_env_spaces(env: gym.Env) -> None:
    """Refuse environments mNAC cannot handle, with a clear reason."""
    obs, act = env.observation_space, env.action_space
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1 or not 1 <= obs.shape[0] <= MAX_OBS_DIM:
        raise LearnError(
            f"the observation space must be a 1-D Box with 1 to {MAX_OBS_DIM} entries, got {obs}"
        )
    if not isinstance(act, gym.spaces.Box) or act.shape != (1,):
        raise LearnError(f"the action space must be a Box of shape (1,), got {act}")


def observation_box(
    env: gym.Env, low: tuple[float, ...] | None, high: tuple[float, ...] | None
) -> tuple[np.ndarray, np.ndarray]:
    """The box the RBF grid covers: the override if given, else the observation space's bounds."""
    space = env.observation_space
    lo = np.asarray(space.low if low is None else low, dtype=np.float64)
    hi = np.asarray(space.high if high is None else high, dtype=np.float64)
    if lo.shape != space.shape or hi.shape != space.shape:
        raise LearnError(f"the feature box must have {space.shape[0]} entries, got {lo.size} and {hi.size}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise LearnError(
            "the observation space is unbounded: give the feature box explicitly (obs_low/obs_high, "
            "--obs-low/--obs-high)"
        )
    return lo, hi


def control_period_s(env: gym.Env) -> float | None:
    """The environment's sampling time h if it tells it (``config.control_dt_s`` or ``dt``)."""
    base = env.unwrapped
    cfg = getattr(base, "config", None)
    h = getattr(cfg, "control_dt_s", None)
    if h is None:
        h = getattr(base, "dt", None)
    return float(h) if isinstance(h, int | float) and math.isfinite(h) and h > 0 else None


def episode_step_limit(env: gym.Env, default: int) -> int:
    spec = getattr(env, "spec", None)
    n = getattr(spec, "max_episode_steps", None)
    return int(n) if n else int(default)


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
    x, _ = env.reset(seed=seed)
    feats, theta, sigma = policy.features, policy.theta, policy.sigma
    xs, us, rs, psis = [np.asarray(x, dtype=np.float64).copy()], [], [], []
    terminated = truncated = False
    info: dict[str, Any] = {}
    u_buf = np.zeros(1)
    for _ in range(max_steps):
        psi = feats(xs[-1])
        u = float(psi @ theta)
        if not deterministic:
            u += sigma * float(rng.standard_normal())
        u_buf[0] = u
        x, r, terminated, truncated, info = env.step(u_buf)
        psis.append(psi)
        us.append(u)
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
        psi=np.array(psis).reshape(len(us), feats.n_features),
        terminated=bool(terminated),
        truncated=bool(truncated),
        info=dict(info),
    )


def evaluate_policy(env: gym.Env, policy: GaussianPolicy, max_steps: int, env_seed: int = 0) -> Episode:
    """One deterministic episode with the policy's mean action (no exploration)."""
    return collect_episode(
        env, policy, np.random.default_rng(0), max_steps, deterministic=True, env_seed=env_seed
    )


# ---------------------------------------------------------------------- training state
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


def initial_state(algo: str, policy: GaussianPolicy, n_critic: int, delta: float, rng: np.random.Generator):
    return TrainState(
        algo=algo,
        episode=0,
        theta=policy.theta.copy(),
        eta=policy.eta,
        A=delta * np.eye(n_critic),
        b=np.zeros(n_critic),
        z=np.zeros(n_critic),
        w_prev=None,
        rng_state=rng.bit_generator.state,
    )


# ---------------------------------------------------------------------- numerics
@dataclass(frozen=True)
class SolveResult:
    x: np.ndarray | None  #: None when the system was refused
    rcond: float  #: LAPACK's reciprocal condition number estimate (1-norm)
    problem: str | None  #: why it was refused


def safe_solve(A: np.ndarray, b: np.ndarray, min_rcond: float) -> SolveResult:
    """x = A^{-1} b via LU, refusing a singular, ill-conditioned or non-finite system."""
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return SolveResult(None, 0.0, "the statistics A or b hold non-finite values")
    lu, piv, info = scipy.linalg.lapack.dgetrf(A)
    if info != 0:
        return SolveResult(None, 0.0, f"A is singular (LU pivot {info} is zero)")
    anorm = float(np.abs(A).sum(axis=0).max())
    rcond, _ = scipy.linalg.lapack.dgecon(lu, anorm, norm="1")
    rcond = float(rcond)
    if not rcond >= min_rcond:
        return SolveResult(None, rcond, f"A is ill-conditioned (rcond {rcond:.2e} < {min_rcond:.0e})")
    x, info = scipy.linalg.lapack.dgetrs(lu, piv, b)
    if info != 0 or not np.all(np.isfinite(x)):
        return SolveResult(None, rcond, "the critic solution is not finite")
    return SolveResult(x, rcond, None)


def angle_between(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """The angle between two vectors in rad (NaN if one is missing or zero)."""
    if a is None or b is None:
        return math.nan
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if not (na > 0.0 and nb > 0.0) or not (math.isfinite(na) and math.isfinite(nb)):
        return math.nan
    c = float(a @ b) / (na * nb)
    return math.acos(min(1.0, max(-1.0, c)))


def convergence_episode(
    total_rewards: np.ndarray, window: int = 10, tol: float = 0.2, final_window: int = 20
) -> int | None:
    """First episode (1-based) from which the running mean of ``window`` episodes stays within
    ``tol`` (relative) of the final level, the mean of the last ``final_window`` episodes.

    None if the run is shorter than ``window + final_window`` episodes or the last running
    mean is not within the band.
    """
    r = np.asarray(total_rewards, dtype=np.float64)
    if r.size < window + final_window or not np.all(np.isfinite(r)):
        return None
    final = r[-final_window:].mean()
    run = np.convolve(r, np.ones(window) / window, mode="valid")  # run[i] = mean(r[i : i + window])
    ok = np.abs(run - final) <= tol * abs(final)
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first = 0 if bad.size == 0 else int(bad[-1]) + 1
    return first + window  # the episode that ends the first window of the band


def make_policy(
    features: NormalizedRBF,
    theta_init: float,
    sigma_init: float,
    sigma_min: float,
    sigma_max: float,
    learn_sigma: bool,
) -> GaussianPolicy:
    theta = np.full(features.n_features, float(theta_init))
    eta = GaussianPolicy.eta_for_sigma(sigma_init, sigma_min, sigma_max)
    return GaussianPolicy(features, theta, eta, sigma_min, sigma_max, learn_sigma)


def reject_nonfinite_samples(state: TrainState, ep: Episode) -> bool:
    """True (and an event logged, the gradient history reset) if ``ep`` holds non-finite samples."""
    if np.all(np.isfinite(ep.rewards)) and np.all(np.isfinite(ep.obs)):
        return False
    state.events.append(
        {
            "episode": state.episode + 1,
            "kind": "samples",
            "detail": "non-finite rewards or states; episode not used",
        }
    )
    state.w_prev = None
    return True
