"""A reviewer's held-out audit of the newest doors (issues 22, 25, 26): every case below failed
before its fix (what it did then is in the case's comment) and is now one line, exit 2,
nothing written -- or, where the input was fine, accepted.

Logs whose metadata misleads (calibrate, identify --log), excitation options that do nothing,
measurement logs replaced unasked, calibration files edited by hand, gym.make's
``calibration`` and ``sensing`` options, the switching learner's unbounded options.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_adversarial_logs import edited

from badminton_twin.cli import main
from badminton_twin.control.measurement_log import load_log, log_text
from badminton_twin.twin import ModelVariation

N = 400


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file()
    }


def refused(capsys, argv: list[str], work: Path) -> str:
    """Exit 2, one ``badminton: error:`` line (warnings aside), no traceback, ``work`` unchanged."""
    before = _snapshot(work)
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("badminton: warning")]
    assert "Traceback" not in err, err
    assert rc == 2, f"exit {rc}: {err}"
    assert len(lines) == 1, err
    assert lines[0].startswith("badminton: error: "), err
    assert _snapshot(work) == before, f"files changed: {err}"
    return lines[0]


def _columns(**change: np.ndarray) -> dict[str, np.ndarray]:
    t = np.arange(N) * 0.001
    q = -0.4 + 0.05 * np.sin(2 * np.pi * 5 * t)
    cols = {
        "t_s": t,
        "u_V": 0.02 * np.sin(2 * np.pi * 15 * t),
        "q_rad": q,
        "qdot_rad_s": np.gradient(q, 0.001),
    }
    cols.update(change)
    return cols


def _log(**meta: object) -> str:
    return log_text(_columns(), {"sample_time_s": 0.001, "loop": {"kind": "open"}, **meta})


def _quantised(counts: int, **meta: object) -> str:
    res = 2 * math.pi / counts
    q = res * np.round(_columns()["q_rad"] / res)
    return log_text(
        _columns(q_rad=q),
        {"sample_time_s": 0.001, "loop": {"kind": "open"}, "counts_per_rev": counts, **meta},
    )


# ------------------------------------------------------------------ a log's metadata, checked before the fit
LOG_CASES = {
    # before: accepted; the bootstrap drew inf noise and the file got NaN intervals (unreadable)
    "angle-noise-1e308": (lambda: _log(angle_noise_std_rad=1e308), "angle_noise_std_rad"),
    # before: silently ignored (the intervals as if the sensor were exact)
    "angle-noise-negative": (lambda: _log(angle_noise_std_rad=-1.0), "angle_noise_std_rad"),
    "velocity-noise-text": (lambda: _log(velocity_noise_std_rad_s="big"), "velocity_noise_std_rad_s"),
    # before: accepted; intervals of +-1.6e6 % from a 2 pi "count"
    "one-count-per-rev": (lambda: _log(counts_per_rev=1), "not on the grid of counts_per_rev 1"),
    "angles-off-the-stated-grid": (
        lambda: _quantised(4096).replace('"counts_per_rev": 4096', '"counts_per_rev": 1000'),
        "grid",
    ),
    # before: a text or a boolean gain went into the loop unchecked
    "loop-gain-text": (lambda: _log(loop={"kind": "open", "kp": "0.01"}), "loop kp must be a number"),
    "loop-gain-bool": (lambda: _log(loop={"kind": "open", "kd": True}), "loop kd must be a number"),
    "loop-centre-1e9": (lambda: _log(loop={"kind": "open", "centre_rad": 1e9}), "centre_rad"),
    # before: "input nested too deeply (RecursionError)", naming no file
    "metadata-nested-deep": (
        lambda: _log().replace('{"format"', '{"x": ' + "[" * 50000 + "]" * 50000 + ', "format"', 1),
        "nested too deeply",
    ),
}


@pytest.mark.parametrize("case", sorted(LOG_CASES))
def test_a_log_whose_metadata_misleads_is_refused_before_the_fit(case, tmp_path, capsys):
    make, word = LOG_CASES[case]
    (tmp_path / "bad.csv").write_text(make())
    line = refused(
        capsys, ["calibrate", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "c.json")], tmp_path
    )
    assert word in line
    assert "bad.csv" in line


def test_a_log_on_its_encoder_grid_and_a_spreadsheet_bom_load(tmp_path):
    """The counterparts: quantised angles with their counts_per_rev load; a UTF-8 byte-order
    mark (a spreadsheet's CSV) was refused as "the first line must be '# badminton-log:'"."""
    good = tmp_path / "good.csv"
    good.write_text(_quantised(4096, angle_noise_std_rad=1e-3))
    plain = load_log(good)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + good.read_bytes().replace(b"\n", b"\r\n"))
    again = load_log(bom)
    np.testing.assert_array_equal(again.q_rad, plain.q_rad)
    assert again.metadata == plain.metadata


def _frf_log(**meta: object) -> str:
    return _log(experiment="frf", period_s=0.1, **meta)


IDENTIFY_CASES = {
    # before: internal error (exit 3) OverflowError / ValueError converting to an integer
    "period-1e308": (lambda: _frf_log().replace('"period_s": 0.1', '"period_s": 1e308'), [], "too short"),
    "band-nan": (
        lambda: _frf_log(excited_band_hz=[1.0, 60.0]).replace("[1.0, 60.0]", "[NaN, 60.0]"),
        [],
        "excited_band_hz",
    ),
    # before: silently ignored
    "lead-in-1e308": (lambda: _frf_log(lead_in_s=1e308), [], "lead_in_s"),
    "band-reversed": (lambda: _frf_log(excited_band_hz=[60.0, 1.0]), [], "excited_band_hz"),
    # before: internal error (exit 3), LinAlgError "SVD did not converge" and two LAPACK lines
    "closed-loop-ref-all-zero": (
        lambda: log_text(
            {**_columns(), "ref": np.zeros(N)},
            {
                "sample_time_s": 0.001,
                "loop": {"kind": "pd_position", "kp": 0.015, "kd": 0.011},
                "experiment": "frf",
                "period_s": 0.1,
                "excited_band_hz": [10.0, 60.0],
            },
        ),
        [],
        "carries no multisine",
    ),
    # before: each option silently ignored with --log (the log holds its own excitation and sensor)
    "seed-with-log": (_frf_log, ["--seed", "3"], "--seed does not apply with --log"),
    "periods-with-log": (_frf_log, ["--periods", "9"], "--periods does not apply"),
    "amplitude-with-log": (_frf_log, ["--amplitude", "0.1"], "--amplitude does not apply"),
    "counts-with-log": (_frf_log, ["--counts-per-rev", "4096"], "--counts-per-rev does not apply"),
    "noise-seed-with-log": (_frf_log, ["--noise-seed", "2"], "--noise-seed does not apply"),
}


@pytest.mark.parametrize("case", sorted(IDENTIFY_CASES))
def test_identify_log_refuses_bad_metadata_and_options_that_do_nothing(case, tmp_path, capsys):
    make, extra, word = IDENTIFY_CASES[case]
    log = tmp_path / "frf.csv"
    log.write_text(make())
    argv = ["identify", "--log", str(log), "--out", str(tmp_path / "m.json"), "--no-friction", *extra]
    assert word in refused(capsys, argv, tmp_path)


# ------------------------------------------------------------------ excite
EXCITE_CASES = {  # before: each accepted, the option silently doing nothing
    "period-with-friction": (
        ["--experiment", "friction", "--period", "3"],
        "--period applies only with --experiment frf",
    ),
    "band-with-steps": (["--experiment", "steps", "--band", "1", "5"], "--band applies only"),
    "seed-with-steps": (["--experiment", "steps", "--seed", "4"], "--seed applies only"),
    "amplitude-with-friction": (
        ["--experiment", "friction", "--amplitude", "0.1"],
        "--amplitude applies only",
    ),
    "angle-noise-without-run": (["--experiment", "frf", "--angle-noise", "0.01"], "--run-on-twin"),
    "counts-without-run": (["--experiment", "steps", "--counts-per-rev", "4096"], "--run-on-twin"),
}


@pytest.mark.parametrize("case", sorted(EXCITE_CASES))
def test_an_excite_option_that_does_nothing_is_refused(case, tmp_path, capsys):
    extra, word = EXCITE_CASES[case]
    argv = ["excite", *extra, "--out", str(tmp_path / "e.csv")]
    assert word in refused(capsys, argv, tmp_path)


def test_excite_never_replaces_a_robot_log_unasked_and_makes_a_missing_folder(tmp_path, capsys):
    """Before: ``excite --out robot.csv`` overwrote a measurement log (the robot's data) with an
    excitation; ``--out new/e.csv`` ran the design, then failed naming its temporary file."""
    robot = tmp_path / "robot.csv"
    robot.write_text(_log())
    line = refused(capsys, ["excite", "--experiment", "steps", "--out", str(robot)], tmp_path)
    assert "a measurement log (a robot's data)" in line
    twin_log = tmp_path / "twin.csv"
    twin_log.write_text(_log(source="badminton excite --run-on-twin (the MuJoCo twin as a stand-in robot)"))
    line = refused(capsys, ["excite", "--experiment", "steps", "--out", str(twin_log)], tmp_path)
    assert "a log of the twin's run" in line
    out = tmp_path / "new" / "deeper" / "e.csv"
    assert main(["excite", "--experiment", "steps", "--out", str(out), "--json"]) == 0
    assert load_log(out, kind="excitation").ref is not None
    assert (
        main(["excite", "--experiment", "steps", "--out", str(out), "--json"]) == 0
    )  # its own output: again
    assert main(["excite", "--experiment", "steps", "--out", str(robot), "--force", "--json"]) == 0
    capsys.readouterr()


# ------------------------------------------------------------------ calibration files edited by hand
def _calibration(**change: object) -> dict:
    """A consistent file: rotor and racket fitted (their intervals the covariance's), the rest held."""
    sd = {"rotor_inertia_scale": 0.01, "racket_inertia_scale": 0.02}
    params = {}
    for k in ModelVariation.KEYS:
        s = sd.get(k, 0.0)
        params[k] = {
            "value": 1.05,
            "ci_low": 1.05 * math.exp(-1.96 * s),
            "ci_high": 1.05 * math.exp(1.96 * s),
        }
    params["drive_delay_s"] = {"value": 0.001, "ci_low": 0.001, "ci_high": 0.001}
    doc = {
        "format": "badminton-twin/calibration",
        "version": 1,
        "twin_fingerprint": None,
        "parameters": params,
        "covariance": {"keys": list(sd), "log_factors": [[1e-4, 5e-5], [5e-5, 4e-4]]},
    }
    return edited(doc, change)


CALIBRATION_CASES = {
    # before: accepted; validate --mismatch calibration drew from the covariance, ignoring the edit
    "interval-widened-by-hand": (
        {"parameters.rotor_inertia_scale": {"value": 1.05, "ci_low": 0.5, "ci_high": 2.0}},
        "is not the covariance's 95 % interval",
    ),
    "fitted-factor-not-in-covariance": (
        {"parameters.flex_damping_scale": {"value": 1.05, "ci_low": 1.0, "ci_high": 1.1}},
        "no entry in the covariance",
    ),
    # before: validate's draws reached e^+-36: "Nan, Inf or huge value in QACC", MUJOCO_LOG.TXT
    # written into the working folder, a verdict on garbage
    "covariance-huge": (
        {"covariance.log_factors": [[100.0, 0.0], [0.0, 4e-4]]},
        "leaves the twin's factor range",
    ),
    # before: internal error (exit 3), OverflowError: math range error
    "covariance-1e300": ({"covariance.log_factors": [[1e300, 0.0], [0.0, 4e-4]]}, "factor range"),
    # before: a missing interval defaulted to the value
    "interval-missing": ({"parameters.rotor_inertia_scale": {"value": 1.05}}, "value, ci_low, ci_high"),
    # before: the dead time's interval was not read at all
    "delay-interval-without-value": (
        {"parameters.drive_delay_s": {"value": 0.001, "ci_low": 0.5, "ci_high": -3}},
        "does not hold the value",
    ),
    # before: a boolean in the matrix was read as 1.0
    "covariance-bool": ({"covariance.log_factors": [[True, 0.0], [0.0, 4e-4]]}, "matrix of numbers"),
}


@pytest.mark.parametrize("case", sorted(CALIBRATION_CASES))
def test_a_hand_edited_calibration_is_refused_by_every_reader(case, tmp_path, capsys):
    """The same one line from the commands and from ``gym.make`` (before, the environment read
    only the values: every case here was accepted by ``gym.make`` and ``train --calibration``)."""
    import gymnasium as gym

    from badminton_twin.twin import TwinError

    change, word = CALIBRATION_CASES[case]
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(_calibration(**change)))
    line = refused(capsys, ["plan", "--calibration", str(cal), "--out", str(tmp_path / "p.json")], tmp_path)
    assert word in line
    with pytest.raises(TwinError) as err:
        gym.make("BadmintonHit-v0", calibration=str(cal))
    assert word in str(err.value)
    assert "\n" not in str(err.value)


def test_the_consistent_hand_made_calibration_is_used(tmp_path):
    import gymnasium as gym

    from badminton_twin.control.calibration_file import load_calibration

    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(_calibration()))
    assert load_calibration(cal).variation.rotor_inertia_scale == 1.05
    env = gym.make("BadmintonHit-v0", calibration=cal)  # a Path is a path too
    env.close()


# ------------------------------------------------------------------ gym.make's options
def test_gym_make_names_a_calibration_that_is_not_a_path_and_the_sensing_it_has():
    """Before: ``calibration=3`` said "calibration file not found: 3"; ``sensing=`` was
    gymnasium's TypeError "unknown option(s) sensing of BadmintonHit-v0" (also for the
    MinTime id). The option is the vision environment's: these ids are its "drop-sensor"
    (accepted), "vision" names the id that has it, anything else both values."""
    import gymnasium as gym

    from badminton_twin.twin import TwinError

    with pytest.raises(TwinError, match=r"calibration must be the path of a calibration file .*int 3"):
        gym.make("BadmintonHit-v0", calibration=3)
    for env_id in ("BadmintonHit-v0", "BadmintonHitMinTime-v0"):
        gym.make(env_id, sensing="drop-sensor").close()
        with pytest.raises(TwinError, match="BadmintonHitVision-v0"):
            gym.make(env_id, sensing="vision")
        with pytest.raises(TwinError, match="sensing must be one of drop-sensor, vision, got 'radar'"):
            gym.make(env_id, sensing="radar")
        with pytest.raises(TypeError, match=f"unknown option\\(s\\) scene of {env_id};"):
            gym.make(env_id, scene="x.xml")  # an unknown keyword stays Python's TypeError


# ------------------------------------------------------------------ train --algo switching
TRAIN_CASES = {
    # before: CMA-ES allocated a 1e9 population: 4 GB in 50 s, killed by hand
    "popsize-1e9": (["--popsize", "1000000000"], "popsize must be an integer in [2, 10000]"),
    # before: refused only in the final check, after the search, checkpoint.npz written
    "check-step-1e300": (["--check-steps", "1e300,0,0"], "check_steps"),
    # before: internal error (exit 3), OverflowError: Numerical result out of range
    "initial-velocity-1e300": (
        ["--initial-velocity", "1e300"],
        "initial_velocity_rad_s must be in [-20, 20]",
    ),
    # before: trained from a_c = 1e300 (K = 1e300) without a word
    "initial-accel-1e300": (["--initial-accel", "1e300"], "initial_accel_rad_s2 must be in (0, 1e+06]"),
    "initial-gain-1e300": (["--initial-gain", "1e300"], "initial_gain_per_rad_s must be in (0, 1e+06]"),
    # before: "switching policy: accel_rad_s2 must be a positive number, got inf" (another option named)
    "initial-step-1e300": (["--initial-step", "1e300"], "initial_step must be in (0, 10]"),
    # before: trained towards a braking curve ending at 100 rad
    "target-angle-100-rad": (["--target-angle", "100"], "target_angle must be in [-pi, pi]"),
}


@pytest.mark.parametrize("case", sorted(TRAIN_CASES))
def test_a_switching_option_out_of_range_is_refused_before_training(case, tmp_path, capsys):
    extra, word = TRAIN_CASES[case]
    argv = ["train", "--algo", "switching", "--episodes", "30", "--out", str(tmp_path / "t"), "--no-progress"]
    assert word in refused(capsys, [*argv, *extra], tmp_path)


def test_case_count():
    cases = [LOG_CASES, IDENTIFY_CASES, EXCITE_CASES, CALIBRATION_CASES, TRAIN_CASES]
    assert sum(len(c) for c in cases) >= 30


def test_validate_mismatch_calibration_refuses_a_file_that_fits_nothing(tmp_path, capsys):
    """Before: accepted, and the combined draws carried no model mismatch at all ("its 99 %
    ellipsoid of 0 fitted factors"): a validation weaker than --mismatch stated, silently."""
    doc = _calibration(**{"covariance.keys": [], "covariance.log_factors": []})
    for k in ("rotor_inertia_scale", "racket_inertia_scale"):
        doc["parameters"][k] = {"value": 1.05, "ci_low": 1.05, "ci_high": 1.05}
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(doc))
    argv = ["validate", "--controller", "bangbang", "--calibration", str(cal), "--mismatch", "calibration"]
    assert "fits no factor" in refused(capsys, [*argv, "--no-rrd"], tmp_path)


def test_calibrate_does_not_write_a_file_every_reader_would_refuse(tmp_path):
    """Before: a factor the logs could not determine (its interval +-1.6e6 %) was written, and
    (now) every reader refuses such a file; the writer applies the readers' check first."""
    from badminton_twin.control.calibration_file import CalibrationFileError, write_calibration

    doc = _calibration(**{"covariance.log_factors": [[100.0, 0.0], [0.0, 4e-4]]})
    s = 10.0
    doc["parameters"]["rotor_inertia_scale"].update(
        ci_low=1.05 * math.exp(-1.96 * s), ci_high=1.05 * math.exp(1.96 * s)
    )
    out = tmp_path / "c.json"
    with pytest.raises(CalibrationFileError, match=r"not written.*rotor_inertia_scale.*--hold"):
        write_calibration(out, doc)
    assert not out.exists()
    write_calibration(out, _calibration())
    assert out.exists()


@pytest.mark.parametrize("how", ["symlink", "copy"])
def test_a_holdout_log_that_is_a_fitted_one_under_another_name_is_refused(how, tmp_path, capsys):
    """Before: ``calibrate steps.csv --holdout link.csv`` (a link, or a copy) fitted and
    "predicted" the same samples, its holdout NRMSE a fit residual; only equal names were caught."""
    import shutil

    log = tmp_path / "steps.csv"
    log.write_text(_log())
    other = tmp_path / "other.csv"
    if how == "symlink":
        other.symlink_to(log)
    else:
        shutil.copy(log, other)
    argv = ["calibrate", str(log), "--holdout", str(other), "--out", str(tmp_path / "c.json")]
    assert "hold the same samples" in refused(capsys, argv, tmp_path)


@pytest.mark.parametrize("command", ["excite", "identify"])
def test_a_noise_seed_without_noise_is_refused(command, tmp_path, capsys, monkeypatch):
    """Before: accepted, seeding nothing (an encoder's quantization draws no number)."""
    monkeypatch.chdir(tmp_path)
    if command == "excite":
        argv = ["excite", "--experiment", "steps", "--run-on-twin", "--log", "l.csv"]
    else:
        argv = ["identify", "--out", "m.json", "--no-friction"]
    line = refused(capsys, [*argv, "--counts-per-rev", "4096", "--noise-seed", "3"], tmp_path)
    assert "--noise-seed applies only with --angle-noise or --velocity-noise" in line


def test_compare_reports_an_mpc_serve_that_missed_the_shuttle():
    """Before: ``compare --quick --calibration`` of a robot with a 100 ms dead time ended in an
    internal error (exit 3, TypeError formatting a None contact offset) once every serve had run:
    the MPC serve, aimed without the delay, missed the shuttle."""
    from badminton_twin.reports.compare_report import differences

    row = {
        "motion_time_s": 0.21,
        "total_reward": -800.0,
        "peak_velocity_rad_s": 5.0,
        "hit_velocity_error_rad_s": None,
        "contact_offset_m": 0.01,
    }
    rows = {
        "plan": row,
        "mnac": dict(row),
        "mpc": {**row, "hit_velocity_error_rad_s": 5.68, "contact_offset_m": None},
    }
    text = "\n".join(differences(rows, None, None, 0.2, 47.0))
    assert "no contact (the racket missed the shuttle)" in text
