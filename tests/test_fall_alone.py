"""The fall of the shuttle alone (``ServeRunner.fall_alone``: studies, validation).

After the release the robot is frozen at its state then and the shuttle falls in a model of
its own (the flight's, at the twin's step). The shuttle's coordinates are the full twin's to
the last bit: the robot's rest does not reach them. The robot's rest itself wanders by about
1e-9 rad in the full twin (the soft locks' residual), and that is what the shortcut leaves
out; a serve then differs from the full fall's by what a 1e-9 rad start moves, within the
tolerances below, with the same verdicts.
"""

from __future__ import annotations

import numpy as np
import pytest

from badminton_twin.twin import ModelVariation, ServeConfig, ServeRunner, Twin, nominal_bang_bang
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
def test_the_shuttle_falls_alone_as_in_the_full_twin(config: ServeConfig, variation: ModelVariation) -> None:
    full, alone = (_runner(variation, config, a) for a in (False, True))
    ctrl = nominal_bang_bang(full.twin, config.task)
    plan = full._schedule(ctrl)
    a, b = full.fall(plan), alone.fall(plan)
    sq = full.twin.addresses.shuttle_qpos
    assert a.qpos.shape == b.qpos.shape
    np.testing.assert_array_equal(a.qpos[:, sq : sq + 7], b.qpos[:, sq : sq + 7])  # to the last bit
    r = plan.release_step
    np.testing.assert_array_equal(a.qpos[: r + 1], b.qpos[: r + 1])  # the full twin up to the release
    robot = np.ones(a.qpos.shape[1], bool)
    robot[sq : sq + 7] = False
    assert np.all(b.qpos[r + 1 :, robot] == b.qpos[r, robot])  # frozen
    wander = np.abs(a.qpos[r:, robot] - a.qpos[r, robot]).max()
    assert 0.0 < wander < 1e-7  # what the full twin's robot does meanwhile: its rest's residual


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
