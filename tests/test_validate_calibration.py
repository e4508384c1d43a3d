"""validate --calibration / --mismatch calibration: the calibrated twin and its confidence region."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import scipy.stats

from badminton_twin.cli import main
from badminton_twin.control.calibration_file import load_calibration
from badminton_twin.twin import ModelVariation
from badminton_twin.validation.calibrated import CalibratedMismatch

COV = [[4e-4, -3e-4], [-3e-4, 9e-4]]  # correlation -0.5


def _calibration_file(tmp: Path) -> Path:
    params = {k: {"value": 1.0, "ci_low": 1.0, "ci_high": 1.0} for k in ModelVariation.KEYS}
    params["rotor_inertia_scale"] = {"value": 1.05, "ci_low": 1.01, "ci_high": 1.09}
    # the covariance's own 95 % interval (a file whose interval is not its covariance's is refused)
    params["coulomb_friction_scale"] = {"value": 1.0, "ci_low": 0.9429, "ci_high": 1.0606}
    params["drive_delay_s"] = {"value": 0.001, "ci_low": 0.001, "ci_high": 0.001}
    doc = {
        "format": "badminton-twin/calibration",
        "version": 1,
        "twin_fingerprint": None,
        "parameters": params,
        "covariance": {"keys": ["rotor_inertia_scale", "coulomb_friction_scale"], "log_factors": COV},
    }
    path = tmp / "cal.json"
    path.write_text(json.dumps(doc))
    return path


def test_the_draw_stays_in_the_99_percent_ellipsoid_and_keeps_the_correlation(tmp_path: Path):
    cal = CalibratedMismatch.of(load_calibration(_calibration_file(tmp_path)), "calibration")
    rng = np.random.default_rng(3)
    draws = [cal.draw(rng) for _ in range(3000)]
    x = np.log([[d["rotor_inertia_scale"], d["coulomb_friction_scale"]] for d in draws])
    inv = np.linalg.inv(COV)
    r2 = np.einsum("ij,jk,ik->i", x, inv, x)
    assert r2.max() <= scipy.stats.chi2.ppf(0.99, 2) + 1e-9
    assert abs(np.corrcoef(x.T)[0, 1] + 0.5) < 0.05
    assert all(d["drive_gain_scale"] == 1.0 and d["racket_inertia_scale"] == 1.0 for d in draws)
    sweeps = dict(cal.sweeps(()))
    assert set(sweeps) == {"rotor_inertia_scale", "coulomb_friction_scale"}


SMALL = (
    "[sweeps]\n"
    + "".join(
        f"{k} = false\n"
        for k in [
            "racket_inertia_scale",
            "rotor_inertia_scale",
            "drive_gain_scale",
            "bearing_friction_scale",
            "flex_stiffness_scale",
            "flex_damping_scale",
            "coulomb_friction_scale",
            "viscous_friction_scale",
            "sensor_latency_error_s",
            "drive_delay_s",
            "release_offset_x_m",
            "release_offset_y_m",
            "release_offset_z_m",
            "encoder_counts_per_rev",
            "angle_noise_std_rad",
            "velocity_noise_std_rad_s",
            "velocity_estimator",
        ]
    )
    + "[random]\nserves = 4\nmin_success_rate = 0.0\n"
)


def test_validate_on_the_calibrated_twin_says_which_distribution_it_drew(tmp_path: Path, capsys):
    cfg = tmp_path / "v.toml"
    cfg.write_text(SMALL)
    cal = _calibration_file(tmp_path)
    args = ["validate", "--controller", "bangbang", "--config", str(cfg), "--calibration", str(cal)]
    code = main([*args, "--mismatch", "calibration", "--json", "--no-rrd", "--workers", "1"])
    assert code in (0, 1)
    out = json.loads(capsys.readouterr().out)
    m = out["settings"]["mismatch"]
    assert m["mismatch"] == "calibration"
    assert "99 % ellipsoid" in m["distribution"]
    assert m["factors"]["rotor_inertia_scale"] == 1.05
    assert m["drive_delay_s"] == 0.001


def test_mismatch_calibration_needs_a_calibration(capsys):
    assert main(["validate", "--controller", "bangbang", "--mismatch", "calibration", "--no-rrd"]) == 2
    assert "--calibration" in capsys.readouterr().err


def test_the_environment_and_identify_take_the_calibrated_twin(tmp_path: Path, capsys):
    import gymnasium as gym

    import badminton_twin.twin  # noqa: F401  (registers the ids)

    cal = _calibration_file(tmp_path)
    env = gym.make("BadmintonHit-v0", calibration=str(cal))
    base = env.unwrapped.twin.model
    from badminton_twin.twin import Twin

    nominal = Twin().model
    hit = nominal.joint("hit").dofadr[0]
    assert base.dof_armature[hit] == 1.05 * nominal.dof_armature[hit]
    env.close()
    out = tmp_path / "m.json"
    args = ["identify", "--calibration", str(cal), "--out", str(out), "--period", "2", "--periods", "2"]
    assert main([*args, "--no-friction", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["calibration"]["factors"]["rotor_inertia_scale"] == 1.05
    assert json.loads(out.read_text())["calibration"]["drive_delay_s"] == 0.001


def test_train_runs_on_the_calibrated_twin(tmp_path: Path, capsys):
    cal = _calibration_file(tmp_path)
    out = tmp_path / "run"
    assert main(["train", "--episodes", "2", "--calibration", str(cal), "--out", str(out), "--json"]) == 0
    json.loads(capsys.readouterr().out)
    assert json.loads((out / "policy.json").read_text())["calibration"] == str(cal)
