"""Bad measurement logs and calibration files: one line, exit 2, no file written (issue 22)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.measurement_log import log_text
from badminton_twin.twin import ModelVariation

N = 400


def _good_columns() -> dict[str, np.ndarray]:
    t = np.arange(N) * 0.001
    q = -0.4 + 0.05 * np.sin(2 * np.pi * t)
    return {
        "t_s": t,
        "u_V": 0.02 * np.sin(2 * np.pi * 3 * t),
        "q_rad": q,
        "qdot_rad_s": np.gradient(q, 0.001),
    }


def _good_text(**meta) -> str:
    return log_text(_good_columns(), {"sample_time_s": 0.001, "loop": {"kind": "open"}, **meta})


def _edit(text: str, row: int, col: int, value: str) -> str:
    lines = text.splitlines()
    cells = lines[2 + row].split(",")
    cells[col] = value
    lines[2 + row] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _cols(**change) -> str:
    c = _good_columns()
    c.update(change)
    return log_text(c, {"sample_time_s": 0.001, "loop": {"kind": "open"}})


LOGS = {
    "no-metadata": lambda: "t_s,u_V,q_rad\n" + "0,0,0\n" * N,
    "metadata-not-json": lambda: _good_text().replace('{"format"', "{format", 1),
    "other-format": lambda: _good_text().replace("badminton-twin/measurement-log", "other/log", 1),
    "other-version": lambda: _good_text().replace('"version": 1', '"version": 7', 1),
    "excitation-as-log": lambda: _good_text(kind="excitation"),
    "bad-sample-time": lambda: _good_text().replace('"sample_time_s": 0.001', '"sample_time_s": -1', 1),
    "missing-column": lambda: _good_text().replace("t_s,u_V,q_rad,qdot_rad_s", "t_s,u_V,angle,qdot_rad_s", 1),
    "unknown-column": lambda: _good_text().replace("qdot_rad_s", "torque_Nm", 1),
    "not-a-number": lambda: _edit(_good_text(), 10, 2, "abc"),
    "nan": lambda: _edit(_good_text(), 10, 2, "nan"),
    "inf": lambda: _edit(_good_text(), 20, 1, "inf"),
    "too-few-samples": lambda: "\n".join(_good_text().splitlines()[:50]) + "\n",
    # before: numpy's "loadtxt: input contained no data: <_io.StringIO object ...>" as a second line
    "header-only": lambda: "\n".join(_good_text().splitlines()[:2]) + "\n",
    "time-backwards": lambda: _edit(_good_text(), 30, 0, "0.001"),
    "irregular-time": lambda: _edit(_good_text(), 30, 0, "0.0304"),
    "q-in-degrees": lambda: _cols(q_rad=np.degrees(_good_columns()["q_rad"])),
    "u-in-millivolts": lambda: _cols(u_V=1000 * _good_columns()["u_V"]),
    "qdot-in-degrees": lambda: _cols(qdot_rad_s=np.degrees(_good_columns()["qdot_rad_s"])),
    "closed-loop-without-ref": lambda: _good_text().replace(
        '{"kind": "open"}', '{"kind": "pd_position", "kp": 0.01}', 1
    ),
    "empty": lambda: "",
    "sample-time-off-the-grid": lambda: log_text(
        {**_good_columns(), "t_s": np.arange(N) * 0.0015}, {"sample_time_s": 0.0015, "loop": {"kind": "open"}}
    ),
}


@pytest.mark.parametrize("case", sorted(LOGS))
def test_a_bad_log_is_one_line_and_writes_nothing(tmp_path: Path, case, capsys):
    log = tmp_path / "bad.csv"
    log.write_text(LOGS[case]())
    before = log.read_bytes()
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("badminton: error:")
    assert "\n" not in err
    assert "Traceback" not in err
    assert not out.exists()
    assert log.read_bytes() == before


def test_identify_refuses_a_log_shorter_than_two_periods(tmp_path: Path, capsys):
    log = tmp_path / "short.csv"
    log.write_text(_good_text(period_s=10.0))
    out = tmp_path / "m.json"
    assert main(["identify", "--log", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "too short" in err
    assert not out.exists()


def test_a_holdout_log_that_is_also_fitted_is_refused(tmp_path: Path, capsys):
    log = tmp_path / "a.csv"
    log.write_text(_good_text())
    assert main(["calibrate", str(log), "--holdout", str(log), "--out", str(tmp_path / "c.json")]) == 2
    assert not (tmp_path / "c.json").exists()


def edited(doc: dict, change: dict) -> dict:
    """``doc`` with each dotted ``path`` of ``change`` set to its value (None: deleted)."""
    for path, value in change.items():
        node = doc
        *head, last = path.split(".")
        for h in head:
            node = node[h]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return doc


def _calibration(**change) -> dict:
    params = {k: {"value": 1.0, "ci_low": 1.0, "ci_high": 1.0} for k in ModelVariation.KEYS}
    params["drive_delay_s"] = {"value": 0.001, "ci_low": 0.001, "ci_high": 0.001}
    doc = {
        "format": "badminton-twin/calibration",
        "version": 1,
        "twin_fingerprint": "x",
        "parameters": params,
        "covariance": {"keys": ["rotor_inertia_scale"], "log_factors": [[1e-4]]},
    }
    return edited(doc, change)


CALIBRATIONS = {
    "other-format": _calibration(format="badminton-twin/lti-model"),
    "other-version": _calibration(version=2),
    "missing-factor": _calibration(**{"parameters.racket_inertia_scale": None}),
    "unknown-parameter": _calibration(**{"parameters.gravity_scale": {"value": 1.0}}),
    "negative-factor": _calibration(
        **{"parameters.rotor_inertia_scale": {"value": -1.0, "ci_low": -1.0, "ci_high": -1.0}}
    ),
    "interval-without-value": _calibration(
        **{"parameters.rotor_inertia_scale": {"value": 1.0, "ci_low": 1.1, "ci_high": 1.2}}
    ),
    "delay-off-the-grid": _calibration(**{"parameters.drive_delay_s": {"value": 0.0015}}),
    "covariance-not-square": _calibration(**{"covariance.log_factors": [[1e-4, 0.0]]}),
    "covariance-negative": _calibration(**{"covariance.log_factors": [[-1.0]]}),
    "covariance-unknown-key": _calibration(**{"covariance.keys": ["gravity"]}),
}


@pytest.mark.parametrize("case", sorted(CALIBRATIONS))
def test_a_bad_calibration_file_is_one_line_and_writes_nothing(tmp_path: Path, case, capsys):
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(CALIBRATIONS[case]))
    out = tmp_path / "plan.json"
    assert main(["plan", "--calibration", str(cal), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("badminton: error:")
    assert "\n" not in err
    assert "calibration" in err
    assert not out.exists()


def test_a_calibration_file_that_is_not_json_is_refused_by_serve(tmp_path: Path, capsys):
    cal = tmp_path / "cal.json"
    cal.write_text("{not json")
    assert main(["serve", "--calibration", str(cal)]) == 2
    assert "calibration file" in capsys.readouterr().err


def test_holding_a_factor_calibrate_does_not_fit_is_refused(tmp_path: Path, capsys):
    log = tmp_path / "a.csv"
    log.write_text(_good_text())
    out = tmp_path / "c.json"
    assert main(["calibrate", str(log), "--hold", "drive_gain_scale", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--hold drive_gain_scale" in err
    assert "\n" not in err
    assert not out.exists()
