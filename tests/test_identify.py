"""Identification on the twin: the experiment, the FRF estimate, the fit, the model file."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from badminton_twin.control import (
    ControlError,
    ExcitationConfig,
    IdentifyConfig,
    LtiModel,
    identify_twin,
    load_model_file,
    save_model_file,
)
from badminton_twin.twin import Twin
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD

#: A short experiment (5 s period: 0.2 Hz resolution, 3 periods) keeps the tests fast.
SHORT = IdentifyConfig(excitation=ExcitationConfig(period_s=5.0, periods=3))


@pytest.fixture(scope="module")
def ident():
    return identify_twin(Twin(), SHORT, np.random.default_rng(0))


def _sine_dwell(twin: Twin, f_hz: float, amp_v: float, cfg: ExcitationConfig) -> tuple[float, complex]:
    """Independent check: one sine through the same weak loop, G = Q(f) / U(f) at steady state."""
    dt = twin.timestep_s
    n_cycle = round(1.0 / (f_hz * dt))
    f = 1.0 / (n_cycle * dt)  # an integer number of samples per cycle
    n_settle = round(4.0 / dt)
    n_meas = n_cycle * max(2, round(2.0 * f))
    twin.reset(cfg.centre_angle_rad)
    twin.lock_axes(True)
    m, d = twin.model, twin.data
    a = twin.addresses
    hq, hv, act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
    q = np.empty(n_settle + n_meas)
    u = np.empty_like(q)
    for k in range(q.size):
        qk, vk = d.qpos[hq], d.qvel[hv]
        uk = (
            amp_v * math.sin(2 * math.pi * f * k * dt)
            - cfg.kp_v_rad * (qk - cfg.centre_angle_rad)
            - cfg.kd_v_s_rad * vk
        )
        q[k], u[k] = qk, uk
        d.ctrl[act] = uk
        mujoco.mj_step(m, d)
    e = np.exp(-2j * math.pi * f * np.arange(n_meas) * dt)
    return f, complex(np.sum(q[n_settle:] * e) / np.sum(u[n_settle:] * e))


def test_identified_frf_matches_the_twins_simulated_sine_response(ident):
    twin = Twin()
    for f in (0.7, 2.0, 5.0, 9.2, 10.0, 20.0, 45.0):
        amp = min(0.12, 0.25 * (2 * math.pi * f) ** 2 / 235.0)  # about 0.25 rad of motion at most
        f_true, g_twin = _sine_dwell(twin, f, amp, SHORT.excitation)
        g_model = ident.model.as_fitted().frequency_response([f_true])[0, 0]  # the FRF as fitted
        rel = abs(g_model / g_twin - 1.0)
        near_resonance = 8.5 < f_true < 10.8
        assert rel < (0.10 if near_resonance else 0.03), (f_true, rel)


def test_model_captures_double_integrator_friction_and_resonance(ident):
    poles = ident.model.poles()
    assert np.min(np.abs(poles)) < 1e-9  # the structural integrator
    real = sorted(p.real for p in poles if abs(p.imag) < 1e-9 and abs(p) > 1e-9)
    assert len(real) == 1
    assert -3.0 < real[0] < -0.1
    cplx = [p for p in poles if p.imag > 1e-9]
    assert len(cplx) == 1
    assert 9.5 < abs(cplx[0]) / (2 * math.pi) < 10.5  # the ~10 Hz racket resonance
    # between the friction pole and the flex mode the racket is a rigid double integrator:
    # |G| (2 pi f)^2 = K / J with J of the whole racket (above the mode the head decouples)
    f = 3.0
    g = ident.model.frequency_response([f])[0, 0]
    gain = abs(g) * (2 * math.pi * f) ** 2
    twin = Twin()
    assert gain == pytest.approx(twin.torque_per_volt_nm_v / twin.hit_inertia_kg_m2(), rel=0.05)
    # qdot output is the derivative of the q output
    for f in (1.0, 10.0):
        gq, gv = ident.model.frequency_response([f])[:, 0]
        assert gv == pytest.approx(2j * math.pi * f * gq, rel=1e-9)


def test_fit_error_and_coherence_in_band(ident):
    assert ident.fit.band_hz == (0.5, 50.0)
    assert ident.fit.relative_rms_error < 0.03
    assert ident.fit.max_relative_error < 0.10
    band = (ident.frf.frequency_hz >= 0.5) & (ident.frf.frequency_hz <= 50.0)
    assert ident.frf.frequency_hz[band].min() <= 0.5 + 0.2
    assert ident.frf.frequency_hz[band].max() >= 49.8
    assert np.min(ident.frf.coherence_rq[band]) > 0.99


def test_experiment_respects_drive_and_range(ident):
    d = ident.data
    assert np.max(np.abs(d.u_v)) < Twin().drive_limit_v
    assert d.q_rad.min() > LOWER_BUFFER_RAD[1]
    assert d.q_rad.max() < UPPER_BUFFER_RAD[0]


def test_too_large_excitation_is_refused():
    cfg = IdentifyConfig(excitation=ExcitationConfig(period_s=2.0, periods=2, reference_peak_v=0.25))
    with pytest.raises(ControlError, match="saturates the drive"):
        identify_twin(Twin(), cfg, np.random.default_rng(0))


def test_lower_order_fits_worse():
    cfg = IdentifyConfig(excitation=SHORT.excitation, order=2)
    low = identify_twin(Twin(), cfg, np.random.default_rng(0))
    assert low.model.n_states == 2
    assert low.fit.relative_rms_error > 0.1  # no resonance in a 2-state model


def test_same_seed_same_model_other_seed_same_physics(ident):
    again = identify_twin(Twin(), SHORT, np.random.default_rng(0))
    np.testing.assert_array_equal(again.model.a, ident.model.a)
    other = identify_twin(Twin(), SHORT, np.random.default_rng(1))
    f = np.array([1.0, 5.0, 10.0, 30.0])
    g0 = ident.model.frequency_response(f)[0]
    g1 = other.model.frequency_response(f)[0]
    assert np.max(np.abs(g1 / g0 - 1)) < 0.05


def test_bad_configs_raise_control_error():
    with pytest.raises(ControlError):
        IdentifyConfig(order=1)
    with pytest.raises(ControlError):
        IdentifyConfig(fit_band_hz=(0.1, 50.0))  # below the excited band
    with pytest.raises(ControlError):
        ExcitationConfig(period_s=float("nan"))
    with pytest.raises(ControlError):
        ExcitationConfig(periods=1)


def test_model_file_round_trip(ident, tmp_path):
    path = save_model_file(ident.model, tmp_path / "m.json")
    doc = json.loads(path.read_text())
    assert {"A", "B", "C", "D", "input", "outputs", "fit", "experiment", "frf"} <= set(doc)
    assert doc["input"] == {"name": "u", "unit": "V"}
    back = load_model_file(path)
    np.testing.assert_array_equal(back.a, ident.model.a)
    np.testing.assert_array_equal(back.c, ident.model.c)
    assert back.metadata["fit"]["band_hz"] == [0.5, 50.0]


def test_minimal_hand_written_model_file_loads(tmp_path):
    p = tmp_path / "di.json"
    p.write_text(
        json.dumps({"A": [[0, 1], [0, 0]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]})
    )
    m = load_model_file(p)
    assert isinstance(m, LtiModel)
    assert m.n_states == 2


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "one JSON object"),
        ('{"A": [[0]], "B": [[1]], "C": [[1], [0]]}', "missing top-level key"),
        ('{"A": [[0, 1], [0]], "B": [[0], [1]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}', "matrix A"),
        ('{"A": [[0, 1], [0, NaN]], "B": [[0], [1]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}', "non-finite"),
        ('{"A": [[0, 1], [0, 0]], "B": [[0], ["x"]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}', "matrix B"),
        ('{"A": [[0, 1], [0, 0]], "B": [[0, 1]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}', "B must be 2 x 1"),
        ('{"A": [[0, 1], [0, 0]], "B": [[0], [1]], "C": [[1, 0]], "D": [[0]]}', "C must be 2 x 2"),
        ('{"format": "other", "A": [[0]], "B": [[1]], "C": [[1], [0]], "D": [[0], [0]]}', "format"),
    ],
)
def test_malformed_model_files_give_one_line_errors(tmp_path, text, match):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(ControlError, match=match) as info:
        load_model_file(p)
    assert "\n" not in str(info.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(ControlError, match="not found"):
        load_model_file(tmp_path / "nope.json")
