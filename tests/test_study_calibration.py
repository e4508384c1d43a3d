"""``calibration = "FILE"`` in a study and ``compare --calibration``: the calibrated twin, checked
before use, recorded by every output (issue 22)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from badminton_twin.cli import main
from badminton_twin.twin import ModelVariation


def calibration_doc(rotor: float = 1.05, delay_s: float = 0.002, fingerprint: str | None = None) -> dict:
    params = {k: {"value": 1.0, "ci_low": 1.0, "ci_high": 1.0} for k in ModelVariation.KEYS}
    params["rotor_inertia_scale"] = {"value": rotor, "ci_low": rotor * 0.98, "ci_high": rotor * 1.02}
    params["drive_delay_s"] = {"value": delay_s, "ci_low": delay_s, "ci_high": delay_s}
    return {
        "format": "badminton-twin/calibration",
        "version": 1,
        "twin_fingerprint": fingerprint,
        "parameters": params,
        "covariance": {"keys": ["rotor_inertia_scale"], "log_factors": [[1e-4]]},
    }


def _study(tmp_path: Path, extra: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(f'name = "s"\nserves = 2\ncontrollers = ["bangbang"]\n{extra}')
    return p


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "serves.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_a_study_runs_on_the_calibrated_twin_and_records_it(tmp_path, capsys):
    (tmp_path / "cal").mkdir()
    cal = tmp_path / "cal" / "c.json"
    cal.write_text(json.dumps(calibration_doc()))
    study = _study(tmp_path, 'calibration = "cal/c.json"\n')  # relative to the study file
    out = tmp_path / "so"
    assert main(["study", str(study), "--out", str(out), "--workers", "1", "--no-progress", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["calibration"]["file"] == str(cal.resolve())
    assert summary["calibration"]["factors"]["rotor_inertia_scale"] == 1.05
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["calibration"] == summary["calibration"]
    rows = _rows(out)
    assert [float(r["drive_delay_s"]) for r in rows] == [0.002, 0.002]  # the dead time under each serve
    # the same serve as `serve --calibration` (the same physics: a study's and serve's serves agree
    # to about 1e-8 rad/s on the base twin too), not the base twin's
    assert main(["serve", "--calibration", str(cal), "--json"]) == 0
    served = json.loads(capsys.readouterr().out)
    assert float(rows[0]["hit_velocity_rad_s"]) == pytest.approx(served["hit_velocity_rad_s"], abs=1e-6)
    assert main(["serve", "--json"]) == 0
    base = json.loads(capsys.readouterr().out)
    assert abs(base["hit_velocity_rad_s"] - served["hit_velocity_rad_s"]) > 1e-3


def test_a_calibration_made_on_other_physics_warns_once_and_runs(tmp_path, capsys):
    cal = tmp_path / "c.json"
    cal.write_text(json.dumps(calibration_doc(fingerprint="0123456789abcdef")))
    study = _study(tmp_path, 'calibration = "c.json"\n')
    assert main(["study", str(study), "--out", str(tmp_path / "so"), "--workers", "1", "--no-progress"]) == 0
    warned = [ln for ln in capsys.readouterr().err.splitlines() if "other physics" in ln]
    assert len(warned) == 1
    assert warned[0].startswith(f"badminton: warning: {cal}")


def test_changing_the_calibration_is_another_study_for_resume(tmp_path, capsys):
    cal = tmp_path / "c.json"
    cal.write_text(json.dumps(calibration_doc()))
    study = _study(tmp_path, 'calibration = "c.json"\n')
    out = tmp_path / "so"
    argv = ["study", str(study), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    cal.write_text(json.dumps(calibration_doc(rotor=1.1)))
    assert main([*argv, "--resume"]) == 2
    assert "different study file" in capsys.readouterr().err


def test_study_calibration_flag_is_the_study_key(tmp_path, capsys):
    """``study --calibration FILE`` runs the serves the key ``calibration = "FILE"`` runs, records
    the same calibration, and is the same study for ``--resume`` (its content digested)."""
    cal = tmp_path / "c.json"
    cal.write_text(json.dumps(calibration_doc(rotor=1.08, delay_s=0.001)))
    common = ["--workers", "1", "--no-progress", "--json"]
    keyed = _study(tmp_path, 'calibration = "c.json"\n')
    assert main(["study", str(keyed), "--out", str(tmp_path / "a"), *common]) == 0
    by_key = json.loads(capsys.readouterr().out)
    plain = tmp_path / "plain"
    plain.mkdir()
    flagged = _study(plain, "")
    argv = ["study", str(flagged), "--calibration", str(cal), "--out", str(tmp_path / "b"), *common]
    assert main(argv) == 0
    by_flag = json.loads(capsys.readouterr().out)
    assert by_flag["calibration"] == by_key["calibration"]
    rows_a, rows_b = _rows(tmp_path / "a"), _rows(tmp_path / "b")
    assert [r["hit_velocity_rad_s"] for r in rows_a] == [r["hit_velocity_rad_s"] for r in rows_b]
    assert [float(r["drive_delay_s"]) for r in rows_b] == [0.001, 0.001]
    assert main([*argv, "--resume"]) == 0  # the same calibration: nothing left to do
    capsys.readouterr()
    no_flag = ["study", str(flagged), "--out", str(tmp_path / "b"), "--workers", "1", "--no-progress"]
    assert main([*no_flag, "--resume"]) == 2  # without it, another study
    assert "different study file" in capsys.readouterr().err


def test_study_calibration_flag_refuses_a_missing_file_and_a_second_calibration(tmp_path, capsys):
    cal = tmp_path / "c.json"
    cal.write_text(json.dumps(calibration_doc()))
    other = tmp_path / "d.json"
    other.write_text(json.dumps(calibration_doc(rotor=1.1)))
    out = tmp_path / "out"
    study = _study(tmp_path, "")
    assert main(["study", str(study), "--calibration", str(tmp_path / "nope.json"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"badminton: error: --calibration: file not found: {tmp_path / 'nope.json'}"]
    assert main(["study", str(study), "--calibration", str(tmp_path), "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"badminton: error: --calibration: {tmp_path} is a folder, not a calibration file"
    ]
    for key in (".", ""):  # before: "file not found: <the study's folder>"
        folder = _study(tmp_path, f'calibration = "{key}"\n')
        assert main(["study", str(folder), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [
            f"badminton: error: calibration: {key!r} names the folder {tmp_path}, not a calibration file"
        ]
    keyed = _study(tmp_path, 'calibration = "c.json"\n')
    assert main(["study", str(keyed), "--calibration", str(other), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "names its own calibration (c.json)" in err[0]
    assert not out.exists()


def _bad_calibrations() -> dict[str, dict]:
    from test_adversarial_logs import CALIBRATIONS  # the bad contents serve, plan and validate refuse

    return CALIBRATIONS


@pytest.mark.parametrize("case", sorted(_bad_calibrations()))
@pytest.mark.parametrize("command", ["study", "study --calibration", "compare"])
def test_a_bad_calibration_is_refused_before_any_work(command, case, tmp_path, capsys):
    cal = tmp_path / "c.json"
    cal.write_text(json.dumps(_bad_calibrations()[case]))
    out = tmp_path / "out"
    if command.startswith("study"):
        flag = command == "study --calibration"  # the file's key, or the flag
        study = _study(tmp_path, "" if flag else 'calibration = "c.json"\n')
        given = ["--calibration", str(cal)] if flag else []
        argv = ["study", str(study), *given, "--out", str(out), "--no-progress"]
    else:
        argv = ["compare", "--quick", "--calibration", str(cal), "--out", str(out)]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    assert err[0].startswith("badminton: error: calibration")
    assert str(cal) in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
