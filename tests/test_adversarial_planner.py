"""The planner's three plausibility checks: a plan leaving the joint range is refused, an
absurd gain warns, and a valid stiff 64-state model plans (no false "C does not observe")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.errors import ControlError
from badminton_twin.control.lti import LtiModel, double_integrator_model
from badminton_twin.control.planner import PlanSpec, plan_time_optimal
from badminton_twin.control.planner_fast import mean_acceleration_per_volt


def _stiff_model(n: int = 64, fastest_rad_s: float = 1e9) -> LtiModel:
    """A rigid axis (235 rad/s^2/V, a friction pole) plus n - 2 fast stable modes feeding its velocity."""
    a = np.zeros((n, n))
    a[0, 1], a[1, 1] = 1.0, -0.5
    b = np.zeros((n, 1))
    b[1, 0] = 235.0
    for i, lam in enumerate(-np.logspace(1, np.log10(fastest_rad_s), n - 2), start=2):
        a[i, i], a[1, i], b[i, 0] = lam, 1e-3 * abs(lam), 1.0
    c = np.zeros((2, n))
    c[0, 0] = c[1, 1] = 1.0
    return LtiModel(a, b, c, np.zeros((2, 1)))


def test_stiff_64_state_model_plans_like_its_rigid_part() -> None:
    stiff = plan_time_optimal(_stiff_model())
    rigid = plan_time_optimal(double_integrator_model(235.0))
    assert stiff.n_steps == pytest.approx(rigid.n_steps, rel=0.05)


def test_plan_leaving_the_joint_range_is_refused() -> None:
    with pytest.raises(ControlError, match="leaves the hit joint range"):
        plan_time_optimal(double_integrator_model(235.0), PlanSpec(start_velocity_rad_s=50.0))


@pytest.mark.parametrize(("gain", "warns"), [(235.0, False), (1e12, True), (1e-3, True)])
def test_implausible_gain_warns_once(gain, warns, tmp_path: Path, capsys) -> None:
    m = tmp_path / "m.json"
    m.write_text(
        json.dumps({"A": [[0, 1], [0, 0]], "B": [[0], [gain]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]})
    )
    main(["plan", "--model", str(m), "--json", "--max-time", "3"])
    err = capsys.readouterr().err
    assert ("plausible" in err) == warns, err
    assert "Traceback" not in err


def test_mean_acceleration_is_the_double_integrators_gain() -> None:
    assert mean_acceleration_per_volt(double_integrator_model(47.0)) == pytest.approx(47.0)
