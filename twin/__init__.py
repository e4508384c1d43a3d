"""badminton-twin: the MuJoCo digital twin of the badminton robot's serve."""

from badminton_twin.twin.controllers import (
    BangBangSolution,
    Controller,
    OpenLoopProfile,
    StateFeedback,
    bang_bang_controller,
    bang_bang_double_integrator,
    nominal_bang_bang,
)
from badminton_twin.twin.drop import measure_drop_time
from badminton_twin.twin.env import ENV_ID, MIN_TIME_ENV_ID, HitEnvConfig, HitMotionEnv
from badminton_twin.twin.env_make import make_env, register
from badminton_twin.twin.errors import TwinError, TwinWarning
from badminton_twin.twin.model import Twin, TwinAddresses
from badminton_twin.twin.rewards import MinTimeReward, ServeTask, in_buffer
from badminton_twin.twin.scene import load_model
from badminton_twin.twin.score import ServeResult, ServeScore, ServeTrace
from badminton_twin.twin.sensors import Encoder, EncoderConfig
from badminton_twin.twin.serve import ServeConfig, ServeRunner
from badminton_twin.twin.step.backend import STEP_ENV
from badminton_twin.twin.step.plugin import plugin_slot
from badminton_twin.twin.step.serve_loops import backends_of
from badminton_twin.twin.variation import ModelVariation, VariationApplier

register()
# Register the compiled aerodynamics now, as mujoco registers its own plugins when imported:
# a model carrying it (an unpickled one, say, in a worker process) can then be rebuilt.
plugin_slot()

__all__ = [
    "ENV_ID",
    "MIN_TIME_ENV_ID",
    "STEP_ENV",
    "BangBangSolution",
    "Controller",
    "Encoder",
    "EncoderConfig",
    "HitEnvConfig",
    "HitMotionEnv",
    "MinTimeReward",
    "ModelVariation",
    "OpenLoopProfile",
    "ServeConfig",
    "ServeResult",
    "ServeRunner",
    "ServeScore",
    "ServeTask",
    "ServeTrace",
    "StateFeedback",
    "Twin",
    "TwinAddresses",
    "TwinError",
    "TwinWarning",
    "VariationApplier",
    "backends_of",
    "bang_bang_controller",
    "bang_bang_double_integrator",
    "in_buffer",
    "load_model",
    "make_env",
    "measure_drop_time",
    "nominal_bang_bang",
]
