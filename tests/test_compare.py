"""``badminton compare``: the report folder of a quick run, end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from badminton_twin.cli import main

#: the figures of a --quick run (compare_figures.QUICK_LEFT_OUT are left out: compare draws them)
FIGURES = (
    "fig4_frf.png",
    "fig5_motion_plan.png",
    "fig6_learning_curve.png",
    "fig7_motion_mnac.png",
    "fig10_policy_mnac.png",
    "fig_motions.png",
)
QUICK_LEFT_OUT = ("fig8_rewards.png", "fig9_policy_plan.png", "fig_motion_mpc.png")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compare") / "report"
    assert main(["compare", "--quick", "--out", str(out), "--seed", "3", "--json"]) == 0
    return out


def test_report_folder_has_table_figures_recording_and_readme(quick_report):
    out = quick_report
    for name in (
        *FIGURES,
        "README.md",
        "summary.json",
        "serves.rrd",
        "model.json",
        "plan.json",
        "plan_paper.json",
    ):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 500, name
    readme = (out / "README.md").read_text()
    assert (
        "| | model-based (plan) | plan (paper, problem 3) | paper | model-free (mNAC) | paper "
        "| MPC, beyond the paper |" in readme
    )
    for name in FIGURES:
        assert f"]({name})" in readme, name
    for name in QUICK_LEFT_OUT:  # said, not drawn
        assert not (out / name).exists(), name
        assert f"]({name})" not in readme, name
    assert readme.count("`--quick` leaves it out") == len(QUICK_LEFT_OUT)
    assert "## Where the twin differs from the paper" in readme
    assert "badminton compare --out" in readme
    assert "--seed 3" in readme


def test_table_numbers_come_from_the_serves(quick_report):
    summary = json.loads((quick_report / "summary.json").read_text())
    assert summary["columns"] == ["plan", "plan_paper", "mnac", "mpc", "vision", "switching"]
    for ctrl in summary["columns"]:
        row, score = summary["table"][ctrl], summary["scores"][ctrl]
        for key in ("motion_time_s", "total_reward", "intercepted", "peak_abs_u_v", "contact_offset_m"):
            assert row[key] == score[key]
    plan = summary["table"]["plan"]
    assert plan["intercepted"]
    assert abs(plan["motion_time_s"] - 0.21) < 0.02  # near the paper's T*
    assert plan["peak_velocity_rad_s"] > 4.0  # the overshoot of Figure 5
    assert summary["paper"]["plan"]["total_reward"] == -800.0  # labelled as the paper's
    assert summary["table"]["mnac"]["learning_episodes"] == 30
    # the paper's problem (3) has no friction block and 2 terminal rows; the default has 4
    assert summary["plan_paper"]["terminal_rows"] == 2
    assert summary["plan"]["terminal_rows"] == 4
    mpc = summary["table"]["mpc"]
    assert mpc["intercepted"]
    assert abs(mpc["hit_velocity_error_rad_s"]) < 0.3
    assert mpc["motion_time_s"] <= 1.03 * plan["motion_time_s"] + 1e-9
    vision = summary["table"]["vision"]  # the camera's prediction, 150 ms ahead, scored
    assert vision["intercepted"]
    assert 0.0 <= vision["predicted_hit_time_error_s"] < 0.002
    assert mpc["predicted_hit_time_error_s"] is None


def test_the_prose_is_regenerated_from_the_run(quick_report):
    """The differences from the paper carry the run's own numbers (the twin's drive
    acceleration, the plan's miss on the twin, the identified friction), the Fig. 4 caption
    says the solid line is the pole-corrected model, and no stale figure is typed in."""
    from badminton_twin.control.lti import load_model_file
    from badminton_twin.twin import Twin

    readme = (quick_report / "README.md").read_text()
    summary = json.loads((quick_report / "summary.json").read_text())
    accel = Twin().nominal_acceleration_rad_s2()
    assert f"gives {accel:.1f} rad/s^2" in readme
    if f"{accel:.1f}" != "47.0":
        assert "47 rad/s" not in readme
    plan = summary["table"]["plan"]
    assert f"hits at {plan['hit_velocity_error_rad_s']:+.3f} rad/s" in readme
    assert f"{plan['q_at_hit_time_rad']:+.4f} rad from the hit angle" in readme
    model = load_model_file(quick_report / "model.json")
    assert model.friction is not None
    assert f"Coulomb offset {model.friction.coulomb_v:.4f} V" in readme
    pc = model.friction.details["pole_correction"]
    assert "pole-corrected model" in readme
    assert f"{abs(pc['viscous_pole_rad_s']):.3f} rad/s" in readme
    assert "The paper's hardware shows the same kind of model error" not in readme
    assert "it passes `badminton validate`" not in readme  # compare does not validate


def test_rerun_file_holds_both_serves(quick_report):
    rerun = str(Path(sys.executable).with_name("rerun"))
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    rrd = str(quick_report / "serves.rrd")
    assert (
        subprocess.run([rerun, "rrd", "verify", rrd], capture_output=True, env=env, timeout=120).returncode
        == 0
    )
    printed = subprocess.run(
        [rerun, "rrd", "print", rrd], capture_output=True, text=True, env=env, timeout=120
    )
    assert "/serves/plan/world/racket_head" in printed.stdout
    assert "/serves/mnac/world/racket_head" in printed.stdout
    assert "/serves/mpc/world/racket_head" in printed.stdout
    assert "/serves/plan_paper/world/racket_head" in printed.stdout


def test_same_seed_same_table(quick_report, tmp_path):
    again = tmp_path / "again"
    assert main(["compare", "--quick", "--out", str(again), "--seed", "3", "--json"]) == 0
    a = json.loads((quick_report / "summary.json").read_text())["table"]
    b = json.loads((again / "summary.json").read_text())["table"]
    assert a == b


def test_reusing_a_policy_skips_training_and_a_calibration_is_recorded(quick_report, tmp_path, capsys):
    """``--policy`` skips mNAC's training; ``--calibration`` (here the base twin's factors with a
    1 ms dead time, so the given policy's physics is the twin's) runs the chain on the calibrated
    twin: the plans lead by the dead time, the summary and README name the calibration."""
    from test_study_calibration import calibration_doc

    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(calibration_doc(rotor=1.0, delay_s=0.001)))
    policy = quick_report / "train" / "policy.json"
    out = tmp_path / "reuse"
    argv = [
        "compare",
        "--quick",
        "--out",
        str(out),
        "--policy",
        str(policy),
        "--calibration",
        str(cal),
        "--json",
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["training"] is None
    assert not (out / "fig6_learning_curve.png").exists()
    readme = (out / "README.md").read_text()
    assert "policy was given" in readme
    assert summary["calibration"]["file"] == str(cal)
    assert summary["calibration"]["drive_delay_s"] == 0.001
    assert json.loads((out / "summary.json").read_text())["calibration"] == summary["calibration"]
    assert f"calibrated by `{cal}`" in readme
    assert f"--calibration {cal}" in readme
    assert json.loads((out / "plan.json").read_text())["lead_s"] == 0.001
    assert "warning" not in captured.err  # the same physics as the policy's: no warning


def test_a_column_verdict_is_a_shortened_validation(quick_report):
    """What ``compare`` without --quick gives every column (open_question.verdict): every sweep
    of ``badminton validate`` and VERDICT_SERVES combined serves. The open-loop plan fails
    the drive-gain sweep (it cannot correct a 10 % weaker drive), as in the full report."""
    from badminton_twin.open_question import VERDICT_SERVES, verdict

    v = verdict("plan", "plan", quick_report / "plan.json")
    assert v["serves"] > VERDICT_SERVES
    assert 0.0 <= v["success_rate"] <= 1.0
    assert not v["passed"]
    assert any("drive_gain_scale" in c for c in v["failed_checks"]), v["failed_checks"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "/no/such/policy.json"], "policy file not found"),
        (["--quick", "--episodes", "5"], "exclusive"),
        (["--episodes", "0"], "--episodes must be >= 1"),
    ],
)
def test_bad_compare_input(args, message, tmp_path, capsys):
    assert main(["compare", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_the_open_question_has_mnac_on_the_time_optimal_task(quick_report):
    """The paper's learner on the time-optimal task beside the switching learner, on perturbed
    episodes (as many as it without --quick; --quick: mNAC's own 30): T and episodes to 5 % of T*,
    whatever they are (--quick: no verdicts, unless its serve cannot run at all)."""
    from badminton_twin.commands.compare import QUICK_EPISODES, QUICK_SWITCHING_EPISODES

    oq = json.loads((quick_report / "summary.json").read_text())["open_question"]["columns"]
    mm, sw = oq["mNAC on the time-optimal task"], oq["model-free time-optimal (switching)"]
    assert (mm["episodes"], sw["episodes"]) == (QUICK_EPISODES, QUICK_SWITCHING_EPISODES)
    assert "episodes_to_5pct" in mm
    assert sw["episodes_to_5pct"] is not None
    assert 1 <= sw["episodes_to_5pct"] <= sw["episodes"]
    policy = json.loads((quick_report / "mnac_min" / "policy.json").read_text())
    assert policy["env_id"].endswith("BadmintonHitMinTime-v0")
    assert "mNAC on the time-optimal task" in (quick_report / "README.md").read_text()


def test_compare_video_on_a_full_disk_exits_2_and_leaves_nothing(quick_report, tmp_path, monkeypatch, capsys):
    """``compare --video`` when the disk fills while serves.mp4 is written: the report folder is
    built under a temporary name (atomic_folder), so a failed video leaves no report, no
    half-built folder and no partial video; one line, exit 2. The disk is /dev/full: the
    video's temporary file in the folder being built is a link to it, so every write ffmpeg
    makes fails with the kernel's ENOSPC (nothing faked; the hook only plants the link)."""
    import tempfile

    from badminton_twin.reports.video import check_video_possible
    from badminton_twin.twin import Twin, TwinError

    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    try:
        check_video_possible(Twin())
    except TwinError as exc:
        pytest.skip(f"no video here: {exc}")
    out = tmp_path / "report"
    real = tempfile.mkdtemp

    def mkdtemp(*args, **kwargs):  # the report folder being built gets the link to /dev/full
        made = real(*args, **kwargs)
        if kwargs.get("prefix") == f".{out.name}." and kwargs.get("suffix") == ".build":
            (Path(made) / f".serves.partial{os.getpid()}.mp4").symlink_to("/dev/full")
        return made

    monkeypatch.setattr(tempfile, "mkdtemp", mkdtemp)
    policy = quick_report / "train" / "policy.json"
    assert main(["compare", "--quick", "--video", "--policy", str(policy), "--out", str(out), "--json"]) == 2
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("badminton: error: the video writer failed")
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []  # no report, no .report.*.build folder, no partial video
