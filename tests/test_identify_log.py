"""identify --log: the paper's identification on a measured log gives the twin's model (issue 22)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.identify import ExcitationConfig, IdentifyConfig, identify_twin
from badminton_twin.control.lti import load_model_file
from badminton_twin.twin import ModelVariation, Twin

VARIATION = ["racket_inertia_scale=0.9", "rotor_inertia_scale=1.1", "flex_stiffness_scale=1.1"]
TRUTH = ModelVariation(racket_inertia_scale=0.9, rotor_inertia_scale=1.1, flex_stiffness_scale=1.1)
EXC = ["--period", "5", "--periods", "3"]


def _velocity_gain_and_resonance(model) -> tuple[float, float]:
    g = model.frequency_response(np.array([1.0]))[0][0]
    poles = np.linalg.eigvals(model.a)
    return abs(2j * np.pi * g), max(abs(p) for p in poles if abs(p.imag) > 1.0) / (2 * np.pi)


@pytest.fixture(scope="module")
def reference():
    """identify on the varied twin itself (no log)."""
    cfg = IdentifyConfig(excitation=ExcitationConfig(period_s=5.0, periods=3), friction=None)
    return _velocity_gain_and_resonance(
        identify_twin(Twin(variation=TRUTH), cfg, np.random.default_rng(0)).model
    )


@pytest.mark.parametrize(
    ("noise", "tol"), [([], 0.01), (["--counts-per-rev", "4096", "--velocity-noise", "0.02"], 0.02)]
)
def test_identify_log_gives_the_varied_twins_model(tmp_path: Path, reference, noise, tol, capsys):
    log = tmp_path / "frf.csv"
    var = [a for v in VARIATION for a in ("--variation", v)]
    assert (
        main(["excite", "--experiment", "frf", *EXC, "--run-on-twin", "--log", str(log), *var, *noise]) == 0
    )
    out = tmp_path / "m.json"
    capsys.readouterr()
    # the log's own period (its metadata); --periods and the design options are refused with --log
    assert main(["identify", "--log", str(log), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    gain, res = _velocity_gain_and_resonance(load_model_file(out))
    assert gain == pytest.approx(reference[0], rel=tol)
    assert res == pytest.approx(reference[1], rel=tol)
    if noise:
        assert summary["min_coherence_in_band"] < 0.99
    else:
        assert summary["min_coherence_in_band"] > 0.999


def test_identify_with_a_friction_log_gives_the_friction_block(tmp_path: Path, capsys):
    frf, fric = tmp_path / "frf.csv", tmp_path / "fric.csv"
    var = ["--variation", "coulomb_friction_scale=1.5", "--variation", "viscous_friction_scale=0.8"]
    assert main(["excite", "--experiment", "frf", *EXC, "--run-on-twin", "--log", str(frf), *var]) == 0
    assert main(["excite", "--experiment", "friction", "--run-on-twin", "--log", str(fric), *var]) == 0
    out = tmp_path / "m.json"
    assert main(["identify", "--log", str(frf), "--friction-log", str(fric), "--out", str(out)]) == 0
    fr = load_model_file(out).friction
    m = Twin().model
    gear = m.actuator_gear[m.actuator("hit_motor").id, 0]
    hit = m.joint("hit").dofadr[0]
    # the holding voltage of the twin's bearing: frictionloss / gear and damping / gear (volts)
    assert fr.coulomb_v == pytest.approx(1.5 * m.dof_frictionloss[hit] / gear, rel=0.05)
    assert fr.viscous_v_s_rad == pytest.approx(0.8 * m.dof_damping[hit] / gear, rel=0.05)


def test_identify_log_needs_out(tmp_path: Path, capsys):
    assert main(["identify", "--log", str(tmp_path / "x.csv")]) == 2
    assert "--out" in capsys.readouterr().err
