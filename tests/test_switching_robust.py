"""The switching learner's perturbed exploration (learn/switching_explore.py): seeded, what its
settings say, the mean's episode untouched, bad settings refused, old checkpoints still load."""

from __future__ import annotations

import dataclasses
import itertools
from typing import ClassVar

import numpy as np
import pytest
from test_switching import Slider  # tests/ is on sys.path (pytest's prepend import mode)

from badminton_twin.learn import (
    LearnError,
    SwitchingConfig,
    SwitchingPolicy,
    evaluate_deterministic,
    load_switching_checkpoint,
    save_switching_checkpoint,
    train_switching,
)
from badminton_twin.learn.switching_explore import Perturbation, exploring_actor

SLIDER = {"target_angle": 0.5, "initial_accel_rad_s2": 3.0, "initial_velocity_rad_s": 0.5}


class Recording(SwitchingPolicy):
    """A switching policy that notes the velocity it is shown."""

    seen: ClassVar[list[float]] = []

    def action(self, obs: np.ndarray) -> float:
        self.seen.append(float(obs[self.velocity_index]))
        return super().action(obs)


def _policy(cls: type[SwitchingPolicy] = SwitchingPolicy) -> SwitchingPolicy:
    return cls(accel_rad_s2=3.0, velocity_rad_s=1.0, gain_per_rad_s=2.0, u_low=-1.0, u_high=1.0)


def test_a_perturbed_run_is_a_function_of_its_seed() -> None:
    cfg = SwitchingConfig(**SLIDER)
    assert cfg.action_gain_spread > 0
    assert cfg.velocity_lag_steps > 0
    a = train_switching(Slider(), cfg, 40, seed=5)
    b = train_switching(Slider(), cfg, 40, seed=5)
    assert a.state.candidates == b.state.candidates
    assert a.state.returns == b.state.returns
    for key in a.state.history:
        np.testing.assert_array_equal(a.state.history[key], b.state.history[key])
    c = train_switching(Slider(), cfg, 40, seed=6)
    assert c.state.returns != a.state.returns


def test_the_gain_only_weakens_the_command_once_per_episode() -> None:
    pol = _policy()
    d = 0.3
    obs = [np.array([q, v]) for q, v in ((-1.0, 0.0), (-0.5, 2.0), (0.0, 1.5), (0.3, 0.2))]
    gains = set()
    for key in range(6):
        act = exploring_actor(pol, Perturbation(action_gain_spread=d), seed=1, key=key)
        ratios = [act(o) / pol.action(o) for o in obs if abs(pol.action(o)) > 1e-9]
        assert np.ptp(ratios) < 1e-12  # one gain for the whole episode
        assert 1.0 - d <= ratios[0] <= 1.0  # a weaker drive (a stronger one cannot be emulated)
        gains.add(round(ratios[0], 12))
    assert len(gains) == 6  # each key its own draw
    # strata: stratum j of m weakens by a fraction within [j/m, (j+1)/m] of d
    for j in range(3):
        act = exploring_actor(pol, Perturbation(action_gain_spread=d), seed=1, key=7, stratum=(j, 3))
        g = act(obs[0]) / pol.action(obs[0])
        assert 1.0 - d * (j + 1) / 3 <= g <= 1.0 - d * j / 3


def test_the_velocity_lag_reads_between_this_and_the_last_velocity() -> None:
    pol = _policy(Recording)
    act = exploring_actor(pol, Perturbation(velocity_lag_steps=1.0), seed=3, key=0)
    true = [0.0, 1.0, 3.0, 2.0, 2.5]
    Recording.seen.clear()
    for v in true:
        act(np.array([-0.5, v]))
    read = Recording.seen
    assert read[0] == true[0]
    lags = [(true[k] - read[k]) / (true[k] - true[k - 1]) for k in range(1, len(true))]
    assert all(0.0 <= lam <= 1.0 for lam in lags)
    assert np.ptp(lags) < 1e-12  # one lag for the episode
    assert lags[0] > 0


def test_without_perturbations_the_exploring_actor_is_the_policy() -> None:
    pol = _policy()
    act = exploring_actor(pol, Perturbation(), seed=0, key=0)
    for o in (np.array([-1.0, 0.0]), np.array([0.2, 3.0])):
        assert act(o) == pol.action(o)


def test_the_learned_policy_episodes_are_unperturbed() -> None:
    cfg = SwitchingConfig(**SLIDER, popsize=4)
    res = train_switching(Slider(), cfg, 60, seed=2)
    st = res.state
    means = [i for i, kind in enumerate(st.kinds) if kind == 1.0]
    assert len(means) >= 3
    for i in means:
        pol = SwitchingPolicy.from_search(
            np.array(st.candidates[i]), u_low=-1.0, u_high=1.0, target_angle=0.5
        )
        assert evaluate_deterministic(Slider(), pol, 200).total_reward == st.returns[i]
    # a candidate's exploring episodes are perturbed: its strata differ in return
    explore = [i for i, kind in enumerate(st.kinds) if kind == 0.0]
    pairs = [(a, b) for a, b in itertools.pairwise(explore) if st.candidates[a] == st.candidates[b]]
    assert pairs
    assert any(st.returns[a] != st.returns[b] for a, b in pairs)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("action_gain_spread", -0.1),
        ("action_gain_spread", 1.0),
        ("action_gain_spread", float("nan")),
        ("velocity_lag_steps", -0.5),
        ("velocity_lag_steps", float("inf")),
        ("velocity_noise_rad_s", -0.01),
        ("episodes_per_candidate", 0),
        ("episodes_per_candidate", 1.5),
        ("draw_scope", "sometimes"),
        ("worst_stratum", "yes"),
        ("mean_learning_rate", 0.0),
        ("mean_learning_rate", 1.5),
    ],
)
def test_bad_perturbation_settings_are_refused_in_one_line(field: str, value: object) -> None:
    with pytest.raises(LearnError) as err:
        SwitchingConfig(**{field: value})
    assert field in str(err.value)
    assert "\n" not in str(err.value)


def test_a_checkpoint_without_the_new_fields_loads_and_resumes_as_its_run(tmp_path) -> None:
    """A checkpoint of an earlier release has no perturbation fields: it loads with the values
    its run had (no perturbation), and its resumed run is its uninterrupted run."""
    new = {f.name for f in dataclasses.fields(SwitchingConfig)} - {
        "initial_accel_rad_s2",
        "initial_velocity_rad_s",
        "initial_gain_per_rad_s",
        "initial_step",
        "popsize",
        "target_angle",
        "angle_index",
        "velocity_index",
        "action_noise",
        "max_episode_steps",
    }
    old = {k: v for k, v in SwitchingConfig(**SLIDER, popsize=4).to_dict().items() if k not in new}
    legacy = SwitchingConfig.from_dict(old)
    assert (
        Perturbation(
            action_gain_spread=legacy.action_gain_spread,
            velocity_noise_rad_s=legacy.velocity_noise_rad_s,
            velocity_lag_steps=legacy.velocity_lag_steps,
        )
        == Perturbation()
    )  # the earlier release perturbed nothing but the action noise
    full = train_switching(Slider(), legacy, 30, seed=4)
    ckpt = tmp_path / "old.npz"

    class Stop(Exception):
        pass

    def crash(st, row):
        if st.episode == 13:
            save_switching_checkpoint(ckpt, st, config=old)
            raise Stop

    with pytest.raises(Stop):
        train_switching(Slider(), legacy, 30, seed=4, callback=crash)
    state, meta = load_switching_checkpoint(ckpt)
    config = SwitchingConfig.from_dict(meta["config"])
    assert config == legacy
    resumed = train_switching(Slider(), config, 30, state=state)
    assert resumed.policy == full.policy
    assert resumed.state.returns == full.state.returns
    # a run of today's defaults differs from it: the defaults do perturb
    today = train_switching(Slider(), SwitchingConfig(**SLIDER, popsize=4), 30, seed=4)
    assert today.state.returns != full.state.returns
