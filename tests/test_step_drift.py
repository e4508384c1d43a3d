"""The two backends of the physics step (twin/step/) cannot drift apart unseen.

As MuJoCo's own ``rollout_test.py`` holds its C rollout to the Python loop: 40 scenarios
drawn with one seed from the study's parameter space (the shuttle's tilt, the robot's place
on the court, every variation scale, the drop height, the hit velocity, the drive delay,
the sensor's noise and timing), each served on the C step and on the Python step (both with
the compiled aerodynamics) and compared by exact equality -- and two profiles that end the C
motion loop in its rarer ways, in a buffer and at the motion cap.

Beside it, the structure of the C motion loop's predicate: every ``ServeConfig`` field is
either honoured by the C loop or refused by the predicate (``twin/step/serve_loops.py``), so
a new field fails here until someone decides which.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from badminton_twin.study.parameters import PARAMETERS, SCALE_RANGE, nominal_parameters
from badminton_twin.study.worker import serve_config
from badminton_twin.twin import (
    EncoderConfig,
    ModelVariation,
    OpenLoopProfile,
    ServeConfig,
    ServeRunner,
    ServeTask,
    StateFeedback,
    Twin,
    TwinError,
    VariationApplier,
    nominal_bang_bang,
)
from badminton_twin.twin.model import load_model
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD
from badminton_twin.twin.step.backend import STEP_ENV, choose_step
from badminton_twin.twin.step.native import native_guard_available
from badminton_twin.twin.step.serve_loops import C_HONOURS, C_REFUSES, motion_runs_in_c

needs_c = pytest.mark.skipif(
    not native_guard_available() and not os.environ.get("BADMINTON_TWIN_REQUIRE_NATIVE"),
    reason="installed without the compiled library (or BADMINTON_TWIN_STEP=python)",
)

SEED = 20260421
N_SCENARIOS = 40
SCALES = [k for k, p in PARAMETERS.items() if k.endswith("_scale")]


def _draw(rng: np.random.Generator) -> tuple[dict, str]:
    """One scenario of the study's space (a dict of its parameters) and a controller kind.
    Half are "quiet" (no drive delay, no sensor noise), half have a delayed drive and a noisy
    encoder (the C loop's delay ring and the generator's draws, Encoder.skip)."""
    p = dict(nominal_parameters())
    for k in SCALES:  # log-uniform within 0.5x..2x (the study allows 0.01x..100x)
        p[k] = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    p["release_tilt_deg"] = float(rng.uniform(-40.0, 40.0))
    p["drop_height_m"] = float(rng.uniform(0.7, 1.6))
    p["target_hit_velocity_rad_s"] = float(rng.uniform(1.5, 8.0))
    p["robot_x_m"] = float(rng.uniform(-2.5, 2.5))
    p["robot_y_m"] = float(rng.uniform(-6.0, -1.0))
    p["robot_yaw_deg"] = float(rng.uniform(-60.0, 60.0))
    p["robot_base_height_m"] = float(rng.uniform(-0.3, 0.3))
    for axis in "xyz":
        p[f"release_offset_{axis}_m"] = float(rng.uniform(-0.01, 0.01))
    p["start_delay_s"] = float(rng.uniform(-0.01, 0.01))
    p["sensor_latency_error_s"] = float(rng.uniform(-0.001, 0.005))
    if rng.random() < 0.5:  # delayed drive, noisy encoder
        p["drive_delay_s"] = float(rng.integers(1, 6)) * 0.001
        p["angle_noise_std_rad"] = float(rng.uniform(0.0, 2e-3))
        p["velocity_noise_std_rad_s"] = float(rng.uniform(0.0, 0.05))
        p["encoder_counts_per_rev"] = int(rng.choice([0, 4096, 65536]))
        p["velocity_estimator"] = str(rng.choice(["ideal", "backward_difference"]))
    kind = str(rng.choice(["bang-bang", "bang-bang", "feedback"]))
    for key, value in p.items():  # inside the study's own bounds
        if value is not None:
            PARAMETERS[key].check(key, value)
    assert all(SCALE_RANGE[0] <= p[k] <= SCALE_RANGE[1] for k in SCALES)
    return p, kind


SCENARIOS = [_draw(rng) for rng in [np.random.default_rng(SEED)] for _ in range(N_SCENARIOS)]


class _Pair:
    """A twin on each backend (one model each, re-scaled per scenario as a study worker does)."""

    def __init__(self) -> None:
        base = load_model()
        self.nominal = Twin(copy.deepcopy(base), step="c")
        self.twins = {step: Twin(copy.deepcopy(base), step=step) for step in ("c", "python")}
        self.appliers = {step: VariationApplier(tw.model) for step, tw in self.twins.items()}


@pytest.fixture(scope="module")
def pair() -> _Pair:
    return _Pair()


def _controller(kind: str, nominal: Twin, task: ServeTask):
    profile = nominal_bang_bang(nominal, task)
    if kind == "bang-bang":
        return profile
    if kind == "feedback":  # the same voltages through a state-feedback controller (Python loop)
        samples = profile.voltages_v.tolist()
        it = iter(samples)
        return StateFeedback(lambda q, qdot: next(it, 0.0), profile.control_dt_s, profile.motion_time_s)
    limit = nominal.drive_limit_v
    if kind == "buffer":  # full reverse: the racket runs back into the lower buffer
        return OpenLoopProfile(np.full(300, -limit), nominal.timestep_s, name="reverse")
    assert kind == "cap"  # no voltage: the racket never reaches the hit angle nor a buffer
    return OpenLoopProfile(np.zeros(1), nominal.timestep_s, motion_time_s=0.3, name="idle")


def _serve(pair: _Pair, step: str, params: dict, kind: str):
    tw = pair.twins[step]
    pair.appliers[step].apply(ModelVariation.from_mapping(params))
    config = serve_config(ServeTask(), params)
    runner = ServeRunner(tw, config)
    # a fresh controller per serve (a feedback controller's samples are consumed)
    rng = np.random.default_rng(7)
    result = runner.run(_controller(kind, pair.nominal, config.task), rng)
    log = tw.contacts
    first = log.first
    contact = None if first is None else (first.time_s, first.part, first.racket_speed_m_s, *first.point_m)
    events = [(e.part, e.start_s, e.duration_s, e.impulse_N_s) for e in log.events()]
    logged = (log.substeps_taken, log.coarse_contact_steps, sorted(log.parts), log.last_time_s, contact)
    # the generator where the serve left it: the C loop's skipped readings drew as Python's did
    return result, (*logged, events, rng.bit_generator.state)


def _same(pair: _Pair, params: dict, kind: str):
    (a, log_a), (b, log_b) = (_serve(pair, step, params, kind) for step in ("c", "python"))
    assert (a.step_backend, b.step_backend) == ("c", "python")
    assert b.motion_backend == "python"
    assert log_a == log_b
    np.testing.assert_array_equal(a.trace.qpos, b.trace.qpos)
    np.testing.assert_array_equal(a.trace.qdot, b.trace.qdot)
    np.testing.assert_array_equal(a.trace.u_applied, b.trace.u_applied)
    assert json.dumps(a.score.to_dict(), sort_keys=True) == json.dumps(b.score.to_dict(), sort_keys=True)
    return a


@needs_c
@pytest.mark.parametrize("index", range(N_SCENARIOS))
def test_a_drawn_scenario_is_the_same_serve_on_both_backends(pair: _Pair, index: int) -> None:
    params, kind = SCENARIOS[index]
    a = _same(pair, params, kind)
    quiet = params["drive_delay_s"] == 0.0 and not params["angle_noise_std_rad"]
    quiet = quiet and not params["velocity_noise_std_rad_s"]
    assert a.motion_backend == ("c" if kind == "bang-bang" else "python")


def test_the_draw_covers_both_motion_loops_and_the_contact() -> None:
    """The sweep is not vacuous: open-loop serves (the C loop) quiet and with a delayed drive
    and a noisy encoder, and feedback serves (the Python loop)."""
    quiet = [p["drive_delay_s"] == 0.0 and k == "bang-bang" for p, k in SCENARIOS]
    noisy = [
        p["drive_delay_s"] > 0.0 and p["angle_noise_std_rad"] > 0.0 and k == "bang-bang" for p, k in SCENARIOS
    ]
    assert 8 <= sum(quiet) <= N_SCENARIOS - 8
    assert sum(noisy) >= 8
    assert sum(k == "feedback" for _, k in SCENARIOS) >= 5


@needs_c
@pytest.mark.parametrize("kind", ["buffer", "cap"])
def test_the_c_loop_ends_in_a_buffer_and_at_the_cap_as_python_does(pair: _Pair, kind: str) -> None:
    params = dict(nominal_parameters())
    a = _same(pair, params, kind)
    assert a.motion_backend == "c"
    q = a.trace.qpos[:, pair.nominal.addresses.hit_qpos]
    if kind == "buffer":
        assert a.score.buffer_entered
        assert q.min() <= LOWER_BUFFER_RAD[1]
    else:  # the whole cap simulated: T + 3 s (twin.serve.MAX_OVERRUN_S) and the follow-through
        assert not a.score.buffer_entered
        assert a.trace.time_s[-1] - a.trace.t_start_s >= 0.3 + 3.0


# ---------------------------------------------------------------------------- the predicate
#: A value of each refused field that the C loop does not implement (the serve must go to
#: Python): none now; a field added to C_REFUSES adds its value here.
REFUSED_VALUES: dict[str, object] = {}
#: Values of honoured fields the C loop once refused (a delay line, a noisy sensor): in C now.
ONCE_REFUSED = {
    "drive_delay_s": 0.002,
    "encoder": EncoderConfig(angle_noise_std_rad=1e-3, velocity_noise_std_rad_s=0.01, counts_per_rev=4096),
}


def test_every_serve_config_field_is_honoured_by_the_c_loop_or_refused() -> None:
    """A new ServeConfig field fails here until it is put in C_HONOURS (the C loop does what
    the Python loop does with it) or in C_REFUSES (the predicate sends such serves to Python)."""
    fields = {f.name for f in dataclasses.fields(ServeConfig)}
    assert not C_HONOURS & set(C_REFUSES), "a field both honoured and refused"
    undecided = fields - C_HONOURS - set(C_REFUSES)
    assert not undecided, f"decide for the C motion loop (twin/step/serve_loops.py): {sorted(undecided)}"
    assert not (C_HONOURS | set(C_REFUSES)) - fields, "names that are no ServeConfig field"
    assert set(REFUSED_VALUES) == set(C_REFUSES)


@needs_c
def test_the_predicate_refuses_every_refused_field(pair: _Pair) -> None:
    tw = pair.nominal
    profile = nominal_bang_bang(tw, ServeTask())
    assert motion_runs_in_c(profile, ServeConfig(), tw.stepper, False)
    assert not motion_runs_in_c(profile, ServeConfig(), tw.stepper, True)  # a contact being watched
    feedback = StateFeedback(lambda q, qdot: 0.0, 0.001, 0.1)
    assert not motion_runs_in_c(feedback, ServeConfig(), tw.stepper, False)
    for name, value in REFUSED_VALUES.items():
        config = dataclasses.replace(ServeConfig(), **{name: value})
        assert not motion_runs_in_c(profile, config, tw.stepper, False), name
    for name, value in ONCE_REFUSED.items():
        config = dataclasses.replace(ServeConfig(), **{name: value})
        assert motion_runs_in_c(profile, config, tw.stepper, False), name
    python = pair.twins["python"]
    assert not motion_runs_in_c(profile, ServeConfig(), python.stepper, False)


# ---------------------------------------------------------------------------- the switch
def test_the_rule_of_the_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    """An explicit choice, else BADMINTON_TWIN_STEP, else automatic (C where it can run)."""
    monkeypatch.delenv(STEP_ENV, raising=False)
    ok = {"library": True, "compiled_aero": True, "euler_type": True}
    assert choose_step(None, **ok) == "c"
    assert choose_step(None, **{**ok, "library": False}) == "python"
    assert choose_step(None, **{**ok, "compiled_aero": False}) == "python"
    assert choose_step("python", **ok) == "python"
    monkeypatch.setenv(STEP_ENV, "python")
    assert choose_step(None, **ok) == "python"
    assert choose_step("c", **ok) == "c"  # the caller's choice first
    monkeypatch.setenv(STEP_ENV, "c")
    with pytest.raises(
        TwinError, match=r"^BADMINTON_TWIN_STEP=c: the compiled step is not installed: reinstall"
    ):
        choose_step(None, **{**ok, "library": False})
    with pytest.raises(TwinError, match="carries no compiled aerodynamics"):
        choose_step(None, **{**ok, "compiled_aero": False})
    monkeypatch.setenv(STEP_ENV, "fortran")
    with pytest.raises(TwinError, match=r"^BADMINTON_TWIN_STEP='fortran': expected 'c' or 'python'"):
        choose_step(None, **ok)


def _serve_json(env_value: str | None) -> subprocess.CompletedProcess[str]:
    """``badminton serve --json`` in a fresh process; ``env_value`` None: this process's switch."""
    env = dict(os.environ)
    if env_value is not None:
        env[STEP_ENV] = env_value
    code = "import sys; from badminton_twin.cli import main; sys.exit(main(['serve', '--json']))"
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300, check=False
    )


@pytest.mark.parametrize("value", [None, "python", "fortran"])
def test_serve_json_reports_the_backends_the_switch_chose(value: str | None) -> None:
    """``serve --json``: the step and the motion loop that ran; ``=python`` is the twin of an
    install without the library (no aerodynamics plugin); a bad value is one line, exit 2."""
    import json

    proc = _serve_json(value)
    if value == "fortran":
        assert proc.returncode == 2
        assert proc.stderr.strip().count("\n") == 0
        assert "BADMINTON_TWIN_STEP='fortran'" in proc.stderr
        return
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    expected = "c" if value is None and native_guard_available() else "python"
    assert (out["step_backend"], out["motion_backend"]) == (expected, expected)


@needs_c
def test_the_c_loop_hands_its_log_back_before_it_fills_as_python_logs(pair: _Pair) -> None:
    """With 32 contact substeps a step may close 64 contacts, the C loop's whole log
    (MAX_CLOSED): it hands the log back to Python after every step that closed one, and the
    serve is still the Python step's to the last bit (a delayed drive and a noisy encoder too)."""
    params = dict(nominal_parameters())
    params.update(drive_delay_s=0.002, angle_noise_std_rad=1e-3, encoder_counts_per_rev=4096)
    config = serve_config(ServeTask(), params)
    out = []
    for step in ("c", "python"):
        tw = Twin(contact_substeps=32, step=step)
        rng = np.random.default_rng(5)
        res = ServeRunner(tw, config).run(nominal_bang_bang(tw, config.task), rng)
        events = [(e.part, e.start_s, e.duration_s, e.impulse_N_s) for e in tw.contacts.events()]
        out.append((res, events, tw.contacts.substeps_taken, rng.bit_generator.state))
    (a, ev_a, sub_a, rng_a), (b, ev_b, sub_b, rng_b) = out
    assert a.motion_backend == "c"
    assert len(ev_a) >= 2  # contacts closed while the C loop ran
    assert (ev_a, sub_a, rng_a) == (ev_b, sub_b, rng_b)
    np.testing.assert_array_equal(a.trace.qpos, b.trace.qpos)
    assert a.score.to_dict() == b.score.to_dict()


# ---------------------------------------------------------------------------- the free flight
@needs_c
def test_the_free_flight_is_the_same_on_both_backends() -> None:
    """FreeFlight.fly in C (twin/step/flight_loop.c, stopping where Python looks) against its
    Python loop: 240 launches drawn with one seed (tumbling, any court placement, towards the
    net and away, cut short by a short time-out), every sample, every outcome and the flight
    model's state after it equal to the last bit; the draw reaches the floor, the net and the
    time-out."""
    from dataclasses import fields

    from badminton_twin.twin.court import CourtPlacement
    from badminton_twin.twin.flight import FreeFlight

    tw = Twin(step="c")
    flights = {step: FreeFlight(tw.model, tw.stepper.aero.config, step=step) for step in ("c", "python")}
    assert {step: f.backend for step, f in flights.items()} == {"c": "c", "python": "python"}
    rng = np.random.default_rng(SEED)
    ends = set()
    for _ in range(240):
        placement = CourtPlacement(
            robot_x_m=rng.uniform(-2.0, 2.0),
            robot_y_m=rng.uniform(-6.0, -0.5),
            robot_yaw_deg=rng.uniform(-60, 60),
        )
        quat = rng.normal(size=4)
        qpos = np.array([0.0, 0.0, rng.uniform(0.3, 2.5), *(quat / np.linalg.norm(quat))])
        qvel = np.array([*rng.normal(0.0, 5.0, 3), *rng.normal(0.0, 20.0, 3)])
        qvel[1] = 2.0 * abs(qvel[1])  # mostly towards the net
        max_s = float(rng.choice([0.25, 10.0]))
        a, b = (f.fly(qpos, qvel, placement, max_flight_s=max_s) for f in flights.values())
        for field in fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y)
            else:
                assert x == y, field.name
        fc, fp = flights["c"].data, flights["python"].data
        np.testing.assert_array_equal(fc.qpos, fp.qpos)
        np.testing.assert_array_equal(fc.qvel, fp.qvel)
        ends.add("net" if a.hit_net else "floor" if a.landed else "timeout")
    assert ends == {"net", "floor", "timeout"}


def test_the_free_flight_follows_the_rule_of_the_backend() -> None:
    """A serve's flight flies on its twin's step backend; C where the model has no compiled
    aerodynamics is refused by name."""
    from badminton_twin.twin.flight import FreeFlight

    python = Twin(aero_plugin=False, step="python")
    assert FreeFlight(python.model).backend == "python"
    assert ServeRunner(python).free_flight.backend == "python"
    with pytest.raises(TwinError, match=r"^step='c': "):
        FreeFlight(python.model, step="c")
    if native_guard_available():
        assert ServeRunner(Twin(step="c")).free_flight.backend == "c"
        assert ServeRunner(Twin(step="python")).free_flight.backend == "python"
