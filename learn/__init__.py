"""Model-free learning of the serve: the modified Natural Actor-Critic (mNAC, Algorithm 1) and eNAC.

Talks to gymnasium environments only (no MuJoCo, no twin internals). Modules, by job:
``envs`` (making the environment, the spaces accepted), ``rollout`` (one episode),
``features`` (RBF features, the Gaussian policy), ``actor`` (initial policy, update gate and
refusals), ``critic`` (the safe solve, forgetting), ``state`` (the training state),
``convergence`` (when a curve has converged), ``mnac`` and ``enac`` (the algorithms),
``policy_io`` (policy files), ``checkpoint_io`` (checkpoints), ``file_checks`` (what they share), ``blas`` (one OpenBLAS thread); ``switching``,
``switching_policy``, ``switching_explore`` (its perturbed exploring episodes) and
``switching_state`` (its run and checkpoints): the structured learner (a switching-curve
policy searched by CMA-ES on episode returns: prior knowledge of the solution's form, no model).
"""

from badminton_twin.learn.actor import build_policy
from badminton_twin.learn.checkpoint_io import (
    checkpoint_algo,
    load_checkpoint,
    load_switching_checkpoint,
    save_checkpoint,
)
from badminton_twin.learn.convergence import convergence_episode
from badminton_twin.learn.enac import ENACConfig, train_enac
from badminton_twin.learn.envs import make_env
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF
from badminton_twin.learn.mnac import MNACConfig, train_mnac
from badminton_twin.learn.policy_io import PolicyFile, load_policy, save_policy
from badminton_twin.learn.rollout import Episode, collect_episode, evaluate_policy
from badminton_twin.learn.state import TrainResult, TrainState
from badminton_twin.learn.switching import SwitchingConfig, SwitchingResult, train_switching
from badminton_twin.learn.switching_policy import SwitchingPolicy, evaluate_deterministic
from badminton_twin.learn.switching_state import SwitchingState, save_switching_checkpoint

__all__ = [
    "ENACConfig",
    "Episode",
    "GaussianPolicy",
    "LearnError",
    "MNACConfig",
    "NormalizedRBF",
    "PolicyFile",
    "SwitchingConfig",
    "SwitchingPolicy",
    "SwitchingResult",
    "SwitchingState",
    "TrainResult",
    "TrainState",
    "build_policy",
    "checkpoint_algo",
    "collect_episode",
    "convergence_episode",
    "evaluate_deterministic",
    "evaluate_policy",
    "load_checkpoint",
    "load_policy",
    "load_switching_checkpoint",
    "make_env",
    "save_checkpoint",
    "save_policy",
    "save_switching_checkpoint",
    "train_enac",
    "train_mnac",
    "train_switching",
]
