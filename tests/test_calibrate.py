"""Calibration by output error: recovery, the delay on the grid, intervals vs a bootstrap (issue 22)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.calibrate import calibrate
from badminton_twin.control.excite import Excitation, run_on_twin
from badminton_twin.control.measurement_log import load_log, write_log
from badminton_twin.twin import EncoderConfig, ModelVariation, Twin
from badminton_twin.twin.experiment import ExperimentLoop

LOOP = ExperimentLoop("pd_position", kp=0.015, kd=0.011, centre_rad=-0.4)


def _doublets(seconds: float, seed: int) -> np.ndarray:
    """Random doublets (each returns the axis to rest), 0.03-0.1 V, 40-120 ms."""
    rng = np.random.default_rng(seed)
    parts = [np.zeros(50)]
    while sum(p.size for p in parts) < seconds * 1000:
        n, a = int(rng.integers(40, 120)), float(rng.uniform(0.03, 0.1)) * rng.choice([-1, 1])
        parts += [np.full(n, a), np.full(2 * n, -a), np.full(n, a), np.zeros(int(rng.integers(50, 150)))]
    return np.concatenate(parts)[: int(seconds * 1000)]


def _log(
    tmp: Path,
    name: str,
    truth: ModelVariation,
    delay: int,
    enc: EncoderConfig,
    seed: int,
    seconds=1.5,
    noise=None,
):
    exc = Excitation("steps", _doublets(seconds, seed), LOOP, 0.001, -0.4, {})
    rng = np.random.default_rng(100 + seed if noise is None else noise)
    cols, meta, _ = run_on_twin(exc, Twin(variation=truth), enc, rng, delay)
    write_log(tmp / name, cols, meta)
    return load_log(tmp / name, 0.2)


ENC = EncoderConfig(counts_per_rev=4096, velocity_noise_std_rad_s=0.02)


def _velocity_log(tmp: Path, name: str, truth: ModelVariation, delay: int, seed: int):
    """Up and back at 0.7 and 1.5 rad/s under a PI velocity loop (constant-speed stretches),
    from a start a random fraction of an encoder count away from -1.2 rad (where the axis
    sits between two counts is the encoder's part of the sensor noise)."""
    parts = [np.zeros(200)]  # at rest first, as excite's files start
    for v in (0.7, 1.5):
        one = np.concatenate([np.linspace(0, v, 60), np.full(int(900 / v) - 60, v), np.linspace(v, 0, 60)])
        parts += [one, np.zeros(100), -one, np.zeros(100)]
    loop = ExperimentLoop("pi_velocity", kp=0.1, ki=2.0)
    rng = np.random.default_rng(seed)
    start = -1.2 + float(rng.uniform(-0.5, 0.5)) * 2 * math.pi / 4096
    exc = Excitation("friction", np.concatenate(parts), loop, 0.001, start, {})
    cols, meta, _ = run_on_twin(exc, Twin(variation=truth), ENC, rng, delay)
    write_log(tmp / name, cols, meta)
    return load_log(tmp / name, 0.2)


def test_calibrate_recovers_factors_and_the_delay_it_is_not_told(tmp_path: Path):
    truth = ModelVariation(rotor_inertia_scale=1.12, coulomb_friction_scale=0.85, viscous_friction_scale=1.15)
    logs = [_log(tmp_path, "l.csv", truth, 2, ENC, 0), _velocity_log(tmp_path, "v.csv", truth, 2, 1)]
    held = [_log(tmp_path, "h.csv", truth, 2, ENC, 7)]
    keys = ("rotor_inertia_scale", "coulomb_friction_scale", "viscous_friction_scale")
    res = calibrate(logs, holdout=held, free_keys=keys)
    assert res.drive_delay_s == pytest.approx(0.002)
    p = res.parameters()
    for k in keys:
        assert p[k]["value"] == pytest.approx(getattr(truth, k), rel=0.03), k
    assert p["rotor_inertia_scale"]["value"] == pytest.approx(1.12, rel=0.005)
    assert max(res.holdout_nrmse.values()) < 0.01
    assert "drive_gain_scale" in res.unidentifiable


def test_intervals_agree_with_a_full_parametric_bootstrap(tmp_path: Path):
    """The intervals' standard deviations against the spread of refits on logs simulated with
    the fitted factors and fresh sensor noise, the encoder's counts shifted at random (a full
    parametric bootstrap: the robot's loop run again, the fit from its start; the intervals
    come from a linearised one that reads the fitted trajectory through the encoder)."""
    truth = ModelVariation(coulomb_friction_scale=1.2, viscous_friction_scale=0.9)
    keys = ("coulomb_friction_scale", "viscous_friction_scale")
    fit = calibrate([_velocity_log(tmp_path, "a.csv", truth, 0, 1)], free_keys=keys, fixed_delay_s=0.0)
    sd = np.sqrt(np.diag(fit.covariance))
    boot = []
    for b in range(12):
        lg = _velocity_log(tmp_path, f"b{b}.csv", fit.variation, 0, 1000 + b)  # fresh noise
        boot.append(
            [math.log(getattr(calibrate([lg], free_keys=keys, fixed_delay_s=0.0).variation, k)) for k in keys]
        )
    spread = np.std(np.asarray(boot), axis=0, ddof=1)
    assert np.all(spread > 0)
    ratio = sd / spread
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def test_calibrate_json_names_every_factor_the_delay_and_the_gain_unidentifiable(tmp_path: Path, capsys):
    truth = ModelVariation(rotor_inertia_scale=1.05)
    for i, name in enumerate(("a.csv", "b.csv")):
        _log(tmp_path, name, truth, 1, ENC, i, 1.0)
    out = tmp_path / "cal.json"
    code = main(
        [
            "calibrate",
            str(tmp_path / "a.csv"),
            "--holdout",
            str(tmp_path / "b.csv"),
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"parameters", "residual_nrmse", "holdout_nrmse", "unidentifiable"}
    assert set(doc["parameters"]) == {*ModelVariation.KEYS, "drive_delay_s"}
    for p in doc["parameters"].values():
        assert set(p) == {"value", "ci_low", "ci_high"}
        assert p["ci_low"] <= p["value"] <= p["ci_high"]
    g = doc["parameters"]["drive_gain_scale"]
    assert g["value"] == g["ci_low"] == g["ci_high"] == 1.0
    assert list(doc["residual_nrmse"]) == [str(tmp_path / "a.csv")]
    assert doc["holdout_nrmse"] < 0.02
    assert "drive_gain_scale" in doc["unidentifiable"]
    assert json.loads(out.read_text())["format"] == "badminton-twin/calibration"


def _chirp(seconds: float, f0: float = 1.0, f1: float = 30.0, amp: float = 0.1) -> np.ndarray:
    t = np.arange(round(seconds * 1000)) * 0.001
    k = math.log(f1 / f0) / seconds
    f = f0 * np.exp(k * t)  # the amplitude as design_steps keeps it: about 0.1 rad at low frequency
    return np.minimum(amp, 0.1 * (2 * math.pi * f) ** 2 / 258.0) * np.sin(
        2 * math.pi * f0 * (f / f0 - 1.0) / k
    )


def test_every_factor_fitted_ends_no_worse_than_the_truth_from_the_frf_start(tmp_path: Path):
    """All six factors free on a doublets-and-chirp log: the FRF start puts the flex mode
    near its truth, and the fit converges (its cost is at most the true factors' cost, which
    noise puts above the optimum; the earlier fit stopped short of it)."""
    from badminton_twin.control.calibrate import FREE_KEYS, Replayer, nrmse
    from badminton_twin.control.calibrate_start import frf_start

    truth = ModelVariation(
        rotor_inertia_scale=0.9,
        racket_inertia_scale=1.15,
        coulomb_friction_scale=1.1,
        viscous_friction_scale=0.9,
        flex_stiffness_scale=0.85,
        flex_damping_scale=1.2,
    )
    ref = np.concatenate([_doublets(2.0, 3), _chirp(2.5), np.zeros(300)])
    exc = Excitation("steps", ref, LOOP, 0.001, -0.4, {})
    cols, meta, _ = run_on_twin(exc, Twin(variation=truth), ENC, np.random.default_rng(5), 1)
    write_log(tmp_path / "s.csv", cols, meta)
    log = load_log(tmp_path / "s.csv", 0.2)
    rep = Replayer()
    start, tau = frf_start(
        [log], rep.twin, {"drive_gain_scale": 1.0, "bearing_friction_scale": 1.0}, FREE_KEYS
    )
    for k in ("racket_inertia_scale", "flex_stiffness_scale"):
        assert start[k] == pytest.approx(getattr(truth, k), rel=0.05), k
    assert tau is not None
    assert round(tau / 0.001) == 1  # the grid delay the fit starts at
    res = calibrate([log])
    assert res.drive_delay_s == pytest.approx(0.001)
    truth_cost = nrmse(rep.simulate(log, truth, 1.0, corrected=False), log) ** 2  # as the refinement
    assert res.residual_nrmse[log.name] ** 2 <= truth_cost * (1 + 1e-6)
    p = res.parameters()
    for k in FREE_KEYS:
        assert p[k]["value"] == pytest.approx(getattr(truth, k), rel=0.03), k


def test_a_held_factor_keeps_its_nominal_value_and_a_point_interval(tmp_path: Path, capsys):
    _log(tmp_path, "a.csv", ModelVariation(rotor_inertia_scale=1.05), 1, ENC, 0, 1.0)
    out = tmp_path / "cal.json"
    args = ["calibrate", str(tmp_path / "a.csv"), "--out", str(out), "--json"]
    assert main([*args, "--hold", "racket_inertia_scale", "--hold", "flex_damping_scale"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for k in ("racket_inertia_scale", "flex_damping_scale"):
        assert doc["parameters"][k] == {"value": 1.0, "ci_low": 1.0, "ci_high": 1.0}
    rotor = doc["parameters"]["rotor_inertia_scale"]
    assert rotor["ci_low"] < rotor["value"] < rotor["ci_high"]
