"""The fall of the shuttle alone (``ServeRunner.fall_alone``: studies, validation).

The robot is frozen at its start state; the held shuttle is the whole twin's, and after the
release the shuttle falls in a model of its own (the flight's, at the twin's step). Rolled from its own release point, the shuttle's
coordinates are the full twin's to the last bit: the robot's rest does not reach them. The
runner rolls it once per release attitude from the origin and moves it to each release point
(``ShuttleAlone``): the same to round-off (1e-16), and independent of the serves before. The robot's rest itself settles by about
1e-8 rad in the full twin (the soft locks' residual), and that is what the shortcut leaves
out; a serve then differs from the full fall's by what a 1e-8 rad start moves, within the
tolerances below, with the same verdicts.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import ModelVariation, ServeConfig, ServeRunner, Twin, nominal_bang_bang
from badminton_twin.twin.flight import FreeFlight
from badminton_twin.twin.serve_timeline import ShuttleAlone
from badminton_twin.twin.step.native import native_guard_available

CONFIGS = [
    ServeConfig(),
    ServeConfig(release_offset_m=(0.002, -0.001, 0.001), release_tilt_deg=15.0),
    ServeConfig(release_tilt_deg=-30.0, drop_height_m=1.3, start_delay_s=0.004),
]
VARIATIONS = [ModelVariation(), ModelVariation(racket_inertia_scale=1.1, flex_stiffness_scale=0.8)]


def _runner(
    variation: ModelVariation, config: ServeConfig, alone: bool, step: str | None = None
) -> ServeRunner:
    runner = ServeRunner(Twin(variation=variation, step=step), config)
    runner.fall_to_start = True
    runner.fall_alone = alone
    return runner


@pytest.mark.parametrize("config", CONFIGS, ids=["nominal", "offset-tilt", "tilt-drop-late"])
@pytest.mark.parametrize("variation", VARIATIONS, ids=["nominal", "varied"])
def test_the_shuttle_falls_alone_as_in_the_full_twin(
    config: ServeConfig, variation: ModelVariation, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rolled from its own point (not moved from the origin's): the full twin's to the last bit."""

    def own_point(self: ShuttleAlone, first: np.ndarray, nstep: int) -> tuple[np.ndarray, np.ndarray]:
        self.flight.data.warning.number[:] = 0
        return self.flight.roll(first, nstep)[0], self.flight.data.warning.number.copy()

    monkeypatch.setattr(ShuttleAlone, "fall", own_point)
    full, alone = (_runner(variation, config, a) for a in (False, True))
    ctrl = nominal_bang_bang(full.twin, config.task)
    plan = full._schedule(ctrl)
    a, b = full.fall(plan), alone.fall(plan)
    sq = full.twin.addresses.shuttle_qpos
    assert a.qpos.shape == b.qpos.shape
    np.testing.assert_array_equal(a.qpos[:, sq : sq + 7], b.qpos[:, sq : sq + 7])  # to the last bit
    robot = np.ones(a.qpos.shape[1], bool)
    robot[sq : sq + 7] = False
    assert np.all(b.qpos[:, robot] == a.qpos[0, robot])  # frozen at its start
    wander = np.abs(a.qpos[:, robot] - a.qpos[0, robot]).max()
    assert 0.0 < wander < 1e-7  # what the full twin's robot does meanwhile: its rest's residual


@pytest.mark.parametrize("config", CONFIGS, ids=["nominal", "offset-tilt", "tilt-drop-late"])
def test_the_moved_fall_is_the_full_twins_to_round_off(config: ServeConfig) -> None:
    full, alone = (_runner(VARIATIONS[1], config, a) for a in (False, True))
    plan = full._schedule(nominal_bang_bang(full.twin, config.task))
    a, b = full.fall(plan), alone.fall(plan)
    sq = full.twin.addresses.shuttle_qpos
    np.testing.assert_allclose(b.qpos[:, sq : sq + 7], a.qpos[:, sq : sq + 7], rtol=0, atol=1e-14)
    v = full.twin.addresses.shuttle_qvel + full.twin.model.nq + 1  # in FALL_STATE: time, qpos, qvel
    np.testing.assert_allclose(b.states[:, v : v + 6], a.states[:, v : v + 6], rtol=0, atol=1e-13)


def _first_state(alone: ShuttleAlone, point: tuple[float, float, float]) -> np.ndarray:
    """Released at rest at ``point`` at t = 20 ms, tilted 11.5 deg about x."""
    m, d = alone.flight.model, alone.flight.data
    mujoco.mj_resetData(m, d)
    d.time = 0.02
    d.qpos[:3] = point
    d.qpos[3:7] = (np.cos(0.1), np.sin(0.1), 0.0, 0.0)
    first = np.empty(alone.size)
    mujoco.mj_getState(m, d, first, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return first


def _fall_from(alone: ShuttleAlone, point: tuple[float, float, float], nstep: int) -> np.ndarray:
    return alone.fall(_first_state(alone, point), nstep)[0]


def test_a_moved_fall_does_not_depend_on_the_falls_before() -> None:
    twin = Twin()
    make = lambda: ShuttleAlone(FreeFlight(twin.model, twin.stepper.aero.config, twin.timestep_s))  # noqa: E731
    fresh = _fall_from(make(), (0.541, 0.013, 2.16), 250)
    used = make()
    _fall_from(used, (0.5, 0.02, 1.9), 300)  # another point, a longer fall first
    again = _fall_from(used, (0.541, 0.013, 2.16), 250)
    np.testing.assert_array_equal(again, fresh)  # to the last bit: a row is its own scenario's
    own = make().flight.roll(_first_state(make(), (0.541, 0.013, 2.16)), 250)[0]
    assert np.abs(fresh - own).max() < 1e-14  # MuJoCo's own fall from that point, to round-off
    dv = np.diff(fresh[:, 1:4], axis=0) - twin.timestep_s * fresh[1:, 8:11]
    assert np.abs(dv).max() < 1e-15  # positions integrated from the velocities (semi-implicit Euler)
    assert fresh[-1, 3] < 2.16 - 0.25  # it fell (about 0.3 m in 0.25 s)


def test_the_held_shuttle_does_not_depend_on_the_robot() -> None:
    """The premise of freezing the robot from the start: in the whole twin, the shuttle held
    by the drop mechanism until the release does the same under any robot, to the last bit."""
    runs = [_runner(v, ServeConfig(), False) for v in (ModelVariation(), *VARIATIONS[1:], _ROUGH)]
    plan = runs[0]._schedule(nominal_bang_bang(runs[0].twin, ServeConfig().task))
    falls = [r.fall(plan) for r in runs]
    sq, r = runs[0].twin.addresses.shuttle_qpos, plan.release_step
    for f in falls[1:]:
        np.testing.assert_array_equal(f.qpos[: r + 1, sq : sq + 7], falls[0].qpos[: r + 1, sq : sq + 7])
    moved = np.abs(falls[0].qpos[: r + 1, sq : sq + 3] - falls[0].qpos[0, sq : sq + 3]).max()
    assert moved > 1e-5  # it is not at rest: it sags in its soft hold (0.1 mm in 20 ms)
    robot = [np.abs(f.qpos[r, :sq] - falls[0].qpos[r, :sq]).max() for f in falls[1:]]
    assert max(robot) > 0.0  # the robot's own rest does depend on it


_ROUGH = ModelVariation(drive_gain_scale=0.9, bearing_friction_scale=1.8, flex_damping_scale=0.5)


def _outcome(runner: ServeRunner) -> dict:
    ctrl = nominal_bang_bang(runner.twin, runner.config.task)
    return runner.run(ctrl, np.random.default_rng(3)).score.to_dict()


@pytest.mark.parametrize("config", CONFIGS, ids=["nominal", "offset-tilt", "tilt-drop-late"])
def test_a_serve_after_the_shuttle_alone_is_the_full_falls_within_tolerance(config: ServeConfig) -> None:
    variation = VARIATIONS[1]
    a, b = (_outcome(_runner(variation, config, alone)) for alone in (False, True))
    for key in ("intercepted", "reached_hit_angle", "first_contact_part", "serve_legal", "serve_fault"):
        assert a[key] == b[key], key
    assert a != b  # the robot's rest is left out: not the same bits
    assert abs(a["hit_velocity_rad_s"] - b["hit_velocity_rad_s"]) < 1e-5
    assert abs(a["measured_motion_time_s"] - b["measured_motion_time_s"]) < 1e-6
    if a["intercepted"]:
        assert abs(a["contact_time_s"] - b["contact_time_s"]) < 1e-6
        dv = np.subtract(a["shuttle_velocity_after_hit_m_s"], b["shuttle_velocity_after_hit_m_s"])
        assert np.abs(dv).max() < 1e-3
    if a["landing_point_m"] is not None:
        assert np.hypot(*np.subtract(a["landing_point_m"], b["landing_point_m"])) < 0.01


@pytest.mark.skipif(not native_guard_available(), reason="installed without the compiled library")
def test_the_shuttle_alone_gives_the_same_serve_on_both_step_backends() -> None:
    config = CONFIGS[1]
    a, b = (_outcome(_runner(VARIATIONS[1], config, True, step)) for step in ("c", "python"))
    assert a == b


def _study_rows(order: slice) -> list[dict]:
    """Rows of 6 scenarios of studies/hardware_mismatch.toml (every serve its own robot and
    release point), the shuttle tilted by 12 deg in each, run in ``order`` on one worker state."""
    from dataclasses import replace
    from pathlib import Path

    from badminton_twin.study import load_study
    from badminton_twin.study.scenarios import make_jobs
    from badminton_twin.study.worker import RunContext, WorkerState, run_serve

    spec = load_study(Path(__file__).resolve().parents[1] / "studies" / "hardware_mismatch.toml")
    tilted = lambda job: replace(job, params=(*job.params, ("release_tilt_deg", 12.0)))  # noqa: E731
    jobs = [tilted(job) for job in make_jobs(spec)[:6]]
    state = WorkerState(RunContext(spec.controllers, spec.task, spec.tolerances, spec.scene))
    rows = {job.index: run_serve(state, job)[0] for job in jobs[order]}
    assert state.twin.stepper.backend == (os.environ.get("BADMINTON_TWIN_STEP") or "c")
    return [rows[i] for i in sorted(rows)]


@pytest.mark.skipif(not native_guard_available(), reason="installed without the compiled library")
def test_a_studys_rows_do_not_depend_on_the_order_or_the_step_backend(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The moved fall is each scenario's own: the same rows run forwards, backwards and on the
    Python step."""
    forwards = _study_rows(slice(None))
    assert len({(r["release_offset_x_m"], r["release_offset_z_m"]) for r in forwards}) == 6
    assert _study_rows(slice(None, None, -1)) == forwards
    monkeypatch.setenv("BADMINTON_TWIN_STEP", "python")
    assert _study_rows(slice(None, None, -1)) == forwards
