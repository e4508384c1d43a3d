"""Model-free learning of the serve: the modified Natural Actor-Critic (mNAC, Algorithm 1) and eNAC.

Talks to gymnasium environments only (no MuJoCo, no twin internals). Modules, by job:
``envs`` (making the environment, the spaces accepted), ``rollout`` (one episode),
``features`` (RBF features, the Gaussian policy), ``actor`` (initial policy, update gate and
refusals), ``critic`` (the safe solve, forgetting), ``state`` (the training state),
``convergence`` (when a curve has converged), ``mnac`` and ``enac`` (the algorithms),
``policy_io`` (policy and checkpoint files), ``blas`` (one OpenBLAS thread).
"""

from badminton_twin.learn.actor import build_policy
from badminton_twin.learn.convergence import convergence_episode
from badminton_twin.learn.enac import ENACConfig, train_enac
from badminton_twin.learn.envs import make_env
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF
from badminton_twin.learn.mnac import MNACConfig, train_mnac
from badminton_twin.learn.policy_io import (
    PolicyFile,
    load_checkpoint,
    load_policy,
    save_checkpoint,
    save_policy,
)
from badminton_twin.learn.rollout import Episode, collect_episode, evaluate_policy
from badminton_twin.learn.state import TrainResult, TrainState

__all__ = [
    "ENACConfig",
    "Episode",
    "GaussianPolicy",
    "LearnError",
    "MNACConfig",
    "NormalizedRBF",
    "PolicyFile",
    "TrainResult",
    "TrainState",
    "build_policy",
    "collect_episode",
    "convergence_episode",
    "evaluate_policy",
    "load_checkpoint",
    "load_policy",
    "make_env",
    "save_checkpoint",
    "save_policy",
    "train_enac",
    "train_mnac",
]
