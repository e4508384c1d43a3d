"""Issue 25's third release: the switching policy's sampled law (``SwitchingPolicy.period_s``),
its policy files (old ones load and act as before) and the final check's stepped candidates."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_switching import Slider  # tests/ is on sys.path (pytest's prepend import mode)
from test_switching_check import SLIDER

from badminton_twin.learn import (
    LearnError,
    SwitchingConfig,
    SwitchingPolicy,
    load_policy,
    make_env,
    save_policy,
    train_switching,
)

MIN_TIME = "badminton_twin.twin:BadmintonHitMinTime-v0"
#: A policy of a high gain (K s = 1 V per rad/s): its braking chatters between the bounds.
HIGH_GAIN = {"accel_rad_s2": 32.0, "velocity_rad_s": 2.8, "gain_per_rad_s": 5.0, "u_low": -0.2, "u_high": 0.2}


def _hit_errors(policy: SwitchingPolicy, gains: np.ndarray) -> np.ndarray:
    env = make_env(MIN_TIME)
    out = []
    for g in gains:
        obs, _ = env.reset(seed=0, options={"variation": {"drive_gain_scale": float(g)}})
        while True:
            obs, _r, term, trunc, info = env.step(np.array([policy.action(obs)]))
            if term or trunc:
                break
        out.append(info["hit_velocity_error_rad_s"])
    env.close()
    return np.array(out)


def test_the_sampled_law_hits_continuously_under_a_small_drive_mismatch() -> None:
    """On the twin, drive gains 0.95 .. 1.05 in steps of 0.01: read only at the samples, the
    high-gain policy's hit velocity jumps by more than validate's half tolerance between two
    neighbouring gains (its braking is a limit cycle of the sampled loop); with the period
    (the gain capped at 1 / (a_c h), the switch within the period) it moves by little."""
    gains = np.linspace(0.95, 1.05, 11)
    at_samples = _hit_errors(SwitchingPolicy(**HIGH_GAIN), gains)
    sampled = _hit_errors(SwitchingPolicy(**HIGH_GAIN, period_s=0.01), gains)
    assert np.max(np.abs(np.diff(at_samples))) > 0.15
    assert np.max(np.abs(np.diff(sampled))) < 0.06
    assert np.max(np.abs(sampled)) < 0.1


def test_the_switch_within_the_period_is_the_time_weighted_drive() -> None:
    """Below the curve, by less than one period's closing of the gap at 2 a_c, the command is
    the fraction of full drive before the estimated crossing; on and above it, the capped gain."""
    pol = SwitchingPolicy(
        accel_rad_s2=25.0, velocity_rad_s=3.0, gain_per_rad_s=0.5, u_low=-1.0, u_high=1.0, period_s=0.02
    )
    q = -0.1
    v_ref = pol.reference_velocity(q)
    a_h = 25.0 * 0.02
    for gap in (0.1, 0.4, 0.8):  # 2 a_c h = 1: the fraction of the period is gap / 1
        assert pol.action(np.array([q, v_ref - gap])) == pytest.approx(gap / (2 * a_h))
    assert pol.action(np.array([q, v_ref - 1.5])) == 1.0
    assert pol.action(np.array([q, v_ref + 0.5])) == pytest.approx(-0.5 * 0.5)  # K below the cap 2
    fast = SwitchingPolicy(
        accel_rad_s2=25.0, velocity_rad_s=3.0, gain_per_rad_s=9.0, u_low=-1.0, u_high=1.0, period_s=0.02
    )
    assert fast.action(np.array([q, v_ref + 0.2])) == pytest.approx(-(1 / a_h) * 0.2)  # capped


def test_a_policy_file_without_a_period_loads_and_acts_as_before(tmp_path: Path) -> None:
    """A file of an earlier release has no ``period_s``: it loads as the law at the samples, and
    a policy without a period writes the earlier file, key for key."""
    old = {"format": "badminton-twin/switching-policy", "version": 1, "control_dt_s": 0.01}
    old["policy"] = {**HIGH_GAIN, "target_angle": 0.0, "angle_index": 0, "velocity_index": 1}
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    pol = load_policy(path).policy
    assert isinstance(pol, SwitchingPolicy)
    assert pol.period_s is None
    x = np.array([-0.3, 2.0])
    s = 0.2
    assert pol.action(x) == pytest.approx(min(0.2, max(-0.2, 5.0 * s * (pol.reference_velocity(-0.3) - 2.0))))
    assert pol.to_dict() == old["policy"]
    new = SwitchingPolicy(**HIGH_GAIN, period_s=0.01)
    again = load_policy(save_policy(tmp_path / "new.json", new, control_dt_s=0.01)).policy
    assert again == new


@pytest.mark.parametrize("bad", [0.0, -0.01, 2.0, "0.01", True])
def test_a_bad_period_is_refused_in_one_line(tmp_path: Path, bad: object) -> None:
    d = {"format": "badminton-twin/switching-policy", "version": 1}
    d["policy"] = {**HIGH_GAIN, "target_angle": 0.0, "period_s": bad}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(LearnError, match="period_s") as exc:
        load_policy(path)
    assert "\n" not in str(exc.value)


def test_the_learned_policy_switches_within_the_environments_period() -> None:
    """The twin's environment tells its period (``dt``): the learned policy has it; an
    environment that does not (the Slider) gets the law at the samples; off, none."""
    env = make_env(MIN_TIME)
    assert train_switching(env, SwitchingConfig(), 10, seed=1).policy.period_s == 0.01
    assert (
        train_switching(env, SwitchingConfig(switch_within_period=False), 10, seed=1).policy.period_s is None
    )
    env.close()
    assert train_switching(Slider(), SwitchingConfig(**SLIDER), 10, seed=1).policy.period_s is None


@pytest.mark.parametrize(
    "steps", [[[0.1, 0.0]], [[0.1, 0.0, "x"]], [[0.1, float("nan"), 0.0]], "steps", [[True, 0.0, 0.0]]]
)
def test_bad_check_steps_are_refused_in_one_line(steps: object) -> None:
    with pytest.raises(LearnError, match="check_steps"):
        SwitchingConfig(check_steps=steps)  # type: ignore[arg-type]
