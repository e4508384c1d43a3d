"""The fall before the motion, cached and shortened, gives the same serves to the last bit.

A study's worker keeps one twin and one runner; per serve it re-scales the twin's physics
(``VariationApplier``) and swaps the runner's configuration. The runner reuses its recorded
fall whenever what the fall depends on (``ServeRunner.fall_key``: start state, release, drop,
physics) is unchanged, and records a new one only up to the serve's start
(``fall_to_start``). Each serve is compared, array by array and key by key, with the same
serve on a fresh twin and a fresh runner (which records the fall on to the hit).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from badminton_twin.twin import (
    EncoderConfig,
    ModelVariation,
    ServeConfig,
    ServeRunner,
    Twin,
    VariationApplier,
    nominal_bang_bang,
)
from badminton_twin.twin.controllers import StateFeedback

SCALES = (0.9, 1.1)
VARIATIONS = [ModelVariation()] + [ModelVariation(**{key: s}) for key in ModelVariation.KEYS for s in SCALES]
CONFIGS = [
    ServeConfig(),
    ServeConfig(release_sensor_latency_s=0.0025, assumed_sensor_latency_s=0.002),  # same fall
    # same fall
    ServeConfig(drive_delay_s=0.001, encoder=EncoderConfig(counts_per_rev=4096, angle_noise_std_rad=5e-4)),
    ServeConfig(release_offset_m=(0.0005, -0.001, 0.0)),  # its own fall
]


def _same(a, b) -> None:
    ta, tb = a.trace, b.trace
    for name in ("time_s", "q", "qdot", "u_cmd", "u_applied", "phase"):
        assert np.array_equal(getattr(ta, name), getattr(tb, name)), name
    assert a.score.to_dict() == b.score.to_dict()


@pytest.mark.parametrize(
    ("feedback", "alone"),
    [(False, False), (True, False), (False, True)],
    ids=["open-loop", "feedback", "alone"],
)
def test_cached_falls_give_bit_identical_serves(feedback: bool, alone: bool) -> None:
    """``alone``: the shuttle's fall alone (a study's, ServeRunner.fall_alone), cached and fresh."""
    variations = VARIATIONS if not feedback and not alone else VARIATIONS[:3]
    twin = Twin()
    task = ServeConfig().task
    ctrl = nominal_bang_bang(twin, task)
    if feedback:  # the motion loop in Python: the controller reads the (noisy) encoder
        samples = ctrl.voltages_v.tolist()
        ctrl = StateFeedback(lambda q, qd, s=samples: 0.0, ctrl.control_dt_s, ctrl.motion_time_s)
    runner = ServeRunner(twin, CONFIGS[0])
    runner.fall_to_start = True
    runner.fall_alone = alone
    applier = VariationApplier(twin.model)
    falls = 0
    for variation in variations:
        reference = ServeRunner(Twin(variation=variation))  # its own twin; a fall for every serve
        reference.fall_alone = alone
        for config in CONFIGS:
            applier.apply(variation)
            before = runner._fall
            runner.config = config
            cached = runner.run(ctrl, np.random.default_rng(7))
            falls += runner._fall is not before
            reference.config, reference._fall = config, None
            _same(cached, reference.run(ctrl, np.random.default_rng(7)))
    # per physics: the nominal release's fall, again for the later start of the slower
    # sensor (recorded to the start only), and the offset release's; not one per serve. The
    # Python aerodynamics (BADMINTON_TWIN_STEP=python) records a fall to the hit, never only
    # to the start (ServeRunner.fall): no second fall for the later start there
    per_physics = 3 if twin.stepper.aero.compiled else 2
    assert falls == per_physics * len(variations) < len(variations) * len(CONFIGS)


def test_a_fall_recorded_to_the_start_is_extended_for_a_later_start() -> None:
    twin = Twin()
    runner = ServeRunner(twin)
    runner.fall_to_start = True
    task = runner.config.task
    slow = nominal_bang_bang(twin, task)  # long motion: early start
    fast = nominal_bang_bang(twin, replace(task, hit_velocity_rad_s=2.0))
    for ctrl in (slow, fast, slow):
        _same(runner.run(ctrl), ServeRunner(Twin()).run(ctrl))


def test_a_serve_given_no_generator_draws_as_default_rng_0() -> None:
    """``run(controller)`` draws its sensor noise from ``np.random.default_rng(0)``'s stream (a
    feedback controller reads the noisy encoder at every period), serve after serve."""
    config = ServeConfig(encoder=EncoderConfig(angle_noise_std_rad=1e-3, velocity_noise_std_rad_s=0.05))
    twin = Twin()
    profile = nominal_bang_bang(twin, config.task)
    samples = profile.voltages_v.tolist()

    def feedback() -> StateFeedback:  # the voltages depend on the readings
        return StateFeedback(
            lambda q, qd: samples[0] * (1.0 + q), profile.control_dt_s, profile.motion_time_s
        )

    runner = ServeRunner(twin, config)
    for _ in range(2):
        _same(runner.run(feedback()), runner.run(feedback(), np.random.default_rng(0)))
    assert (
        runner.run(feedback()).score.to_dict()
        != runner.run(feedback(), np.random.default_rng(1)).score.to_dict()
    )


def test_the_falls_physics_key_tells_twins_apart_as_their_fingerprint_does() -> None:
    """``ServeRunner.fall_key`` holds ``Twin.physics_key`` (the fingerprint's values, exact):
    equal for equal physics, different wherever the fingerprint differs, and it follows the
    model's arrays when they are changed in place (as ``VariationApplier`` changes them)."""
    twins = [Twin(variation=v) for v in VARIATIONS]
    nominal = Twin()
    for tw in twins:
        same = tw.physics_fingerprint() == nominal.physics_fingerprint()
        assert (tw.physics_key() == nominal.physics_key()) == same
    assert len({tw.physics_key() for tw in twins}) == len({tw.physics_fingerprint() for tw in twins}) > 1
    key = nominal.physics_key()
    nominal.model.dof_damping[0] *= 1.0 + 1e-12
    assert nominal.physics_key() != key
