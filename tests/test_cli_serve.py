"""``badminton serve``: the table, --json, --rrd, and clear errors on bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from badminton_twin.cli import main

REQUIRED_KEYS = {
    "intercepted": bool,
    "motion_time_s": float,
    "hit_velocity_rad_s": float,
    "total_reward": float,
    "peak_abs_u_v": float,
    "contact_time_error_s": float,
}


def _rerun() -> str:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    assert Path(exe).exists(), "the rerun CLI ships with rerun-sdk"
    return exe


def test_serve_json_has_the_documented_keys(capsys):
    assert main(["serve", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key, typ in REQUIRED_KEYS.items():
        assert isinstance(out[key], typ), key
    assert out["intercepted"] is True
    assert 0.95 * 0.21 <= out["motion_time_s"] < 0.21  # the rigid optimum, under the paper's 0.21 s


def test_serve_prints_a_readable_table(capsys):
    assert main(["serve"]) == 0
    out = capsys.readouterr().out
    assert "intercepted" in out
    assert "motion time T [s]" in out
    assert "total reward" in out


def test_same_seed_same_json(capsys):
    main(["serve", "--json", "--seed", "4"])
    a = capsys.readouterr().out
    main(["serve", "--json", "--seed", "4"])
    assert capsys.readouterr().out == a


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controller", "nope"], "unknown controller 'nope'"),
        (["--hit-angle", "1.0"], "--hit-angle: must be <="),
        (["--hit-velocity", "nan"], "must be finite"),
        (["--latency", "-0.1"], "--latency must be in [0, 0.202] s"),
        (["--scene", "/no/such/scene.xml"], "MJCF file not found"),
        (["--seed", "-1"], "--seed: must be an integer >= 0"),
        (["--hit-velocity", "-3"], "--hit-velocity: must be > 0"),
        (["--angle-noise", "-1"], "angle_noise_std_rad must be >= 0"),
        (["--rrd", "/tmp"], "/tmp"),
        (["--controller", "policy"], "needs --policy FILE"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert main(["serve", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("badminton: error:")
    assert message in err
    assert "\n" not in err
    assert "Traceback" not in err


def test_malformed_model_file(tmp_path, capsys):
    bad = tmp_path / "scene.xml"
    bad.write_text("<mujoco><worldbody>")
    assert main(["serve", "--scene", str(bad)]) == 2
    assert "malformed MJCF" in capsys.readouterr().err


def test_console_script_runs_and_fails_cleanly(tmp_path):
    exe = shutil.which("badminton") or str(Path(sys.executable).with_name("badminton"))
    ok = subprocess.run([exe, "serve", "--json"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0
    assert json.loads(ok.stdout)["intercepted"]
    bad = subprocess.run([exe, "serve", "--latency", "x"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr


def test_rrd_recording_verifies_and_holds_the_scene_and_series(tmp_path, capsys):
    rrd = tmp_path / "serve.rrd"
    assert main(["serve", "--rrd", str(rrd)]) == 0
    assert rrd.stat().st_size > 10_000
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    verify = subprocess.run(
        [_rerun(), "rrd", "verify", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    )
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run(
        [_rerun(), "rrd", "print", "-vv", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    )
    assert printed.returncode == 0
    for entity in (
        "/serves/bangbang/world/racket_head/string_bed",
        "/serves/bangbang/world/racket_shaft/shaft",
        "/serves/bangbang/world/shuttle/shuttle_skirt",
        "/serves/bangbang/world/shuttle_path",
        "/serves/bangbang/world/contact",
        "/serves/bangbang/plots/q",
        "/serves/bangbang/plots/qdot",
        "/serves/bangbang/plots/flex",
        "/serves/bangbang/plots/u",
        "/serves/bangbang/plots/reward",
    ):
        assert entity in printed.stdout, entity
    assert "index_name: sim_time" in printed.stdout
    assert "Transform3D:translation" in printed.stdout  # the bodies move over time
