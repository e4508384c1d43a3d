"""Friction identification, the friction-aware plan and the racket head at rest (issue 10)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control import (
    ControlError,
    ExcitationConfig,
    IdentifyConfig,
    LtiModel,
    PlanSpec,
    double_integrator_model,
    identify_twin,
    load_model_file,
    plan_time_optimal,
    save_model_file,
)
from badminton_twin.control.friction import FrictionConfig, identify_friction
from badminton_twin.control.lti import FrictionTerms
from badminton_twin.control.planner import plan_paper, uniform_motion_state
from badminton_twin.twin import Twin
from badminton_twin.twin.model import ModelVariation

SHORT = IdentifyConfig(excitation=ExcitationConfig(period_s=5.0, periods=3))


def _true_friction_v(twin: Twin) -> tuple[float, float]:
    """The MJCF's Coulomb (frictionloss) and viscous (damping) terms in drive volts."""
    dof = twin.model.joint("hit").dofadr[0]
    gear = twin.torque_per_volt_nm_v
    return float(twin.model.dof_frictionloss[dof]) / gear, float(twin.model.dof_damping[dof]) / gear


@pytest.fixture(scope="module")
def ident():
    return identify_twin(Twin(), SHORT, np.random.default_rng(0))


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_friction_experiment_recovers_the_twins_coulomb_and_viscous_terms(scale):
    twin = Twin(variation=ModelVariation(bearing_friction_scale=scale))
    c_true, b_true = _true_friction_v(twin)
    c_nominal, b_nominal = _true_friction_v(Twin())
    assert c_true == pytest.approx(scale * c_nominal)
    assert b_true == pytest.approx(scale * b_nominal)
    est = identify_friction(twin)
    assert est.coulomb_v == pytest.approx(c_true, rel=0.15)
    assert est.viscous_v_s_rad == pytest.approx(b_true, rel=0.15)
    assert 0.0 < est.coulomb_std_v < 0.15 * c_true
    assert 0.0 < est.viscous_std_v_s_rad < 0.15 * b_true
    lo, hi = twin.hit_range_rad
    for s in est.stretches:  # constant-velocity stretches inside the joint range
        assert lo < s.q_range_rad[0]
        assert s.q_range_rad[1] < hi
        assert s.velocity_rad_s == pytest.approx(s.reference_rad_s, rel=0.01)


def test_friction_pole_is_the_viscous_one_and_the_rest_of_the_fit_is_kept(ident):
    twin = Twin()
    model, fitted = ident.model, ident.model.as_fitted()
    f = model.friction
    assert f is not None
    assert f.frf_model is not None
    # the slow real pole is now b / J of the twin's bearing (J rigid, about the hit axis)
    dof = twin.model.joint("hit").dofadr[0]
    sigma_true = float(twin.model.dof_damping[dof]) / twin.hit_inertia_kg_m2()
    real = [p.real for p in model.poles() if abs(p.imag) < 1e-9 and abs(p) > 1e-9]
    assert len(real) == 1
    assert -real[0] == pytest.approx(sigma_true, rel=0.15)
    # holding v takes b v volts: the DC velocity gain is 1 / b
    dc = abs(model.frequency_response([1e-6])[1, 0])
    assert dc == pytest.approx(1.0 / f.viscous_v_s_rad, rel=1e-6)
    # only the friction pole moved: G / G_fit = (s + p_f) / (s + sigma), the rest of the fit kept
    pc = f.details["pole_correction"]
    freq = np.array([0.05, 0.5, 2.0, 9.5, 10.0, 30.0])
    s = 2j * math.pi * freq
    ratio = model.frequency_response(freq)[0] / fitted.frequency_response(freq)[0]
    expected = (s + pc["fitted_pole_rad_s"]) / (s + pc["viscous_pole_rad_s"])
    np.testing.assert_allclose(ratio, expected, rtol=1e-6)
    assert np.max(np.abs(np.abs(ratio[2:]) - 1.0)) < 0.01  # above the corner: the fit's magnitude


def _closed_form_with_offset(k: float, u_max: float, c: float, dq: float, v_t: float) -> float:
    """Accelerate at a1 = K (U - c) (friction opposes), brake at a2 = K (U + c) (friction helps)."""
    a1, a2 = k * (u_max - c), k * (u_max + c)
    v1 = math.sqrt((dq + v_t**2 / (2 * a2)) / (1 / (2 * a1) + 1 / (2 * a2)))
    assert v1 >= v_t
    return v1 / a1 + (v1 - v_t) / a2


@pytest.mark.parametrize("c", [0.0, 0.02, 0.06])
@pytest.mark.parametrize(("q0", "q_t", "v_t"), [(-math.pi / 4, 0.0, 3.0), (-1.0, 0.5, 1.0)])
def test_double_integrator_with_coulomb_offset_matches_the_closed_form(c, q0, q_t, v_t):
    k, ts = 235.0, 0.001
    di = double_integrator_model(k)
    model = LtiModel(di.a, di.b, di.c, di.d, friction=FrictionTerms(coulomb_v=c))
    spec = PlanSpec(start_angle_rad=q0, target_angle_rad=q_t, target_velocity_rad_s=v_t, ts_s=ts)
    plan = plan_time_optimal(model, spec)
    t_closed = _closed_form_with_offset(k, 0.2, c, q_t - q0, v_t)
    assert t_closed - 1e-9 <= plan.motion_time_s <= t_closed + ts + 1e-9
    assert plan.coulomb_v == c
    assert plan.min_velocity_rad_s >= -1e-9
    # without the friction block the same model plans the frictionless time
    free = plan_time_optimal(
        model,
        PlanSpec(start_angle_rad=q0, target_angle_rad=q_t, target_velocity_rad_s=v_t, ts_s=ts, coulomb=False),
    )
    assert free.motion_time_s <= plan.motion_time_s


def test_a_plan_that_would_reverse_under_coulomb_is_refused():
    di = double_integrator_model(235.0)
    model = LtiModel(di.a, di.b, di.c, di.d, friction=FrictionTerms(coulomb_v=0.01))
    spec = PlanSpec(start_angle_rad=0.2, target_angle_rad=-0.5, target_velocity_rad_s=1.0, ts_s=0.001)
    with pytest.raises(ControlError, match="reverse"):
        plan_time_optimal(model, spec)


def _after_t(model: LtiModel, x_t: np.ndarray, u_eff: float, t_s: np.ndarray) -> np.ndarray:
    """qdot of the continuous model from x_t under a constant effective input (exact)."""
    from scipy.linalg import expm

    n = model.n_states
    out = []
    for t in t_s:
        m = np.zeros((n + 1, n + 1))
        m[:n, :n], m[:n, n:] = model.a * t, model.b * t
        e = expm(m)
        out.append(model.c[1] @ (e[:n, :n] @ x_t + e[:n, n] * u_eff))
    return np.array(out)


def test_head_condition_leaves_no_oscillation_at_the_hit(ident):
    model = ident.model
    head = plan_time_optimal(model, PlanSpec())
    free = plan_time_optimal(model, PlanSpec(head_at_rest=False))
    assert head.n_steps >= free.n_steps
    assert head.head_modal_error < 1e-9
    # modal coordinates (eigenvectors of A, independently) of the oscillatory mode, relative
    # to uniform motion at the target, vanish at T
    x_ss, u_ss = uniform_motion_state(model, np.array([0.0, 3.0]))
    lam, vec = np.linalg.eig(model.a)
    osc = np.abs(lam.imag) > 1e-6
    z = np.linalg.solve(vec, head.states[-1] - x_ss)
    z_free = np.linalg.solve(vec, free.states[-1] - x_ss)
    scale = np.abs(np.linalg.solve(vec, x_ss)).max() + np.abs(z_free).max()
    assert np.max(np.abs(z[osc])) < 1e-8 * scale
    assert np.max(np.abs(z_free[osc])) > 1e-3 * scale
    # behaviour: held by the uniform-motion input after T, qdot stays at 3 rad/s (no ringing)
    t = np.linspace(0.0, 0.2, 41)
    assert np.max(np.abs(_after_t(model, head.states[-1], u_ss, t) - 3.0)) < 1e-6
    assert np.max(np.abs(_after_t(model, free.states[-1], u_ss, t) - 3.0)) > 0.05


def test_paper_plan_is_problem_3_on_the_fitted_model(ident, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BADMINTON_TWIN_CACHE_DIR", str(tmp_path / "cache"))
    path = save_model_file(ident.model, tmp_path / "m.json")
    out = tmp_path / "plan.json"
    assert main(["plan", "--model", str(path), "--paper", "--json", "--out", str(out)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["paper"]
    assert s["terminal_rows"] == 2
    assert s["coulomb_v"] == 0.0
    # the readable cvxpy problem (states as variables) on the model as fitted, (q, qdot) only
    ref = plan_time_optimal(
        ident.model.as_fitted(),
        PlanSpec(coulomb=False, head_at_rest=False),
        method="reference",
        final_solve="cvxpy",
    )
    assert s["n_steps"] == ref.n_steps
    assert s["switches"] == 1
    u = np.array(json.loads(out.read_text())["voltages_v"])
    np.testing.assert_allclose(u, ref.voltages_v, atol=1e-4)
    assert plan_paper(ident.model).n_steps == ref.n_steps


def test_model_file_friction_block_round_trip_and_optional(ident, tmp_path):
    path = save_model_file(ident.model, tmp_path / "m.json")
    doc = json.loads(path.read_text())
    assert {"coulomb_v", "viscous_v_s_rad", "coulomb_std_v", "viscous_std_v_s_rad", "frf_model"} <= set(
        doc["friction"]
    )
    back = load_model_file(path)
    for name in ("coulomb_v", "viscous_v_s_rad", "coulomb_std_v", "viscous_std_v_s_rad"):
        assert getattr(back.friction, name) == getattr(ident.model.friction, name)
    np.testing.assert_array_equal(back.a, ident.model.a)
    np.testing.assert_array_equal(back.as_fitted().a, ident.model.as_fitted().a)
    del doc["friction"]
    (tmp_path / "plain.json").write_text(json.dumps(doc))
    plain = load_model_file(tmp_path / "plain.json")
    assert plain.friction is None
    assert plan_time_optimal(plain, PlanSpec(ts_s=0.01)).coulomb_v == 0.0


@pytest.mark.parametrize(
    ("friction", "match"),
    [
        ("3", "must be an object"),
        ({}, "coulomb_v"),
        ({"coulomb_v": "x"}, "must be a number"),
        ({"coulomb_v": -0.001}, ">= 0"),
        ({"coulomb_v": 0.001, "viscous_v_s_rad": -1}, "viscous_v_s_rad"),
        ({"coulomb_v": 0.001, "frf_model": {"A": [[0]]}}, "frf_model"),
    ],
)
def test_malformed_friction_block_is_a_one_line_error_exit_2(tmp_path, capsys, friction, match):
    doc = {
        "A": [[0, 1], [0, 0]],
        "B": [[0], [235]],
        "C": [[1, 0], [0, 1]],
        "D": [[0], [0]],
        "friction": friction,
    }
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    assert main(["plan", "--model", str(p), "--ts", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert match in err


@pytest.mark.parametrize(("flag", "value"), [("--friction", "maybe"), ("--head", "wobbly")])
def test_bad_plan_options_exit_2(tmp_path, capsys, flag, value):
    p = tmp_path / "di.json"
    p.write_text(
        json.dumps({"A": [[0, 1], [0, 0]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]})
    )
    assert main(["plan", "--model", str(p), flag, value]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert flag in err


def test_bad_friction_config_is_refused():
    with pytest.raises(ControlError):
        FrictionConfig(speeds_rad_s=(1.0,))
    with pytest.raises(ControlError):
        FrictionConfig(speeds_rad_s=(1.0, -2.0))
    with pytest.raises(ControlError, match="constant velocity"):
        identify_friction(Twin(), FrictionConfig(speeds_rad_s=(1.0, 12.0)))
