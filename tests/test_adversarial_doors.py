"""Issue 28, every door checked: the CLASSES of bad input, each with its cases.

1. a file meant for the robot (plan, exported profile/MPC) is checked before anything is
   allocated from it: sizes bounded, limits inside the twin's, targets the task's;
2. every numeric option takes its range from the parameter registry (serve's placement and
   target options as a study's keys);
3. cross-field checks before work (a study's target angle against the buffers and [task]);
4. options that do not apply are refused, naming the option that would make them apply;
5. an input that is also an output is refused even with --force (train --init-policy);
plus cases for the new commands and keys (excite, calibrate, --variation, --mismatch,
--sensing, camera and physics study keys).

Every case: exit 2, one line ``badminton: error: ...``, no traceback, nothing written.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from badminton_twin.cli import main

DI = {"A": [[0, 1], [0, 0]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file()
    }


def assert_refused(capsys, argv: list[str], work: Path) -> str:
    """Run ``argv``: exit 2, one error line, no traceback, ``work`` unchanged."""
    before = _snapshot(work)
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("badminton: warning")]
    assert "Traceback" not in err, err
    assert rc == 2, f"exit {rc}, stderr: {err}"
    assert len(lines) == 1, err
    assert lines[0].startswith("badminton: error: "), err
    assert _snapshot(work) == before, f"outputs changed: {err}"
    return lines[0]


# ------------------------------------------------------------------ class 1: files for the robot
@pytest.fixture(scope="module")
def mpc_export(tmp_path_factory, twin, runner) -> Path:
    """An exported MPC (controller.json + mpc.json) for the default task on the twin."""
    from badminton_twin.control.lti import model_from_json_dict
    from badminton_twin.control.mpc import mpc_for_model
    from badminton_twin.control.twin_plan import spec_for_task
    from badminton_twin.controllers.exported import EXPORT_FORMAT
    from badminton_twin.controllers.mpc import export

    d = tmp_path_factory.mktemp("mpc_export")
    ctrl = mpc_for_model(model_from_json_dict(DI), spec_for_task(runner.config.task, twin))
    meta, _ = export(d, ctrl, None)
    (d / "controller.json").write_text(json.dumps({"format": EXPORT_FORMAT, "name": "mpc", **meta}))
    return d


def _mutated_mpc(src: Path, dest: Path, change) -> Path:
    dest.mkdir()
    (dest / "controller.json").write_text((src / "controller.json").read_text())
    doc = json.loads((src / "mpc.json").read_text())
    change(doc["problem"])
    (dest / "mpc.json").write_text(json.dumps(doc))
    return dest


MPC_CASES = {
    "horizon-1e8": (lambda p: p.update(n_steps=100_000_000), "n_steps"),
    "horizon-1e300": (lambda p: p.update(n_steps=1e300), "n_steps"),
    "horizon-bool": (lambda p: p.update(n_steps=True), "n_steps"),
    "horizon-half": (lambda p: p.update(n_steps=10.5), "n_steps"),
    "horizon-zero": (lambda p: p.update(n_steps=0), "n_steps"),
    "plan-steps-1e8": (lambda p: p.update(plan_steps=100_000_000), "plan_steps"),
    "drive-limit-100V": (lambda p: p.update(drive_limit_v=100.0), "drive bound"),
    "drive-limit-negative": (lambda p: p.update(drive_limit_v=-0.2), "drive"),
    "angle-range-wider": (lambda p: p.update(angle_range_rad=[-3.0, 3.0]), "joint's range"),
    "target-5rad-s": (lambda p: p.update(target=[p["target"][0], 5.0]), "target"),
    "start-other": (lambda p: p.update(start=[-0.5, 0.0]), "start"),
}


def test_the_unchanged_mpc_export_loads(mpc_export, twin, runner) -> None:
    from badminton_twin.controllers.exported import load_exported

    ctrl = load_exported(mpc_export, twin, runner.config.task)
    assert ctrl.limit_v == pytest.approx(twin.drive_limit_v)


@pytest.mark.parametrize("case", list(MPC_CASES))
def test_an_exported_mpc_is_checked_before_it_is_built(case, mpc_export, twin, runner, tmp_path) -> None:
    """Refused in one line naming the field, fast (the 1e8 horizon is not allocated)."""
    import time

    from badminton_twin.control.errors import ControlError
    from badminton_twin.controllers.exported import load_exported
    from badminton_twin.twin import TwinError

    change, word = MPC_CASES[case]
    d = _mutated_mpc(mpc_export, tmp_path / "e", change)
    t0 = time.process_time()
    with pytest.raises((TwinError, ControlError)) as err:
        load_exported(d, twin, runner.config.task)
    assert time.process_time() - t0 < 5.0
    assert "\n" not in str(err.value)
    assert word in str(err.value), err.value


def test_a_5_rad_s_mpc_export_is_refused_by_a_3_rad_s_study(mpc_export, tmp_path, capsys) -> None:
    d = _mutated_mpc(mpc_export, tmp_path / "e", MPC_CASES["target-5rad-s"][0])
    study = tmp_path / "s.toml"
    study.write_text(f'name = "s"\nserves = 2\n[[controllers]]\nkind = "exported"\nfile = "{d}"\n')
    line = assert_refused(
        capsys, ["study", str(study), "--out", str(tmp_path / "so"), "--no-progress"], tmp_path
    )
    assert "target" in line


def _plan_doc(tmp_path: Path, change) -> Path:
    from badminton_twin.control.plan_file import PROFILE_FORMAT

    doc = {
        "format": PROFILE_FORMAT,
        "voltages_v": [0.2] * 150 + [-0.2] * 50,
        "ts_s": 0.001,
        "start": [-0.7853981633974483, 0.0],
        "target": [0.0, 3.0],
    }
    change(doc)
    p = tmp_path / "plan.json"
    p.write_text(json.dumps(doc))
    return p


PLAN_FILE_CASES = {
    "voltages-above-drive": lambda d: d.update(voltages_v=[0.53] * 200),
    "target-5rad-s": lambda d: d.update(target=[0.0, 5.0]),
}


@pytest.mark.parametrize("case", list(PLAN_FILE_CASES))
def test_a_plan_file_outside_the_twin_or_task_is_refused(case, tmp_path, capsys) -> None:
    work = tmp_path / "w"
    work.mkdir()
    plan = _plan_doc(tmp_path, PLAN_FILE_CASES[case])
    assert_refused(capsys, ["serve", "--controller", "plan", "--plan", str(plan), "--json"], work)


def _policy_doc(tmp_path: Path, change) -> Path:
    """A policy file as ``badminton train`` writes it (the task it was trained for recorded),
    changed by ``change``: a constant 0.1 V, which reaches the hit angle on the nominal twin."""
    import math
    from dataclasses import asdict

    import numpy as np

    from badminton_twin.learn import GaussianPolicy, NormalizedRBF, save_policy
    from badminton_twin.twin import ServeTask

    feats = NormalizedRBF([-math.pi / 2, -5 * math.pi], [math.pi / 4, 5 * math.pi], (3, 3))
    pol = GaussianPolicy(feats, np.full(9, 0.1), 0.0, 0.02, 0.0667)
    p = save_policy(tmp_path / "policy.json", pol, control_dt_s=0.01, task=asdict(ServeTask()))
    doc = json.loads(p.read_text())
    change(doc)
    p.write_text(json.dumps(doc))
    return p


POLICY_TASK_CASES = {  # class 1: a policy file is matched against the task, as plan files are
    "trained-for-5-rad-s": (lambda d: d["task"].update(hit_velocity_rad_s=5.0), "made for target"),
    "trained-for-another-hit-angle": (lambda d: d["task"].update(hit_angle_rad=0.1), "made for target"),
    "trained-from-another-start": (lambda d: d["task"].update(start_angle_rad=-0.5), "made for start"),
    "task-not-an-object": (lambda d: d.update(task=[0.0, 3.0]), "'task' must be an object"),
    "task-without-target": (lambda d: d["task"].pop("hit_velocity_rad_s"), "lacks"),
    "task-string": (lambda d: d["task"].update(hit_velocity_rad_s="3"), "finite number"),
    "task-unknown-field": (lambda d: d["task"].update(gravity=9.81), "unknown field"),
}


@pytest.mark.parametrize("case", list(POLICY_TASK_CASES))
def test_a_policy_of_another_task_is_refused(case, tmp_path, capsys) -> None:
    work = tmp_path / "w"
    work.mkdir()
    change, message = POLICY_TASK_CASES[case]
    policy = _policy_doc(tmp_path, change)
    line = assert_refused(capsys, ["serve", "--controller", "policy", "--policy", str(policy)], work)
    assert message in line
    assert str(policy) in line


def test_a_3_rad_s_policy_is_refused_by_a_5_rad_s_serve_and_study(tmp_path, capsys) -> None:
    policy = _policy_doc(tmp_path, lambda d: None)
    work = tmp_path / "w"
    work.mkdir()
    argv = ["serve", "--controller", "policy", "--policy", str(policy), "--hit-velocity", "5"]
    assert "the serve asks (0, 5)" in assert_refused(capsys, argv, work)
    study = work / "s.toml"
    study.write_text(
        'name = "s"\nserves = 2\n[task]\nhit_velocity_rad_s = 5.0\n'
        f'[[controllers]]\nkind = "policy"\nfile = "{policy}"\n'
    )
    line = assert_refused(capsys, ["study", str(study), "--out", str(work / "so"), "--no-progress"], work)
    assert "made for target" in line


def test_an_exported_policy_of_another_task_is_refused_by_a_study(tmp_path, capsys) -> None:
    """``validate --export`` copies the policy file, its task with it: the export of a policy
    trained for 5 rad/s is refused in a 3 rad/s study, as the policy file is."""
    from types import SimpleNamespace

    from badminton_twin.controllers.exported import EXPORT_FORMAT
    from badminton_twin.controllers.policy import export, policy_controller
    from badminton_twin.twin import ServeTask, Twin

    policy = _policy_doc(tmp_path, lambda d: None)
    d = tmp_path / "export"
    d.mkdir()
    meta, _ = export(
        d, policy_controller(Twin(), ServeTask(), policy_file=policy), SimpleNamespace(file=policy)
    )
    (d / "controller.json").write_text(json.dumps({"format": EXPORT_FORMAT, "name": "policy", **meta}))
    doc = json.loads((d / "policy.json").read_text())
    doc["task"]["hit_velocity_rad_s"] = 5.0
    (d / "policy.json").write_text(json.dumps(doc))
    study = tmp_path / "s.toml"
    study.write_text(f'name = "s"\nserves = 2\n[[controllers]]\nkind = "exported"\nfile = "{d}"\n')
    line = assert_refused(
        capsys, ["study", str(study), "--out", str(tmp_path / "so"), "--no-progress"], tmp_path
    )
    assert "made for target (q, qdot) = (0, 5)" in line


def test_the_policy_of_the_task_is_served(tmp_path, capsys) -> None:
    policy = _policy_doc(tmp_path, lambda d: None)
    assert main(["serve", "--controller", "policy", "--policy", str(policy), "--json"]) == 0
    assert capsys.readouterr().err == ""  # no warning: the file records the task it was made for


# ------------------------------------------------------------------ CLI families (classes 2-5 and the new surfaces)
def _study(text: str) -> list[str]:
    return ["STUDY", 'name = "s"\nserves = 2\ncontrollers = ["bangbang"]\n' + text]


CLI_CASES: dict[str, dict[str, list[str]]] = {
    "range": {  # class 2: the registry's range on serve's options, as a study refuses them
        "robot-height--1000": ["serve", "--robot-height", "-1000"],
        "robot-x-1e6": ["serve", "--robot-x", "1e6"],
        "robot-y-3": ["serve", "--robot-y", "3"],
        "robot-yaw-400": ["serve", "--robot-yaw", "400"],
        "drop-height-1e6": ["serve", "--drop-height", "1e6"],
        "hit-angle-in-buffer": ["serve", "--hit-angle", "0.5"],
        "excite-band-reversed": ["excite", "--experiment", "frf", "--out", "e.csv", "--band", "50", "1"],
        "plan-hit-velocity-1e300": ["plan", "--hit-velocity", "1e300", "--out", "p2.json"],
        "train-checkpoint-every-1e12": ["train", "--checkpoint-every", "1000000000000", "--out", "t"],
        "compare-episodes-1e12": ["compare", "--episodes", "1000000000000", "--out", "cmp"],
        "switching-lag-1e300": [
            "train",
            "--algo",
            "switching",
            "--velocity-lag-steps",
            "1e300",
            "--out",
            "t",
        ],
        "switching-noise-1e300": ["train", "--algo", "switching", "--velocity-noise", "1e300", "--out", "t"],
        "switching-candidates-1e9": [
            "train",
            "--algo",
            "switching",
            "--episodes-per-candidate",
            "1000000000",
            "--out",
            "t",
        ],
        "replan-period-1e9": ["serve", "--controller", "mpc", "--replan-period", "1e9"],
        "replan-period-inf": ["serve", "--controller", "mpc", "--replan-period", "inf"],
        "excite-band-above-nyquist": [
            "excite",
            "--experiment",
            "frf",
            "--out",
            "e.csv",
            "--band",
            "1",
            "900",
        ],
    },
    "cross-field": {  # class 3: checked before work, by the task's one rule
        "target-angle-in-buffer": _study("[parameters]\ntarget_hit_angle_rad = 0.5\n"),
        "target-range-into-buffer": _study(
            "[parameters]\ntarget_hit_angle_rad = { min = -0.5, max = 0.5 }\n"
        ),
        "target-below-task-start": _study(
            "[task]\nstart_angle_rad = -0.2\n[parameters]\ntarget_hit_angle_rad = -0.5\n"
        ),
        "target-values-below-start": _study(
            "[task]\nstart_angle_rad = -0.6\n[parameters]\ntarget_hit_angle_rad = { values = [0.0, -0.7] }\n"
        ),
    },
    "out-of-place": {  # class 4: an option that does not apply
        "fps-without-video": ["serve", "--fps", "-5"],
        "camera-without-video": ["serve", "--camera", "top"],
        "policy-with-bangbang": ["serve", "--controller", "bangbang", "--policy", "p.json"],
        "plan-with-mpc": ["serve", "--controller", "mpc", "--plan", "p.json"],
        "sensing-with-bangbang": ["serve", "--controller", "bangbang", "--sensing", "vision"],
        "validate-policy-with-plan": ["validate", "--controller", "plan", "--policy", "p.json"],
        "excite-log-without-run": ["excite", "--experiment", "frf", "--out", "e.csv", "--log", "l.csv"],
        "excite-variation-without-run": [
            "excite",
            "--experiment",
            "frf",
            "--out",
            "e.csv",
            "--variation",
            "drive_gain_scale=0.9",
        ],
        "plan-paper-friction-model": ["plan", "--paper", "--friction", "model", "--out", "p2.json"],
        "plan-paper-head-rest": ["plan", "--paper", "--head", "rest", "--out", "p2.json"],
        "mismatch-calibration-without-file": ["validate", "--mismatch", "calibration"],
    },
    "new-surfaces": {  # the commands and keys added this session
        "excite-period-negative": ["excite", "--experiment", "frf", "--out", "e.csv", "--period", "-1"],
        "excite-period-huge": ["excite", "--experiment", "frf", "--out", "e.csv", "--period", "1e9"],
        "excite-periods-zero": ["excite", "--experiment", "frf", "--out", "e.csv", "--periods", "0"],
        "excite-amplitude-huge": ["excite", "--experiment", "frf", "--out", "e.csv", "--amplitude", "1e6"],
        "excite-counts-zero": ["excite", "--experiment", "frf", "--out", "e.csv", "--counts-per-rev", "0"],
        "excite-angle-noise-negative": [
            "excite",
            "--experiment",
            "frf",
            "--out",
            "e.csv",
            "--angle-noise",
            "-1",
        ],
        "excite-out-txt": ["excite", "--experiment", "frf", "--out", "e.txt"],
        "excite-noise-seed-float": [
            "excite",
            "--experiment",
            "frf",
            "--out",
            "e.csv",
            "--noise-seed",
            "1e30",
        ],
        "excite-experiment-unknown": ["excite", "--experiment", "chirp", "--out", "e.csv"],
        "calibrate-no-log": ["calibrate", "--out", "c.json"],
        "calibrate-log-missing": ["calibrate", "nope.csv", "--out", "c.json"],
        "variation-nan": ["serve", "--variation", "racket_inertia_scale=nan"],
        "variation-no-value": ["serve", "--variation", "racket_inertia_scale"],
        "variation-unknown-key": ["serve", "--variation", "gravity_scale=2"],
        "variation-off-grid-delay": ["serve", "--variation", "drive_delay_s=0.0015"],
        "variation-text": ["serve", "--variation", "drive_gain_scale=strong"],
        "variation-huge": ["serve", "--variation", "drive_gain_scale=1e9"],
        "calibration-missing": ["serve", "--calibration", "nope.json"],
        "mismatch-unknown": ["validate", "--mismatch", "bogus"],
        "sensing-unknown": ["serve", "--controller", "mpc", "--sensing", "radar"],
        "study-sensing-unknown": ["STUDY", 'name = "s"\n[[controllers]]\nkind = "mpc"\nsensing = "radar"\n'],
        "study-sensing-bangbang": [
            "STUDY",
            'name = "s"\n[[controllers]]\nkind = "bangbang"\nsensing = "vision"\n',
        ],
        "camera-rate-zero": _study("[parameters]\ncamera_rate_hz = 0\n"),
        "camera-rate-huge": _study("[parameters]\ncamera_rate_hz = 1e9\n"),
        "camera-latency-negative": _study("[parameters]\ncamera_latency_s = -1\n"),
        "camera-noise-huge": _study("[parameters]\ncamera_noise_m = 5\n"),
        "camera-dropout-one": _study("[parameters]\ncamera_dropout = 1.0\n"),
        "camera-dropout-string": _study('[parameters]\ncamera_dropout = "some"\n'),
        "camera-rate-std-negative": _study("[parameters]\ncamera_rate_hz = { mean = 150, std = -1 }\n"),
        "drop-height-error-huge": _study("[parameters]\ndrop_height_error_m = 10\n"),
        "authority-zero": _study("[parameters]\ndrive_authority_scale = 0\n"),
        "authority-huge": _study("[parameters]\ndrive_authority_scale = 1e6\n"),
        "face-angle-90": _study("[parameters]\nface_angle_deg = 90\n"),
        "face-angle-bool": _study("[parameters]\nface_angle_deg = true\n"),
        "presentation-unknown": _study('[parameters]\nshuttle_presentation = "feather_first"\n'),
        "presentation-number": _study("[parameters]\nshuttle_presentation = 3\n"),
        "coulomb-scale-zero": _study("[parameters]\ncoulomb_friction_scale = 0\n"),
        "viscous-scale-huge": _study("[parameters]\nviscous_friction_scale = 1e9\n"),
        "study-calibration-missing": _study('calibration = "nope.json"\n'),
        "study-calibration-not-a-calibration": _study('calibration = "p.json"\n'),
        "study-calibration-folder": _study('calibration = "."\n'),
        "study-calibration-number": _study("calibration = 3\n"),
        "compare-calibration-missing": ["compare", "--calibration", "nope.json", "--out", "cmp"],
        "compare-calibration-not-a-calibration": ["compare", "--calibration", "p.json", "--out", "cmp"],
        "compare-calibration-inside-out": [
            "compare",
            "--calibration",
            "cmp/c.json",
            "--out",
            "cmp",
            "--force",
        ],
    },
}


def _ids() -> list[tuple[str, str]]:
    return [(c, k) for c, cases in CLI_CASES.items() for k in cases]


@pytest.mark.parametrize(("cls", "key"), _ids(), ids=[f"{c}:{k}" for c, k in _ids()])
def test_bad_input_is_refused_in_one_line(cls, key, tmp_path, capsys, monkeypatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    argv = list(CLI_CASES[cls][key])
    if argv[0] == "STUDY":
        (work / "s.toml").write_text(argv[1])
        argv = ["study", str(work / "s.toml"), "--out", str(work / "so"), "--no-progress"]
    for name in ("p.json",):  # a file flag's file exists: only its place is wrong
        (work / name).write_text("{}")
    assert_refused(capsys, argv, work)


def test_an_option_out_of_place_names_the_option_that_applies(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert "--video" in assert_refused(capsys, ["serve", "--fps", "60"], tmp_path)
    (tmp_path / "p.json").write_text("{}")
    line = assert_refused(capsys, ["serve", "--policy", "p.json"], tmp_path)
    assert "--controller policy" in line


# ------------------------------------------------------------------ class 5: an input that is an output
def test_init_policy_inside_the_out_folder_is_refused_even_with_force(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["train", "--episodes", "2", "--out", str(out), "--json", "--no-progress"]) == 0
    capsys.readouterr()
    policy = (out / "policy.json").read_bytes()
    argv = [
        "train",
        "--episodes",
        "3",
        "--init-policy",
        str(out / "policy.json"),
        "--out",
        str(out),
        "--force",
    ]
    line = assert_refused(capsys, [*argv, "--no-progress"], tmp_path)
    assert "--init-policy" in line
    assert (out / "policy.json").read_bytes() == policy


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--latency", "1e9"], "--latency must be in [0, 0.202] s"),
        (["--latency", "nan"], "--latency must be in [0, 0.202] s"),
        (["--controller", "mpc", "--replan-period", "inf"], "--replan-period: expected a finite number"),
        (["--controller", "mpc", "--margin", "nan"], "--margin: expected a finite number"),
        (["--controller", "mpc", "--replan-period", "1e9"], "replan_period_s must be in (0, 1] s"),
    ],
)
def test_a_timing_option_out_of_range_is_named_with_its_range(argv, named, tmp_path, capsys) -> None:
    assert named in assert_refused(capsys, ["serve", *argv], tmp_path)


def test_case_counts() -> None:
    """At least one case per class, and 30 for the new commands and keys."""
    assert all(len(v) >= 1 for v in CLI_CASES.values())
    assert len(MPC_CASES) >= 1
    assert len(CLI_CASES["new-surfaces"]) >= 30


# ------------------------------------------------------------------ class 6: the environment
def _badminton(tmp_path: Path, *argv: str, gl: str) -> tuple[int, list[str]]:
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": gl}
    cmd = [sys.executable, "-m", "badminton_twin.cli", *argv]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False)
    return r.returncode, [ln for ln in r.stderr.splitlines() if ln.strip()]


def test_a_bad_mujoco_gl_is_refused_by_a_command_that_renders(tmp_path) -> None:
    rc, err = _badminton(tmp_path, "serve", "--video", "v.mp4", gl="bogus")
    assert rc == 2
    assert len(err) == 1, err
    assert err[0].startswith("badminton: error: MUJOCO_GL='bogus'")
    assert "egl" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_compare_video_without_a_gl_backend_is_refused_before_any_work(tmp_path) -> None:
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "badminton_twin.cli", "compare", "--video", "--quick", "--out", "cmp"]
    env.pop("MUJOCO_GL", None)  # GLFW without a display: nothing can render
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False)
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2
    assert len(err) == 1, err
    assert err[0].startswith("badminton: error: cannot render offscreen")
    assert list(tmp_path.iterdir()) == []  # refused before the chain: no report, no build folder


def test_a_bad_mujoco_gl_is_a_warning_for_a_command_that_renders_nothing(tmp_path) -> None:
    rc, err = _badminton(tmp_path, "calibrate", "nope.csv", "--out", "c.json", gl="bogus")
    assert rc == 2  # the missing log, not the GL value, nor an internal error
    assert err[0].startswith("badminton: warning: MUJOCO_GL='bogus'")
    assert err[1:] == ["badminton: error: log nope.csv: not found"], err


ENV_OPTIONS = {
    "not-a-mapping": 5,
    "a-string": "x",
    "velocity-string": {"hit_velocity_rad_s": "3"},
    "velocity-bool": {"hit_velocity_rad_s": True},
    "angle-list": {"hit_angle_rad": [0.0]},
}


@pytest.mark.parametrize("case", list(ENV_OPTIONS))
def test_env_options_are_type_checked(case) -> None:
    from badminton_twin.twin import HitMotionEnv, TwinError

    env = HitMotionEnv()
    with pytest.raises(TwinError) as err:
        env.reset(options=ENV_OPTIONS[case])
    assert "\n" not in str(err.value)
    env.close()


def test_an_action_whose_reward_overflows_is_refused_never_a_non_finite_reward() -> None:
    import numpy as np

    from badminton_twin.twin import HitMotionEnv, TwinError

    env = HitMotionEnv()
    env.reset(seed=0)
    with pytest.raises(TwinError, match="overflow"):
        env.step(np.array([1e308]))
    _, reward, *_ = env.step(np.array([5.0]))  # out of the box: clipped by the drive, finite
    assert np.isfinite(reward)
    env.close()


def test_check_env_with_its_defaults_passes_here() -> None:
    """gymnasium's check_env builds the env once per offered render mode: "human" is offered
    only where a window can open, so the defaults pass on a headless machine too."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from badminton_twin.twin import TwinError
    from badminton_twin.twin.render import display_available

    env = gym.make("BadmintonHit-v0").unwrapped
    assert ("human" in env.metadata["render_modes"]) == display_available()
    try:
        check_env(env)
    except TwinError as exc:
        if "render offscreen" in str(exc):
            pytest.skip(f"no OpenGL backend for rgb_array here: {exc}")
        raise
