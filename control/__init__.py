"""Model-based time-optimal control (Section III): identification on the twin and the planner."""

from badminton_twin.control.errors import ControlError
from badminton_twin.control.identify import (
    ExcitationConfig,
    ExcitationData,
    FitReport,
    FrfEstimate,
    IdentificationResult,
    IdentifyConfig,
    estimate_frf,
    fit_model,
    identify_twin,
    run_excitation,
)
from badminton_twin.control.lti import (
    LtiModel,
    double_integrator_model,
    load_model_file,
    model_from_json_dict,
    save_model_file,
)
from badminton_twin.control.planner import (
    METHODS,
    SMOOTHINGS,
    BisectionStep,
    PlanResult,
    PlanSpec,
    TerminalMap,
    discretize_zoh,
    initial_state,
    minimal_horizon,
    plan_time_optimal,
)

__all__ = [
    "METHODS",
    "SMOOTHINGS",
    "BisectionStep",
    "ControlError",
    "ExcitationConfig",
    "ExcitationData",
    "FitReport",
    "FrfEstimate",
    "IdentificationResult",
    "IdentifyConfig",
    "LtiModel",
    "PlanResult",
    "PlanSpec",
    "TerminalMap",
    "discretize_zoh",
    "double_integrator_model",
    "estimate_frf",
    "fit_model",
    "identify_twin",
    "initial_state",
    "load_model_file",
    "minimal_horizon",
    "model_from_json_dict",
    "plan_time_optimal",
    "run_excitation",
    "save_model_file",
]
