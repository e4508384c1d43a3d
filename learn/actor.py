"""What the actors of mNAC and eNAC share: the initial policy and value basis, the gate's
angle between consecutive natural gradients, and the refusal of a bad update."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from badminton_twin.learn.envs import check_env_spaces, observation_box
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF

#: How sigma is chosen (see :mod:`badminton_twin.learn.mnac`).
SIGMA_RULES = ("natural-gradient", "fixed")
#: Largest RBF grid accepted (features per basis): the critic's A is (n_psi + n_phi)^2.
MAX_FEATURES = 4096


def make_policy(
    features: NormalizedRBF,
    theta_init: float,
    sigma_init: float,
    sigma_min: float,
    sigma_max: float,
    learn_sigma: bool,
) -> GaussianPolicy:
    """The Gaussian policy with every theta entry ``theta_init`` and sigma = ``sigma_init``."""
    theta = np.full(features.n_features, float(theta_init))
    eta = GaussianPolicy.eta_for_sigma(sigma_init, sigma_min, sigma_max)
    return GaussianPolicy(features, theta, eta, sigma_min, sigma_max, learn_sigma)


def build_policy(env: gym.Env, config: Any) -> tuple[GaussianPolicy, NormalizedRBF]:
    """The initial policy pi_theta_0 and the value basis phi for ``env`` (mNAC and eNAC configs)."""
    check_env_spaces(env)
    low, high = observation_box(env, config.obs_low, config.obs_high)
    dim = low.size
    for name in ("policy_centres", "value_centres"):
        grid = getattr(config, name, None)
        if grid is not None and len(grid) != dim:
            raise LearnError(f"{name} needs {dim} entries (one per observation dimension), got {list(grid)}")
        if grid is not None and math.prod(grid) > MAX_FEATURES:
            raise LearnError(
                f"{name} {'x'.join(map(str, grid))} gives {math.prod(grid)} features; at most {MAX_FEATURES} "
                "(the critic solves a dense system of twice that size)"
            )
    psi = NormalizedRBF(low, high, config.policy_centres, config.width_factor)
    grid_v = getattr(config, "value_centres", None) or config.policy_centres
    phi = NormalizedRBF(low, high, grid_v, config.width_factor)
    policy = make_policy(
        psi,
        config.theta_init,
        config.sigma_init,
        config.sigma_min,
        config.sigma_max,
        config.sigma_rule == "natural-gradient",
    )
    return policy, phi


def angle_between(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """The angle between two vectors in rad (NaN if one is missing or zero): the update gate
    compares it with epsilon for consecutive natural-gradient estimates."""
    if a is None or b is None:
        return math.nan
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if not (na > 0.0 and nb > 0.0) or not (math.isfinite(na) and math.isfinite(nb)):
        return math.nan
    c = float(a @ b) / (na * nb)
    return math.acos(min(1.0, max(-1.0, c)))


def update_problem(policy: GaussianPolicy, new_params: np.ndarray, max_abs_theta: float) -> str | None:
    """Why the actor update to ``new_params`` is refused (not finite, or a diverging policy
    beyond ``max_abs_theta``), or None when it is fine."""
    if not np.all(np.isfinite(new_params)):
        return "the actor update is not finite"
    theta = new_params[: policy.features.n_features]
    if float(np.max(np.abs(theta))) > max_abs_theta:
        return f"diverging policy: |theta|_inf {np.max(np.abs(theta)):.3g} > {max_abs_theta:g}"
    return None
