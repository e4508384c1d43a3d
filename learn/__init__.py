"""Model-free learning of the serve: the modified Natural Actor-Critic (mNAC, Algorithm 1) and eNAC.

Talks to gymnasium environments only (no MuJoCo, no twin internals).
"""

from badminton_twin.learn.common import (
    Episode,
    TrainState,
    collect_episode,
    convergence_episode,
    evaluate_policy,
    make_env,
)
from badminton_twin.learn.enac import ENACConfig, train_enac
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF
from badminton_twin.learn.mnac import MNACConfig, TrainResult, build_policy, train_mnac
from badminton_twin.learn.policy_io import (
    PolicyFile,
    load_checkpoint,
    load_policy,
    save_checkpoint,
    save_policy,
)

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
