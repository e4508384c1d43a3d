"""The serve scenario: timing, interception from contacts, reproducibility, bad input."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import (
    EncoderConfig,
    OpenLoopProfile,
    ServeConfig,
    ServeRunner,
    ServeTask,
    StateFeedback,
    TwinError,
)
from badminton_twin.twin.sensors import Encoder


def test_baseline_serve_intercepts_with_the_papers_motion_time(baseline_serve):
    s = baseline_serve.score
    assert s.intercepted
    # the closed-form bang-bang of the rigid, frictionless axis: a few per cent shorter than the
    # paper's 0.21 s, which friction and flex add on the real axis (tests/test_model.py)
    assert 0.95 * 0.21 <= s.motion_time_s < 0.21
    assert s.reached_hit_angle
    assert abs(s.contact_time_error_s) < 0.02
    assert s.contact_offset_m < 0.08
    assert not s.buffer_entered
    assert s.peak_abs_u_v == pytest.approx(0.2)


def test_controller_starts_at_hit_time_minus_motion_time(baseline_serve, twin):
    s = baseline_serve.score
    assert s.start_time_s == pytest.approx(s.hit_time_s - s.motion_time_s, abs=twin.timestep_s)
    tr = baseline_serve.trace
    first_motion = tr.time_s[np.argmax(tr.phase == 1)]
    assert first_motion == pytest.approx(s.start_time_s + twin.timestep_s, abs=1e-9)
    # before the start the racket rests at q0
    waiting = tr.phase == 0
    assert np.allclose(tr.q[waiting], -math.pi / 4, atol=1e-9)


def test_bang_bang_overshoots_the_hit_velocity_on_the_way(baseline_serve):
    """Figure 5: full positive then full negative voltage, the speed peaks above 3 rad/s."""
    s = baseline_serve.score
    assert s.peak_velocity_rad_s > 6.0
    assert s.hit_velocity_rad_s == pytest.approx(3.0, abs=0.3)


def test_hit_detection_comes_from_contacts_not_the_angle(runner, baseline):
    """Move the drop point 0.4 m sideways: the racket still reaches q = 0, but misses."""
    cfg = dataclasses.replace(runner.config, release_offset_m=(0.4, 0.0, 0.0))
    miss = ServeRunner(runner.twin, cfg).run(baseline)
    assert miss.score.reached_hit_angle
    assert not miss.score.intercepted
    assert miss.score.contact_time_error_s is None
    assert miss.score.shuttle_speed_after_hit_m_s is None


def test_late_start_hits_the_shuttle_lower_on_the_string_bed(runner, baseline, baseline_serve):
    delay = 0.01
    late = ServeRunner(runner.twin, dataclasses.replace(runner.config, start_delay_s=delay)).run(baseline)
    assert late.score.intercepted
    # The shuttle falls further before the racket arrives. The face is open by beta (its normal
    # n tilted up), so it closes on the falling cork at v_s sin(beta) + v_n and catches it after
    # an extra fall of v_s delay v_n / (v_s sin(beta) + v_n), v_n the face's normal speed.
    tw = runner.twin
    m = tw.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("hit_pose").id)
    mujoco.mj_kinematics(m, d)
    n = d.geom_xmat[m.geom("string_bed").id].reshape(3, 3)[:, 1]
    sin_beta = n[2]
    v_s = _fall_speed(tw, baseline_serve.score.drop_time_s)
    v_n = baseline_serve.score.racket_speed_at_contact_m_s * math.sqrt(1 - sin_beta**2)
    expected = v_s * delay * v_n / (v_s * sin_beta + v_n)
    lower = baseline_serve.score.contact_offset_vertical_m - late.score.contact_offset_vertical_m
    assert lower == pytest.approx(expected, rel=0.5)


def _fall_speed(tw, t_s: float) -> float:
    """Speed of a drag-limited fall from rest after t_s: v_t tanh(g t / v_t)."""
    vt = tw.stepper.aero.config.terminal_velocity_m_s(tw.shuttle_mass_kg())
    return vt * math.tanh(9.81 * t_s / vt)


def test_same_seed_gives_identical_serves_with_sensor_noise(runner):
    cfg = dataclasses.replace(
        runner.config,
        encoder=EncoderConfig(counts_per_rev=10000, angle_noise_std_rad=1e-3, velocity_noise_std_rad_s=0.05),
    )
    noisy = ServeRunner(runner.twin, cfg)
    ctrl = StateFeedback(lambda q, qd: 0.2 if qd < 5.0 else -0.2, 0.001, 0.22)
    a = noisy.run(ctrl, np.random.default_rng(7))
    b = noisy.run(ctrl, np.random.default_rng(7))
    c = noisy.run(ctrl, np.random.default_rng(8))
    assert np.array_equal(a.trace.qpos, b.trace.qpos)
    assert a.score == b.score
    assert not np.array_equal(a.trace.qpos, c.trace.qpos)


def test_a_serve_given_no_generator_serves_as_with_default_rng_0(runner, baseline, baseline_serve):
    """No generator: a noisy encoder draws from default_rng(0); a noise-free one draws nothing,
    so none is made (``ServeRunner.run``), and the serve is the same either way."""
    assert runner.run(baseline).score == baseline_serve.score
    cfg = dataclasses.replace(runner.config, encoder=EncoderConfig(velocity_noise_std_rad_s=0.05))
    noisy = ServeRunner(runner.twin, cfg)
    ctrl = StateFeedback(lambda q, qd: 0.2 if qd < 5.0 else -0.2, 0.001, 0.22)
    a, b = noisy.run(ctrl), noisy.run(ctrl, np.random.default_rng(0))
    assert np.array_equal(a.trace.qpos, b.trace.qpos)
    assert a.score == b.score
    assert not np.array_equal(a.trace.qpos, noisy.run(ctrl, np.random.default_rng(1)).trace.qpos)
    with pytest.raises(TwinError, match="noisy encoder needs"):
        Encoder(cfg.encoder, None, 0.001)


def test_reward_is_eq_9_sampled_every_h_from_the_start(baseline_serve):
    tr = baseline_serve.trace
    s = baseline_serve.score
    assert np.allclose(np.diff(tr.reward_time_s), 0.01)
    assert tr.reward_time_s[0] == pytest.approx(s.start_time_s)
    assert s.total_reward == pytest.approx(tr.reward.sum())
    i0 = int(np.argmin(np.abs(tr.time_s - tr.reward_time_s[0])))
    r0 = -(1.0 * (0 - tr.q[i0]) ** 2 + 10.0 * (3.0 - tr.qdot[i0]) ** 2) - 0.2 * 0.2**2
    assert tr.reward[0] == pytest.approx(r0)
    # the bang-bang reward lands where the paper's model-based one does (about -800)
    assert -1000 < s.total_reward < -600


def test_buffer_region_is_detected_and_the_racket_stopped(runner):
    back = OpenLoopProfile(np.full(300, -0.2), 0.001, motion_time_s=0.3)
    s = runner.run(back).score
    assert s.buffer_entered
    assert not s.reached_hit_angle
    assert s.measured_motion_time_s is None


def test_drive_delay_shifts_the_motion(runner, baseline, baseline_serve):
    delayed = ServeRunner(runner.twin, dataclasses.replace(runner.config, drive_delay_s=0.005)).run(baseline)
    assert delayed.score.hit_time_error_s == pytest.approx(
        baseline_serve.score.hit_time_error_s + 0.005, abs=1e-3
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"release_sensor_latency_s": -0.001}, "release_sensor_latency_s must be >= 0"),
        ({"release_time_s": float("nan")}, "release_time_s must be finite"),
        ({"follow_through_s": 0.0}, "follow_through_s must be > 0"),
        ({"release_offset_m": (0.0, 0.0)}, "3 components"),
    ],
)
def test_bad_serve_settings_are_refused(kwargs, message):
    with pytest.raises(TwinError, match=message):
        ServeConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hit_angle_rad": 0.5}, "between the buffer regions"),
        ({"start_angle_rad": 0.1}, "start angle"),
        ({"hit_velocity_rad_s": float("inf")}, "must be finite"),
    ],
)
def test_bad_targets_are_refused(kwargs, message):
    with pytest.raises(TwinError, match=message):
        ServeTask(**kwargs)


def test_motion_longer_than_the_drop_is_refused(runner):
    slow = OpenLoopProfile(np.zeros(10), 0.1, motion_time_s=1.0)
    with pytest.raises(TwinError, match="exceeds the time between the drop detection"):
        runner.run(slow)


def test_controller_period_must_fit_the_physics_step(runner):
    odd = OpenLoopProfile(np.zeros(10), 0.0015)
    with pytest.raises(TwinError, match="not a multiple"):
        runner.run(odd)


def test_non_finite_controller_output_is_reported(runner):
    bad = StateFeedback(lambda q, qd: float("nan"), 0.01, 0.25)
    with pytest.raises(TwinError, match="non-finite voltage"):
        runner.run(bad)


def _hard_hit(runner):
    """Full voltage until 8 rad/s: the racket meets the shuttle at about 4 m/s."""
    return runner.run(StateFeedback(lambda q, qd: 0.2 if qd < 8.0 else 0.0, 0.001, 0.19))


def test_string_bed_returns_the_shuttle_without_swallowing_it(runner):
    import mujoco

    res = _hard_hit(runner)
    s = res.score
    assert s.intercepted
    m = runner.twin.model
    d = mujoco.MjData(m)
    depth = 0.0
    for qp in res.trace.qpos:
        d.qpos[:] = qp
        mujoco.mj_forward(m, d)
        for i in range(d.ncon):
            depth = max(depth, -float(d.contact.dist[i]))
    assert 0.0 < depth < 0.005  # a few mm into a 6 mm string bed, not through it
    # the shuttle (5 g) leaves faster than the racket head that hit it (along the swing, +y)
    assert s.shuttle_velocity_after_hit_m_s[1] > s.racket_speed_at_contact_m_s


def test_drop_time_is_when_the_shuttle_reaches_the_hit_point(runner):
    """Racket still: the cork centre crosses the height of its place at the hit at t_h (+-0.1 ms)."""
    still = OpenLoopProfile(np.zeros(5), 0.001, motion_time_s=0.2)
    res = runner.run(still)
    tw = runner.twin
    m = tw.model
    d = mujoco.MjData(m)
    site = m.site("shuttle_cork").id
    z = []
    for qp in res.trace.qpos:
        d.qpos[:] = qp
        mujoco.mj_kinematics(m, d)
        z.append(d.site_xpos[site, 2])
    z = np.array(z)
    z_hit = tw.cork_hit_position()[2]
    i = int(np.argmax(z <= z_hit))
    t = res.trace.time_s
    t_cross = t[i - 1] + (z[i - 1] - z_hit) / (z[i - 1] - z[i]) * (t[i] - t[i - 1])
    assert t_cross == pytest.approx(res.score.hit_time_s, abs=1e-4)
    assert not res.score.intercepted


def test_serve_reward_equals_the_environments_for_the_same_motion(runner):
    from badminton_twin.twin import HitMotionEnv, bang_bang_controller

    tw = runner.twin
    prof = bang_bang_controller(tw.nominal_acceleration_rad_s2(), 0.2, -math.pi / 4, 0.0, 0.0, 3.0, 0.01)
    serve = runner.run(prof).score
    env = HitMotionEnv()
    env.reset(seed=0)
    total, k, done = 0.0, 0, False
    while not done:
        _, r, done, _, info = env.step(np.array([prof.voltage(k, 0.0, 0.0)]))
        total += r
        k += 1
    assert serve.reward_steps == k
    assert serve.total_reward == pytest.approx(total, rel=1e-4)
    assert serve.measured_motion_time_s == pytest.approx(info["motion_time_s"], abs=1e-4)


def test_reward_stops_at_the_buffer_like_the_environment(runner):
    from badminton_twin.twin import HitMotionEnv

    back = runner.run(OpenLoopProfile(np.full(300, -0.2), 0.01, motion_time_s=0.3)).score
    env = HitMotionEnv()
    env.reset(seed=0)
    k, done = 0, False
    while not done:
        _, _, done, _, info = env.step(np.array([-0.2]))
        k += 1
    assert info["buffer_entered"]
    assert back.buffer_entered
    assert back.reward_steps == k


def test_serve_reward_samples_are_the_tasks_eq_9_at_the_recorded_states(baseline_serve):
    tr = baseline_serve.trace
    task = ServeTask()
    idx = np.round((tr.reward_time_s - tr.time_s[0]) / (tr.time_s[1] - tr.time_s[0])).astype(int)
    want = [task.reward(tr.q[i], tr.qdot[i], tr.u_cmd[i]) for i in idx]
    assert np.allclose(tr.reward, want, rtol=1e-14, atol=0.0)


def test_reward_series_is_reward_terms_sample_by_sample():
    task = ServeTask()
    rng = np.random.default_rng(3)
    q, qd, u = rng.uniform(-1.0, 0.3, 50), rng.uniform(-2.0, 9.0, 50), rng.uniform(-0.5, 0.5, 50)
    s, a = task.reward_series(q, qd, u)
    for k in range(50):
        sk, ak = task.reward_terms(float(q[k]), float(qd[k]), float(u[k]))
        assert s[k] == pytest.approx(sk, rel=1e-15)
        assert a[k] == pytest.approx(ak, rel=1e-15)


def test_brake_saturates_above_its_speed_and_is_proportional_below(baseline_serve):
    from badminton_twin.twin.serve import BRAKE_SATURATION_RAD_S

    tr, s = baseline_serve.trace, baseline_serve.score
    braking = (tr.phase == 2) & (tr.u_cmd != 0.0)
    assert braking.any()
    fast = braking & (tr.qdot > BRAKE_SATURATION_RAD_S)
    slow = braking & (np.abs(tr.qdot) < BRAKE_SATURATION_RAD_S)
    assert fast.any()
    assert slow.any()
    assert np.all(tr.u_cmd[fast] == -s.drive_limit_v)
    assert np.all(np.abs(tr.u_cmd[slow]) < s.drive_limit_v)


def test_an_unstable_fall_is_reported_as_such_not_as_a_drop_time() -> None:
    """A shuttle whose joint gains energy (negative damping) cannot be simulated: the serve
    says the simulation became unstable while it fell, naming MuJoCo's warning."""
    from badminton_twin.twin import ServeRunner, Twin, TwinError

    tw = Twin()
    j = tw.model.joint("shuttle_free")
    tw.model.dof_damping[j.dofadr[0] : j.dofadr[0] + 6] = -50.0
    with pytest.raises(TwinError, match=r"unstable while the shuttle fell .*mjWARN"):
        ServeRunner(tw)


def test_the_nominal_fall_has_no_warnings(runner) -> None:
    from badminton_twin.twin import nominal_bang_bang

    res = runner.run(nominal_bang_bang(runner.twin, runner.config.task))
    assert not any(k.startswith("drop:") for k in res.score.mujoco_warnings)
    assert res.score.mujoco_warnings == {}


def test_the_score_dict_is_asdicts(baseline_serve):
    """ServeScore.to_dict skips asdict's deep copy of each number: the same dict, value for
    value and type for type, with its own lists and dicts."""
    score = baseline_serve.score
    assert score.contacts  # nested lists and dicts to copy
    assert score.landing_point_m is not None
    mine, theirs = score.to_dict(), dataclasses.asdict(score)
    assert mine == theirs
    assert [type(v) for v in mine.values()] == [type(v) for v in theirs.values()]
    assert mine["contacts"] is not score.contacts
    assert mine["contacts"][0] is not score.contacts[0]
    assert mine["landing_point_m"] is not score.landing_point_m
