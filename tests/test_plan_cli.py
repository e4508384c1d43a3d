"""``badminton identify``, ``badminton plan`` and ``serve --controller plan`` end to end."""

from __future__ import annotations

import json

import pytest

from badminton_twin.cli import main

SHORT = ["--period", "5", "--periods", "3"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BADMINTON_TWIN_CACHE_DIR", str(tmp_path / "cache"))


def _json(capsys) -> dict:
    out = capsys.readouterr().out
    return json.loads(out)


@pytest.fixture
def model_file(tmp_path, capsys):
    path = tmp_path / "model.json"
    assert main(["identify", "--out", str(path), "--png", str(tmp_path / "frf.png"), "--json", *SHORT]) == 0
    summary = _json(capsys)
    assert summary["model_file"] == str(path)
    assert summary["relative_rms_error"] < 0.03
    assert summary["band_hz"] == [0.5, 50.0]
    assert (tmp_path / "frf.png").stat().st_size > 10_000
    return path


def test_identify_plan_serve_pipeline(model_file, tmp_path, capsys):
    plan = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    argv = [
        "plan",
        "--model",
        str(model_file),
        "--ts",
        "0.01",
        "--json",
        "--out",
        str(plan),
        "--png",
        str(png),
    ]
    assert main(argv) == 0
    s = _json(capsys)
    for key in ("motion_time_s", "n_steps", "ts_s", "switches", "bisection"):
        assert key in s
    assert s["ts_s"] == 0.01
    assert s["switches"] == 1
    assert s["motion_time_s"] == pytest.approx(s["n_steps"] * 0.01)
    assert 0.2 <= s["motion_time_s"] <= 0.24
    assert png.stat().st_size > 10_000
    assert main(["serve", "--controller", "plan", "--plan", str(plan), "--json"]) == 0
    score = _json(capsys)
    assert score["controller"] == "plan"
    assert score["intercepted"]
    assert score["motion_time_s"] == pytest.approx(s["motion_time_s"])


def test_csv_profile_round_trip(model_file, tmp_path, capsys):
    plan = tmp_path / "plan.csv"
    assert main(["plan", "--model", str(model_file), "--ts", "0.01", "--out", str(plan)]) == 0
    capsys.readouterr()
    assert plan.read_text().splitlines()[0] == "k,t_s,u_v"
    assert main(["serve", "--controller", "plan", "--plan", str(plan), "--json"]) == 0
    assert _json(capsys)["intercepted"]


def test_plan_on_the_fly_identifies_once_and_caches(tmp_path, capsys):
    assert main(["plan", "--ts", "0.01", "--json"]) == 0
    first = _json(capsys)
    cached = list((tmp_path / "cache").glob("twin-model-*.json"))
    assert len(cached) == 1
    assert first["model"] == str(cached[0])
    stamp = cached[0].stat().st_mtime_ns
    assert main(["serve", "--controller", "plan", "--json"]) == 0  # plans at 1 ms on the cached model
    score = _json(capsys)
    assert score["intercepted"]
    assert 0.205 <= score["motion_time_s"] <= 0.225
    assert cached[0].stat().st_mtime_ns == stamp


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("badminton: error:")
    assert "\n" not in err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--bound", "0.0005"], "infeasible within N_max"),
        (["--hit-angle", "1.2"], "outside the hit joint range"),
        (["--ts", "nan"], "finite"),
        (["--hit-velocity", "inf"], "finite"),
        (["--method", "guess"], "--method"),
        (["--out", "plan.txt"], "expected a .json or .csv file"),
        (["--png", "figure.jpg"], "expected a .png file"),
    ],
)
def test_plan_bad_input_exits_2_with_one_line(model_file, capsys, extra, match):
    capsys.readouterr()
    assert main(["plan", "--model", str(model_file), "--ts", "0.01", *extra]) == 2
    assert match in _error(capsys)


def test_plan_malformed_model_file(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"A": [[0, 1]], "B": [[0], [1]]}')
    assert main(["plan", "--model", str(bad)]) == 2
    assert "missing top-level key" in _error(capsys)
    assert main(["plan", "--model", str(tmp_path / "missing.json")]) == 2
    assert "not found" in _error(capsys)


def test_serve_refuses_malformed_or_mismatched_plan(model_file, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("k,t_s,u_v\n0,0.0,0.2\n1,0.01,x\n")
    assert main(["serve", "--controller", "plan", "--plan", str(bad)]) == 2
    assert "malformed plan file" in _error(capsys)
    plan = tmp_path / "plan.json"
    assert (
        main(["plan", "--model", str(model_file), "--ts", "0.01", "--hit-velocity", "2", "--out", str(plan)])
        == 0
    )
    capsys.readouterr()
    assert main(["serve", "--controller", "plan", "--plan", str(plan)]) == 2
    assert "was made for target" in _error(capsys)


def test_identify_bad_order(capsys):
    assert main(["identify", "--order", "1", *SHORT]) == 2
    assert "model order" in _error(capsys)
