"""A plan built on a calibrated twin leads by the calibration's dead time (issue 22), whether
it is planned inline (``serve``/``validate``/``study`` without ``--plan``) or read from a file
made with ``plan --calibration``: a dead time led by is none, so the serve hits as on a twin
without it, the motion started that much earlier."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_study_calibration import calibration_doc

from badminton_twin.cli import main

DELAY_S = 0.005


def _cal(tmp_path: Path, delay_s: float) -> Path:
    p = tmp_path / f"cal-{delay_s * 1e3:g}ms.json"
    p.write_text(json.dumps(calibration_doc(rotor=1.0, delay_s=delay_s)))
    return p


def _serve(capsys, *args: str) -> dict:
    assert main(["serve", "--controller", "plan", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out.splitlines()[-1])


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("lead")
    return {"none": _cal(tmp, 0.0), "delayed": _cal(tmp, DELAY_S), "dir": tmp}


def test_an_inline_plan_leads_by_the_calibrated_dead_time(served, capsys):
    none = _serve(capsys, "--calibration", str(served["none"]))
    late = _serve(capsys, "--calibration", str(served["delayed"]))
    assert late["start_time_s"] == pytest.approx(none["start_time_s"] - DELAY_S, abs=1e-9)
    assert late["hit_time_error_s"] == pytest.approx(none["hit_time_error_s"], abs=1e-6)
    assert abs(late["hit_time_error_s"]) < 1e-3
    assert late["hit_velocity_rad_s"] == pytest.approx(none["hit_velocity_rad_s"], abs=1e-6)


def test_the_inline_plan_and_the_plan_file_agree(served, capsys):
    cal = served["delayed"]
    plan = served["dir"] / "plan.json"
    assert main(["plan", "--calibration", str(cal), "--out", str(plan)]) == 0
    capsys.readouterr()
    assert json.loads(plan.read_text())["lead_s"] == DELAY_S
    inline = _serve(capsys, "--calibration", str(cal))
    from_file = _serve(capsys, "--calibration", str(cal), "--plan", str(plan))
    assert from_file["start_time_s"] == pytest.approx(inline["start_time_s"], abs=1e-9)
    assert from_file["hit_time_error_s"] == pytest.approx(inline["hit_time_error_s"], abs=1e-6)


def test_a_study_plans_on_the_calibrated_twin_with_its_lead(served, capsys, tmp_path):
    cal = served["delayed"]
    study = tmp_path / "s.toml"
    study.write_text(f'name = "s"\nserves = 1\ncontrollers = ["plan"]\ncalibration = "{cal}"\n')
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    with (out / "serves.csv").open() as fh:
        (row,) = list(csv.DictReader(fh))
    inline = _serve(capsys, "--calibration", str(cal))
    assert float(row["drive_delay_s"]) == DELAY_S
    assert abs(float(row["hit_time_error_s"])) < 1e-3
    assert float(row["hit_time_error_s"]) == pytest.approx(inline["hit_time_error_s"], abs=1e-6)


def _serve_err(capsys, *args: str) -> tuple[dict, str]:
    assert main(["serve", "--controller", "plan", "--json", *args]) == 0
    out, err = capsys.readouterr()
    return json.loads(out.splitlines()[-1]), err


def test_a_plan_file_led_for_another_dead_time_warns(served, capsys):
    """A plan made without the calibration, served with it, is late by the dead time (and one
    made with it, served without, early by it): one warning line says so; the matching pair
    serves silently."""
    nominal_plan = served["dir"] / "nominal-plan.json"
    assert main(["plan", "--out", str(nominal_plan)]) == 0
    capsys.readouterr()
    late, err = _serve_err(capsys, "--calibration", str(served["delayed"]), "--plan", str(nominal_plan))
    assert "leads by 0 ms, the twin's calibrated dead time is 5 ms" in err
    assert "5 ms late" in err
    assert late["hit_time_error_s"] == pytest.approx(DELAY_S, abs=1e-3)
    delayed_plan = served["dir"] / "delayed-plan.json"
    assert main(["plan", "--calibration", str(served["delayed"]), "--out", str(delayed_plan)]) == 0
    capsys.readouterr()
    assert "5 ms early" in _serve_err(capsys, "--plan", str(delayed_plan))[1]
    _, err = _serve_err(capsys, "--calibration", str(served["delayed"]), "--plan", str(delayed_plan))
    assert "warning" not in err
