"""The MPC serve (control/mpc.py, control/kalman.py) against hand-simulated LTI plants."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.errors import ControlError
from badminton_twin.control.friction import position_model_from_tf
from badminton_twin.control.kalman import FilterConfig, KalmanFilter
from badminton_twin.control.lti import FrictionTerms, LtiModel
from badminton_twin.control.mpc import (
    MpcConfig,
    MpcController,
    horizon_steps,
    mpc_for_model,
    mpc_from_json_dict,
    reference_step,
)
from badminton_twin.control.planner import PlanSpec, plan_time_optimal
from badminton_twin.control.planner_fast import energy_box_solve


def flexible_model(coulomb_v: float = 0.004) -> LtiModel:
    """A rigid body with viscous friction and a 10 Hz flex mode (antiresonance at 9 Hz),
    K = 235 rad/s^2/V, with a Coulomb friction block: the twin's structure, written by hand."""
    k, sigma = 235.0, 0.3
    wp, zp, wz, zz = 2 * math.pi * 10.0, 0.04, 2 * math.pi * 9.0, 0.04
    num = k * np.array([1 / wz**2, 2 * zz / wz, 1.0])
    den = np.polymul([1.0, sigma, 0.0], [1 / wp**2, 2 * zp / wp, 1.0])
    m = position_model_from_tf(num, den)
    return LtiModel(m.a, m.b, m.c, m.d, friction=FrictionTerms(coulomb_v=coulomb_v))


def run_on_plant(
    mpc: MpcController, steps: int, x0: np.ndarray, noise: tuple[float, float] = (0.0, 0.0), seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """The MPC in closed loop with the LTI plant x+ = Ad x + Bd (sat(u) - c) (moving forward),
    simulated here by hand; returns (inputs, states)."""
    rng = np.random.default_rng(seed)
    ad, bd, c = mpc.ad, mpc.bd[:, 0], mpc.model.c
    x = x0.copy()
    us, xs = [], [x.copy()]
    mpc.reset()
    for k in range(steps):
        y = c @ x + np.array(noise) * rng.standard_normal(2)
        u = mpc.voltage(k, float(y[0]), float(y[1]))
        us.append(u)
        x = ad @ x + bd * (min(max(u, -mpc.limit_v), mpc.limit_v) - mpc.offset_v)
        xs.append(x.copy())
    return np.array(us), np.array(xs)


@pytest.fixture(scope="module")
def model() -> LtiModel:
    return flexible_model()


@pytest.fixture(scope="module")
def spec() -> PlanSpec:
    return PlanSpec()


@pytest.mark.parametrize("margin", [0.0, 0.03])
def test_mpc_on_an_exact_plant_reproduces_the_open_loop_plan(model, spec, margin) -> None:
    mpc = mpc_for_model(model, spec, MpcConfig(margin=margin))
    n = mpc.n_steps
    assert n == horizon_steps(plan_time_optimal(model, spec).n_steps, margin)
    # the open-loop plan of the same horizon and smoothing cost, by the planner's exact dual
    tm = mpc.terminal
    status, u_open, _ = energy_box_solve(tm.g(n), tm.rhs(n, mpc.y_t), spec.drive_limit_v)
    assert status == "feasible"
    u_mpc, xs = run_on_plant(mpc, n, mpc.x0)
    np.testing.assert_allclose(u_mpc, u_open, atol=1e-6)
    y_end = mpc.c_t @ xs[-1]
    np.testing.assert_allclose(y_end, mpc.y_t, atol=1e-6)  # q, qdot and the head at rest at t_h
    if margin > 0.0:  # at margin 0 the problem is on the boundary of feasibility
        assert mpc.stats["soft_solves"] == 0


def test_infeasible_remaining_horizon_stays_in_the_bound_and_reaches_the_nearest_state(model, spec) -> None:
    full = mpc_for_model(model, spec, MpcConfig(margin=0.0))
    short = MpcController(model, spec, int(0.8 * full.n_steps))  # 20 % too short: infeasible
    u, xs = run_on_plant(short, short.n_steps, short.x0)
    assert np.all(np.abs(u) <= spec.drive_limit_v)
    assert short.stats["soft_solves"] > 0
    # the nearest terminal state (weighted least squares of the miss), solved once by cvxpy
    u_ref, kind = reference_step(short, short.x0, short.n_steps)
    assert kind == "soft"
    x = short.x0.copy()
    for v in u_ref:
        x = short.ad @ x + short.bd[:, 0] * (v - short.offset_v)
    np.testing.assert_allclose(short.c_t @ xs[-1], short.c_t @ x, atol=2e-3)
    # and it is not at the target: the target cannot be reached in time
    assert abs(float(short.model.c[0] @ xs[-1])) > 1e-2


def test_fast_path_and_cvxpy_reference_give_the_same_input(model, spec) -> None:
    mpc = mpc_for_model(model, spec, MpcConfig(margin=0.03))
    _, xs = run_on_plant(mpc, 60, mpc.x0)
    for x, n, want in ((xs[60], mpc.n_steps - 60, "exact"), (xs[60], 30, "soft")):
        mpc.reset()
        u_fast = mpc.solve(x, n)
        u_ref, kind = reference_step(mpc, x, n)
        assert kind == want
        np.testing.assert_allclose(u_fast, u_ref, atol=2e-4)


def test_filter_converges_on_a_simulated_encoder(model, spec) -> None:
    mpc = MpcController(model, spec, 200)
    kf = KalmanFilter(mpc.ad, mpc.bd, model.c, drive_limit_v=0.2, coulomb_v=0.0, config=FilterConfig())
    rng = np.random.default_rng(3)
    x = mpc.x0.copy()
    x[:] += 0.05 * np.abs(x).max() * rng.standard_normal(x.size)  # the true state: unknown to the filter
    kf.reset(mpc.x0)
    rows = mpc.c_t  # q, qdot and the head's modal coordinates
    err0 = np.abs(rows @ (kf.x - x))
    for k in range(300):
        u = 0.1 * math.sin(2 * math.pi * 3 * k * 1e-3)
        y = model.c @ x + np.array([5e-4, 0.05]) * rng.standard_normal(2)
        kf.update(float(y[0]), float(y[1]))
        kf.predict(u)
        x = mpc.ad @ x + mpc.bd[:, 0] * u
    err = np.abs(rows @ (kf.x - x))
    assert err[0] < 2e-3
    assert err[1] < 0.05
    assert np.all(err[2:] < 0.1 * err0[2:] + 1e-4)  # the unmeasured flex mode found


def test_filter_input_is_saturated_and_friction_offset() -> None:
    kf = KalmanFilter(np.eye(2), np.array([[0.0], [1.0]]), np.eye(2), drive_limit_v=0.2, coulomb_v=0.01)
    kf.reset(np.zeros(2))
    assert kf.effective_input(0.005) == 0.0  # friction holds the axis at rest
    assert kf.effective_input(0.5) == pytest.approx(0.19)  # saturated, minus Coulomb
    kf.reset(np.array([0.0, -1.0]))
    assert kf.effective_input(0.1) == pytest.approx(0.11)  # moving backwards: friction pushes forward


def test_mpc_json_round_trip_gives_the_same_inputs(model, spec) -> None:
    mpc = mpc_for_model(model, spec, MpcConfig(margin=0.02, replan_period_s=0.002))
    doc = json.loads(json.dumps(mpc.to_json_dict()))
    again = mpc_from_json_dict(doc)
    u1, _ = run_on_plant(mpc, 50, mpc.x0, noise=(1e-4, 0.01))
    u2, _ = run_on_plant(again, 50, again.x0, noise=(1e-4, 0.01))
    np.testing.assert_allclose(u1, u2, atol=1e-12)
    with pytest.raises(ControlError, match="not a badminton-twin/mpc"):
        mpc_from_json_dict({"format": "x"})


@pytest.mark.parametrize(
    "kw",
    [{"margin": -0.1}, {"margin": 2.0}, {"margin": math.nan}, {"replan_period_s": 0.0}, {"hard_max_iter": 0}],
)
def test_bad_config_is_refused(kw) -> None:
    with pytest.raises(ControlError):
        MpcConfig(**kw)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["serve", "--controller", "mpc", "--margin", "-1"], "margin must be"),
        (["serve", "--controller", "mpc", "--replan-period", "0.0015"], "not a multiple"),
        (["serve", "--controller", "plan", "--margin", "0.1"], "takes no option 'margin'"),
        (["validate", "--controller", "mpc", "--margin", "3"], "margin must be"),
        (["serve", "--controller", "mpc", "--margin", "x"], "invalid float"),
    ],
)
def test_bad_options_are_one_line_errors(argv, needle, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err
    assert len(err.splitlines()) == 1
    assert err.startswith("badminton: error:")


def test_study_file_takes_mpc_options_only_for_mpc(tmp_path: Path) -> None:
    from badminton_twin.study import StudyError, load_study

    good = tmp_path / "s.toml"
    good.write_text(
        'name = "m"\nserves = 2\ncontrollers = [{ kind = "mpc", name = "mpc1", margin = 0.01 }]\n'
    )
    spec = load_study(good)
    assert spec.controllers[0].options == (("margin", 0.01),)
    bad = tmp_path / "b.toml"
    bad.write_text('name = "m"\nserves = 2\ncontrollers = [{ kind = "plan", margin = 0.01 }]\n')
    with pytest.raises(StudyError, match=r"controllers\[0\]\.margin"):
        load_study(bad)
