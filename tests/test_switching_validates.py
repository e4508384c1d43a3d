"""Issue 25, fast enough for CI: the switching learner, on two seeds used nowhere else in the
tests, learns a serve that passes a reduced ``badminton validate``.

The budget is the learner's real one, 200 episodes (``train --algo switching``'s default, its
final check's 21 included): a twin episode costs about 3 ms, so the whole run is about a
second, and a shorter budget would test another policy than the one a user gets. What is
reduced is the validation: the nominal serve, the sweeps that failed on the learner's earlier
releases (the backward-difference velocity estimator, the drive gain, both inertias and the
velocity noise at their extremes: a policy hitting too slow or too fast fails these first)
and 60 combined-mismatch serves (the Wilson bound >= 0.9 then allows no miss) instead of
every sweep and 300. Why it predicts the full verdict: on the first two 40-seed fresh draws of
docs/learning_benchmark.md every seed that failed the full validation fails this reduced one
too (the first draw's five in the backward-difference sweep, the second draw's two in the
combined draw; the third draw had no failing seed).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from badminton_twin.learn import SwitchingConfig, make_env, save_policy, train_switching
from badminton_twin.learn.policy_io import task_record
from badminton_twin.study import ControllerSpec
from badminton_twin.study.parameters import Values
from badminton_twin.validation import ValidationSettings, validate_controller

MIN_TIME = "badminton_twin.twin:BadmintonHitMinTime-v0"
REDUCED = ValidationSettings(
    sweeps=(
        ("velocity_estimator", Values(("ideal", "backward_difference"))),
        ("drive_gain_scale", Values((0.9, 1.0, 1.1))),
        ("rotor_inertia_scale", Values((0.9, 1.1))),
        ("racket_inertia_scale", Values((0.9, 1.1))),
        ("velocity_noise_std_rad_s", Values((0.05, 0.1))),
    ),
    random_serves=60,
)


@pytest.mark.parametrize("seed", [271828, 314159])
def test_a_fresh_seed_learns_a_serve_that_validates(seed: int, tmp_path: Path) -> None:
    env = make_env(MIN_TIME)
    res = train_switching(env, SwitchingConfig(), 200, seed=seed)
    env.close()
    assert res.state.episode == 200  # every rollout counted, the final check's too
    path = save_policy(
        tmp_path / "policy.json", res.policy, control_dt_s=0.01, algorithm="switching", **task_record(env)
    )
    rep = validate_controller(
        ControllerSpec("policy", "policy", str(path)), REDUCED, workers=1, keep_worst=False
    )
    failed = [c.name for c in rep.checks if not c.passed]
    assert rep.passed, f"seed {seed}: {failed}"
    assert rep.n_serves == 1 + 2 + 3 + 2 + 2 + 2 + 60
