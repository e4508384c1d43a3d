"""Issue 25's parts of the switching learner: the split strata, the hit-velocity margin, the final
check that picks the returned policy, exact resume through the check, and the perturbation
wrapper other learners (mNAC) explore with."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from test_switching import Slider  # tests/ is on sys.path (pytest's prepend import mode)

from badminton_twin.learn import (
    LearnError,
    SwitchingConfig,
    load_switching_checkpoint,
    save_switching_checkpoint,
    train_switching,
)
from badminton_twin.learn.perturbed_env import PerturbedEnv, with_switching_perturbations
from badminton_twin.learn.switching import CHECK, MEAN
from badminton_twin.learn.switching_explore import Perturbation, stratum_conditions

SLIDER = {"target_angle": 0.5, "initial_accel_rad_s2": 3.0, "initial_velocity_rad_s": 0.5, "popsize": 4}


class ErrSlider(Slider):
    """The slider, also reporting its hit velocity error as the twin's environment does."""

    def step(self, action):
        obs, r, term, trunc, info = super().step(action)
        if "hit_velocity_rad_s" in info:
            info = {**info, "hit_velocity_error_rad_s": info["hit_velocity_rad_s"] - 1.0}
        return obs, r, term, trunc, info


def test_split_strata_lag_at_full_drive_or_weaken_without_lag() -> None:
    p = Perturbation(action_gain_spread=0.2, velocity_lag_steps=0.8, layout="split")
    for key in range(20):
        rng = np.random.default_rng(key)
        g, lam = stratum_conditions(p, (0, 2), rng)
        assert g == 1.0
        assert lam == 0.8
        g, lam = stratum_conditions(p, (1, 2), rng)
        assert lam == 0.0
        assert 0.8 <= g <= 0.9


def test_crossed_strata_are_the_first_releases_draws() -> None:
    p = Perturbation(action_gain_spread=0.15, velocity_lag_steps=0.5)
    u = np.random.default_rng(3).uniform(size=2)
    g, lam = stratum_conditions(p, (1, 2), np.random.default_rng(3))
    assert g == pytest.approx(1 - 0.15 * (1 + u[0]) / 2)
    assert lam == pytest.approx(0.5 * (0 + u[1]) / 2)


def test_the_check_spends_the_last_episodes_and_returns_a_checked_mean() -> None:
    cfg = SwitchingConfig(**SLIDER, check_episodes=6, final_check="pair")
    res = train_switching(Slider(), cfg, 60, seed=3)
    st = res.state
    assert st.episode == 60  # every rollout counted, the check's too
    assert st.kinds[-6:] == [CHECK] * 6
    assert CHECK not in st.kinds[:-6]
    assert st.kinds[st.policy_index] == MEAN
    checked = {tuple(st.candidates[k]) for k in range(54, 60)}
    assert tuple(st.candidates[st.policy_index]) in checked  # the learned policy is one it checked
    assert len(checked) <= 2
    h = st.history
    assert h["policy_motion_time_s"][-1] == h["motion_time_s"][st.policy_index]
    # without a check the learned policy is the last mean, as in the first releases
    plain = train_switching(Slider(), SwitchingConfig(**SLIDER, check_episodes=0), 60, seed=3).state
    assert plain.policy_index == max(k for k, kind in enumerate(plain.kinds) if kind == MEAN)


def test_the_check_prefers_the_policy_whose_worst_episode_scores_best() -> None:
    """Re-derive the choice from the logged episodes: the mean whose minimum over its own
    evaluation and its check episodes is the larger wins."""
    cfg = SwitchingConfig(**SLIDER, check_episodes=4, hit_margin_weight=0.0, final_check="pair")
    st = train_switching(Slider(), cfg, 50, seed=8).state
    first = 46
    means = [k for k in range(first) if st.kinds[k] == MEAN]
    worst = {}
    for k in {means[-1], st.policy_index}:
        rows = [i for i in range(first, 50) if st.candidates[i] == st.candidates[k]]
        worst[k] = min([st.returns[k]] + [st.returns[i] for i in rows])
    assert worst[st.policy_index] == max(worst.values())


def test_the_margin_scores_a_miss_beyond_it_lower() -> None:
    """w_v (|e| - m_v)^2 off the exploring episodes' scores: the same run without the margin
    differs, and with a zero weight the margin changes nothing."""
    base = {**SLIDER, "check_episodes": 0}
    a = train_switching(ErrSlider(), SwitchingConfig(**base, hit_margin_weight=0.0), 40, seed=1).state
    b = train_switching(ErrSlider(), SwitchingConfig(**base, hit_margin_weight=1e4), 40, seed=1).state
    c = train_switching(Slider(), SwitchingConfig(**base, hit_margin_weight=0.0), 40, seed=1).state
    assert a.returns == c.returns  # no weight: the error reported or not, the same run
    assert a.candidates[:8] == b.candidates[:8]  # the first generation is drawn before any score
    assert a.candidates != b.candidates  # its scores differ, so the search goes elsewhere
    e = np.array(b.hit_errors)
    assert np.isfinite(e).any()
    np.testing.assert_allclose(
        np.array(b.history["hit_velocity_rad_s"])[np.isfinite(e)] - 1.0, e[np.isfinite(e)]
    )


@pytest.mark.parametrize("final_check", ["pair", "shifted"])
def test_a_run_interrupted_in_its_check_resumes_to_the_uninterrupted_result(tmp_path, final_check) -> None:
    C = 6 if final_check == "pair" else 9
    cfg = SwitchingConfig(**SLIDER, check_episodes=C, final_check=final_check)
    full = train_switching(ErrSlider(), cfg, 50, seed=11)
    ckpt = tmp_path / "c.npz"

    class Stop(Exception):
        pass

    def crash(st, row):
        if st.episode == 47:  # inside the check (episodes 50 - C .. 49)
            save_switching_checkpoint(ckpt, st, config=cfg.to_dict())
            raise Stop

    with pytest.raises(Stop):
        train_switching(ErrSlider(), cfg, 50, seed=11, callback=crash)
    state, meta = load_switching_checkpoint(ckpt)
    assert state.hit_errors == full.state.hit_errors[:47]
    resumed = train_switching(ErrSlider(), SwitchingConfig.from_dict(meta["config"]), 50, state=state)
    assert resumed.policy == full.policy
    assert resumed.state.policy_index == full.state.policy_index
    assert resumed.state.candidates == full.state.candidates
    for k in full.state.history:
        np.testing.assert_array_equal(resumed.state.history[k], full.state.history[k])
    # a finished run extended: its check's episodes are spent, the search goes on, a new check
    # ends the longer budget; and the extension replays exactly on resume
    done = tmp_path / "done.npz"
    save_switching_checkpoint(done, full.state, config=cfg.to_dict())
    longer = train_switching(ErrSlider(), cfg, 80, state=load_switching_checkpoint(done)[0])
    assert longer.state.episode == 80
    assert longer.state.candidates[:50] == full.state.candidates
    assert longer.state.kinds[-C:] == [CHECK] * C
    assert MEAN in longer.state.kinds[50 : 80 - C]  # the search went on after the first check
    again = train_switching(ErrSlider(), cfg, 80, state=load_switching_checkpoint(done)[0])
    assert again.state.returns == longer.state.returns
    with pytest.raises(LearnError, match="extended by at least"):
        train_switching(ErrSlider(), cfg, 52, state=load_switching_checkpoint(done)[0])


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("check_episodes", 3),
        ("check_episodes", -2),
        ("check_episodes", 42),  # with the pair check (even, in [2, 40])
        ("check_episodes", 63),
        ("check_margin_rad_s", -0.1),
        ("check_shift_rad_s", float("inf")),
        ("final_check", "triple"),
        ("hit_margin_rad_s", -0.1),
        ("hit_margin_weight", float("nan")),
        ("strata_layout", "diagonal"),
    ],
)
def test_bad_settings_of_the_check_and_margin_are_refused_in_one_line(field: str, value: object) -> None:
    kw = {"final_check": "pair"} if (field, value) == ("check_episodes", 42) else {}
    with pytest.raises(LearnError) as err:
        SwitchingConfig(**{field: value, **kw})
    assert field in str(err.value)
    assert "\n" not in str(err.value)


def test_the_wrapper_perturbs_by_the_reset_seed() -> None:
    p = Perturbation(action_gain_spread=0.3, velocity_lag_steps=1.0, layout="split")
    env = PerturbedEnv(Slider(), p, strata=2)
    seen = {}
    for seed in (4, 5, 4):
        _, info = env.reset(seed=seed)
        seen.setdefault(seed, []).append((info["perturbation_gain"], info["perturbation_lag_steps"]))
    assert seen[4][0] == seen[4][1]  # a function of the reset seed: a resumed run replays it
    g4, lag4 = seen[4][0]
    g5, lag5 = seen[5][0]
    assert (g4, lag5) == (1.0, 0.0)  # even seed: the lagging stratum; odd: the weakened one
    assert lag4 == 1.0
    assert 0.7 <= g5 <= 0.85
    # the weakened stratum scales the command the plant receives
    env.reset(seed=5)
    x0 = env.unwrapped.x.copy()
    env.step(np.array([1.0]))
    v = env.unwrapped.x[1] - x0[1]
    assert v == pytest.approx(Slider.ACCEL * g5 * Slider.H)
    with pytest.raises(LearnError, match="reset seed"):
        env.reset()


def test_the_wrapper_uses_the_switching_learners_settings() -> None:
    env = with_switching_perturbations(gym.make("badminton_twin.twin:BadmintonHitMinTime-v0"))
    c = SwitchingConfig()
    assert env.p.velocity_lag_steps == c.velocity_lag_steps
    assert env.p.layout == c.strata_layout
    assert env.m == c.episodes_per_candidate
    _, info = env.reset(seed=2)
    assert math.isfinite(info["perturbation_lag_steps"])
    env.close()
