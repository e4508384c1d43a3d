"""``badminton train``: kill + resume equals an uninterrupted run; outputs, errors; policies in serves."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_mnac import DoubleIntegratorHit  # tests/ is on sys.path (pytest's prepend import mode)
from threadpoolctl import threadpool_limits

from badminton_twin.cli import main
from badminton_twin.learn import (
    GaussianPolicy,
    MNACConfig,
    NormalizedRBF,
    load_checkpoint,
    load_policy,
    save_checkpoint,
    save_policy,
    train_mnac,
)

CLI = [sys.executable, "-m", "badminton_twin.cli"]


class Interrupt(Exception):
    pass


def test_exception_mid_run_then_resume_equals_uninterrupted(tmp_path: Path) -> None:
    cfg = MNACConfig(policy_centres=(5, 7), value_centres=(5, 7))
    with threadpool_limits(limits=1, user_api="blas"):
        full = train_mnac(DoubleIntegratorHit(), cfg, 30, seed=7).state
        ckpt = tmp_path / "c.npz"

        def crash(st, row):
            if st.episode % 5 == 0:
                save_checkpoint(
                    ckpt,
                    st,
                    config=cfg.to_dict(),
                    features={"low": [0, 0], "high": [1, 1], "n_centres": [5, 7]},
                )
            if st.episode == 13:
                raise Interrupt

        with pytest.raises(Interrupt):
            train_mnac(DoubleIntegratorHit(), cfg, 30, seed=7, callback=crash)
        state, _ = load_checkpoint(ckpt)
        assert state.episode == 10
        resumed = train_mnac(DoubleIntegratorHit(), cfg, 30, seed=12345, state=state).state  # seed ignored
    np.testing.assert_array_equal(resumed.theta, full.theta)
    np.testing.assert_array_equal(resumed.A, full.A)
    for k in full.history:
        np.testing.assert_array_equal(resumed.history[k], full.history[k])


def _run_until_checkpoint(out: Path, episodes: int, min_episode: int, sig: int) -> int:
    """Start a training subprocess, send ``sig`` once a checkpoint has >= min_episode episodes."""
    proc = subprocess.Popen(
        [
            *CLI,
            "train",
            "--episodes",
            str(episodes),
            "--seed",
            "3",
            "--checkpoint-every",
            "5",
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    ckpt = out / "checkpoint.npz"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if ckpt.exists() and load_checkpoint(ckpt)[0].episode >= min_episode:
                proc.send_signal(sig)
                break
            if proc.poll() is not None:
                pytest.fail(f"training ended before it was interrupted: {proc.stderr.read()}")
            time.sleep(0.005)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()  # and close its pipe
    return proc.returncode


def test_killed_training_resumes_to_the_uninterrupted_result(tmp_path: Path, capsys) -> None:
    episodes = 300
    done = subprocess.run(
        [
            *CLI,
            "train",
            "--episodes",
            str(episodes),
            "--seed",
            "3",
            "--out",
            str(tmp_path / "full"),
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    full = json.loads(done.stdout)
    reference = load_policy(tmp_path / "full" / "policy.json").policy.theta

    # SIGKILL: nothing runs at exit; the last periodic checkpoint (atomic) is what is left.
    rc = _run_until_checkpoint(tmp_path / "killed", episodes, 10, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert not (tmp_path / "killed" / "policy.json").exists()
    left = load_checkpoint(tmp_path / "killed" / "checkpoint.npz")[0].episode
    assert 10 <= left < episodes
    assert left % 5 == 0
    assert not [p for p in (tmp_path / "killed").iterdir() if p.suffix == ".tmp"]
    # SIGTERM: handled like Ctrl-C, the last complete episode is saved.
    rc = _run_until_checkpoint(tmp_path / "termed", episodes, 10, signal.SIGTERM)
    assert rc == 130
    assert load_checkpoint(tmp_path / "termed" / "checkpoint.npz")[0].episode >= 10

    for name in ("killed", "termed"):
        done = subprocess.run(
            [*CLI, "train", "--episodes", str(episodes), "--resume", "--out", str(tmp_path / name), "--json"],
            capture_output=True,
            text=True,
            check=True,
        )
        resumed = json.loads(done.stdout)
        np.testing.assert_array_equal(load_policy(tmp_path / name / "policy.json").policy.theta, reference)
        assert resumed["final_total_reward"] == full["final_total_reward"]
        assert resumed["episodes"] == episodes
        assert resumed["seed"] == 3


def test_json_summary_outputs_and_learning_curve_files(tmp_path: Path, capsys) -> None:
    rrd = tmp_path / "learn.rrd"
    rc = main(["train", "--episodes", "30", "--out", str(tmp_path / "run"), "--rrd", str(rrd), "--json"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("episodes", "converged_episode", "final_total_reward", "motion_time_s", "wall_s"):
        assert key in s
    assert s["episodes"] == 30
    assert math.isfinite(s["final_total_reward"])
    assert s["wall_s"] > 0
    assert s["converged_episode"] is None or 10 <= s["converged_episode"] <= 30
    for name in ("policy.json", "checkpoint.npz", "learning_curve.png", "hit_motion.png", "summary.json"):
        assert (tmp_path / "run" / name).stat().st_size > 0
    assert (tmp_path / "run" / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    verify = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
    )
    assert verify.returncode == 0, verify.stderr
    data = rrd.read_bytes()
    assert b"learning/total_reward" in data
    assert b"learning/motion_time_s" in data


def test_resume_continues_and_refuses_a_changed_configuration(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "run")
    assert main(["train", "--episodes", "12", "--out", out, "--algo", "enac", "--json"]) == 0
    assert main(["train", "--episodes", "20", "--out", out, "--algo", "enac", "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["episodes"] == 20
    assert (
        main(["train", "--episodes", "25", "--out", out, "--algo", "enac", "--resume", "--alpha", "0.1"]) == 2
    )
    assert "alpha" in capsys.readouterr().err
    assert main(["train", "--episodes", "25", "--out", out, "--resume"]) == 2  # an enac checkpoint
    assert "enac" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "no_such_module_xyz:Foo-v0"], "cannot import"),
        (["--env", "CartPole-v1"], "action space"),
        (["--policy-centres", "1x3"], "--policy-centres"),
        (["--gamma", "1.5"], "gamma"),
        (["--gamma", "nan"], "--gamma"),
        (["--algo", "enac", "--lambda", "0.5"], "--lambda"),
        (["--episodes", "0"], "--episodes"),
        (["--resume"], "not found"),
        (["--algo", "switching", "--worst-stratum", "maybe"], "--worst-stratum"),
        (["--algo", "switching", "--action-gain-spread", "1.5"], "action_gain_spread"),
        (["--algo", "switching", "--draw-scope", "sometimes"], "draw_scope"),
        (["--velocity-noise", "0.1"], "--velocity-noise"),
    ],
)
def test_bad_input_gives_one_line_and_status_2(tmp_path: Path, capsys, argv, message) -> None:
    rc = main(["train", "--out", str(tmp_path / "x"), "--episodes", "3", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("badminton: error:")
    assert err.count("\n") == 1
    assert message in err


# ---------------------------------------------------------------------- learned policies in serves
def _constant_policy(tmp_path: Path, u_v: float) -> Path:
    feats = NormalizedRBF([-math.pi / 2, -5 * math.pi], [math.pi / 4, 5 * math.pi], (3, 3))
    pol = GaussianPolicy(feats, np.full(9, u_v), 0.0, 0.02, 0.0667)
    from dataclasses import asdict

    from badminton_twin.twin import ServeTask

    return save_policy(tmp_path / "const.json", pol, control_dt_s=0.01, task=asdict(ServeTask()))


def test_policy_controller_serves_with_the_nominal_motion_time(tmp_path: Path, capsys) -> None:
    from badminton_twin.controllers.policy import policy_controller
    from badminton_twin.twin import ServeTask, Twin

    path = _constant_policy(tmp_path, 0.1)  # a constant 0.1 V reaches q = 0 after about 0.26 s
    ctrl = policy_controller(Twin(), ServeTask(), policy_file=path)
    assert ctrl.control_dt_s == 0.01
    assert 0.2 < ctrl.motion_time_s < 0.32
    assert ctrl.voltage(0, -0.5, 1.0) == pytest.approx(0.1)
    assert main(["serve", "--controller", "policy", "--policy", str(path), "--json"]) == 0
    score = json.loads(capsys.readouterr().out)
    assert score["intercepted"] is True
    assert score["motion_time_s"] == pytest.approx(ctrl.motion_time_s)
    assert abs(score["contact_time_error_s"]) < 0.01


def test_serve_refuses_unsafe_or_useless_policy_files(tmp_path: Path, capsys) -> None:
    import pickle

    evil = tmp_path / "evil.json"
    evil.write_bytes(pickle.dumps({"theta": [0.1]}))
    assert main(["serve", "--controller", "policy", "--policy", str(evil)]) == 2
    assert "pickle" in capsys.readouterr().err
    idle = _constant_policy(tmp_path, 0.0)  # never moves
    assert main(["serve", "--controller", "policy", "--policy", str(idle)]) == 2
    assert "did not reach the hit angle" in capsys.readouterr().err


if os.name != "posix":  # pragma: no cover
    pytest.skip("signals", allow_module_level=True)


def test_the_switching_robust_search_is_set_from_the_command_line(tmp_path: Path, capsys) -> None:
    """With its perturbations off and one episode per candidate, the robust search is the plain
    one: a different run from the default's, and its configuration is the checkpoint's."""
    base = ["train", "--algo", "switching", "--episodes", "20", "--no-progress", "--json"]
    assert main([*base, "--out", str(tmp_path / "default")]) == 0
    default = json.loads(capsys.readouterr().out)
    plain = [
        "--action-gain-spread",
        "0",
        "--velocity-lag-steps",
        "0",
        "--velocity-noise",
        "0",
        "--episodes-per-candidate",
        "1",
        "--worst-stratum",
        "false",
    ]
    assert main([*base, "--out", str(tmp_path / "plain"), *plain]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["final_total_reward"] != default["final_total_reward"]
    # the checkpoint records them: a resume goes on with them and refuses another value
    # 20 episodes are too short for the final check (21): extended past it, 41 at least
    more = [*base, "--episodes", "45", "--out", str(tmp_path / "plain"), "--resume"]
    assert main([*more, "--velocity-noise", "0.1"]) == 2
    assert "velocity_noise_rad_s=0.0" in capsys.readouterr().err
    assert main(more) == 0
