"""Excitations, measurement logs, the twin as a stand-in robot (issue 22)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.control.measurement_log import load_log
from badminton_twin.twin import ModelVariation, Twin
from badminton_twin.twin.experiment import ExperimentLoop, HitAxis, run_experiment


def test_coulomb_and_viscous_factors_scale_their_own_term_and_bearing_both():
    base = Twin().model
    hit = base.joint("hit").dofadr[0]
    m = Twin(
        variation=ModelVariation(
            coulomb_friction_scale=1.5, viscous_friction_scale=0.5, bearing_friction_scale=2.0
        )
    ).model
    assert m.dof_frictionloss[hit] == pytest.approx(base.dof_frictionloss[hit] * 3.0)
    assert m.dof_damping[hit] == pytest.approx(base.dof_damping[hit] * 1.0)


def test_hit_axis_alone_follows_the_full_twin_with_its_axes_locked():
    twin, axis = Twin(), HitAxis()
    rng = np.random.default_rng(1)
    ref = np.repeat(rng.uniform(-0.1, 0.1, 20), 100)  # 2 s of random steps
    loop = ExperimentLoop("pd_position", kp=0.015, kd=0.011, centre_rad=-0.4)
    a = run_experiment(twin, ref, loop, 0.001, start=(-0.4, 0.0))
    b = run_experiment(axis, ref, loop, 0.001, start=(-0.4, 0.0))
    assert np.ptp(a.q_true_rad) > 0.05
    assert np.max(np.abs(a.q_true_rad - b.q_true_rad)) < 1e-5


def test_drive_delay_shifts_an_open_loop_response_by_whole_steps():
    axis = HitAxis()
    ref = np.concatenate([np.zeros(10), np.full(200, 0.05), np.full(200, -0.05), np.zeros(100)])
    now = run_experiment(axis, ref, ExperimentLoop("open"), 0.001, start=(-0.4, 0.0)).q_true_rad
    late = run_experiment(
        axis, ref, ExperimentLoop("open"), 0.001, start=(-0.4, 0.0), drive_delay_steps=2
    ).q_true_rad
    np.testing.assert_allclose(late[2:], now[:-2], atol=1e-12)
    assert np.max(np.abs(late - now)) > 1e-4


@pytest.mark.parametrize("experiment", ["frf", "friction", "steps"])
def test_excite_writes_a_file_that_keeps_the_joint_range_and_a_log_that_loads(
    tmp_path: Path, experiment, capsys
):
    out, log = tmp_path / "e.csv", tmp_path / "log.csv"
    args = ["excite", "--experiment", experiment, "--out", str(out), "--run-on-twin", "--log", str(log)]
    if experiment == "frf":  # the multisine's options (refused with the other experiments)
        args += ["--period", "1", "--periods", "2"]
    args += ["--counts-per-rev", "4096", "--velocity-noise", "0.02"]
    args += ["--variation", "rotor_inertia_scale=1.1", "--variation", "drive_delay_s=0.001", "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    twin = Twin()
    lo, hi = twin.hit_range_rad
    env = summary["envelope_on_nominal_twin"]
    assert lo < env["q_range_rad"][0] < env["q_range_rad"][1] < hi
    assert env["peak_abs_u_v"] <= twin.drive_limit_v
    first = out.read_text().splitlines()[0]
    meta = json.loads(first.split(":", 1)[1])
    assert meta["sample_time_s"] == 0.001
    assert meta["kind"] == "excitation"
    lg = load_log(log, twin.drive_limit_v)
    assert lg.ref is not None
    assert lg.qdot_rad_s is not None
    assert lg.loop is not None
    res = 2 * np.pi / 4096  # the encoder's counts
    np.testing.assert_allclose(lg.q_rad / res, np.round(lg.q_rad / res), atol=1e-4)


def test_saturated_stretch_is_a_warning_naming_its_time_span(tmp_path: Path, caplog):
    from badminton_twin.control.measurement_log import write_log

    t = np.arange(1000) * 0.001
    u = np.where((t >= 0.2) & (t < 0.3), 0.2, 0.01)
    q = -0.4 + 0.1 * np.sin(t)
    write_log(
        tmp_path / "s.csv",
        {"t_s": t, "u_V": u, "q_rad": q},
        {"sample_time_s": 0.001, "loop": {"kind": "open"}},
    )
    with caplog.at_level("WARNING"):
        load_log(tmp_path / "s.csv", 0.2)
    assert "saturated" in caplog.text
    assert "0.200 s to 0.299 s" in caplog.text
