"""The calibration's replay (twin/replay.py) on its compiled loop, held to the Python loop.

A random sweep, as MuJoCo's own rollout_test.py does: the compiled loop
(twin/step/replay_loop.c), with and without the correction, must give the angle of the
Python loop to the last bit; that loop must do the arithmetic this file writes out; and the
hit axis without its geoms, sites, cameras and lights must move as the one with them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import ModelVariation
from badminton_twin.twin.errors import TwinError
from badminton_twin.twin.experiment import HitAxis, reduced_spec
from badminton_twin.twin.replay import (
    REPLAY_FILTER_S,
    _corrected_loop,
    _corrected_loop_python,
    compiled_replay,
    drive_commands,
    replay_input,
)
from badminton_twin.twin.step.backend import STEP_ENV, choose_replay
from badminton_twin.twin.variation import VariationApplier


@dataclass
class Case:
    sub: int  #: physics steps per sample
    u: np.ndarray  #: the logged command
    delay: float  #: drive delay (steps)
    variation: ModelVariation
    start: tuple[float, float]  #: (q, qdot)
    q_meas: np.ndarray

    @property
    def sample_time_s(self) -> float:
        return self.sub * 0.001


def _case(rng: np.random.Generator) -> Case:
    n = int(rng.integers(2, 300))
    return Case(
        sub=int(rng.choice([1, 2, 5])),
        u=rng.normal(0.0, 0.3, n) * (rng.uniform(size=n) < 0.7),  # zeros among them
        delay=float(rng.choice([0.0, float(rng.integers(1, 4)), float(rng.uniform(0.0, 3.0))])),
        variation=ModelVariation(
            **{k: float(rng.uniform(0.7, 1.3)) for k in ModelVariation.KEYS if k != "bearing_friction_scale"}
        ),
        start=(float(rng.uniform(-1.2, 0.5)), float(rng.normal(0.0, 0.5))),
        q_meas=float(rng.uniform(-1.0, 0.3)) + np.cumsum(rng.normal(0.0, 1e-3, n)),
    )


def _reference_loop(axis: HitAxis, c: Case, gains: tuple[float, float], dt_sample: float) -> np.ndarray:
    """The corrected replay written out plainly: numpy scalars, the data's arrays indexed."""
    m, d = axis.model, axis.data
    applied = drive_commands(c.u, c.sub, c.delay)
    alpha = dt_sample / (REPLAY_FILTER_S + dt_sample)
    q = np.empty(c.u.size)
    ef, i = 0.0, 0
    for k in range(q.size):
        q[k] = d.qpos[axis.hit_qpos]
        ef_new = ef + alpha * (q[k] - c.q_meas[k] - ef)
        corr = -gains[0] * ef_new - gains[1] * (ef_new - ef) / dt_sample
        ef = ef_new
        for _ in range(c.sub):
            d.ctrl[axis.ctrl_hit] = applied[i] + corr
            mujoco.mj_step(m, d)
            i += 1
    return q


@pytest.mark.parametrize("seed", range(3))
def test_corrected_loop_does_the_written_arithmetic(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    axis = HitAxis()
    applier = VariationApplier(axis.model)
    gains = (float(rng.uniform(0.005, 0.05)), float(rng.uniform(0.005, 0.05)))
    for _ in range(3):
        c = _case(rng)
        applier.apply(c.variation)
        dt_sample = c.sample_time_s
        axis.prepare(*c.start)
        ref = _reference_loop(axis, c, gains, dt_sample)
        q = replay_input(
            axis,
            c.u,
            c.q_meas,
            dt_sample,
            start_velocity_rad_s=c.start[1],
            drive_delay_steps=c.delay,
            gains=gains,
            start_angle_rad=c.start[0],
        )
        np.testing.assert_array_equal(q, ref)


@pytest.mark.skipif(
    compiled_replay() is None and os.environ.get("BADMINTON_TWIN_REQUIRE_NATIVE") != "1",
    reason="installed without the compiled replay loop, or BADMINTON_TWIN_STEP=python",
)
@pytest.mark.parametrize("seed", range(6))
def test_compiled_loop_is_the_python_loop_to_the_last_bit(seed: int) -> None:
    assert compiled_replay() is not None, "BADMINTON_TWIN_REQUIRE_NATIVE=1: the compiled replay loop must run"
    rng = np.random.default_rng(200 + seed)
    axis = HitAxis()
    applier = VariationApplier(axis.model)
    for j in range(4):
        c = _case(rng)
        gains = (0.0, 0.0) if j % 2 else (float(rng.uniform(0.0, 0.05)), float(rng.uniform(0.0, 0.05)))
        applier.apply(c.variation)
        applied = drive_commands(c.u, c.sub, c.delay)
        axis.prepare(*c.start)
        ref = _corrected_loop_python(axis, applied, c.q_meas, c.sample_time_s, c.sub, gains)
        axis.prepare(*c.start)
        fast = _corrected_loop(axis, applied, c.q_meas, c.sample_time_s, c.sub, gains)
        assert np.ptp(ref) > 0.0
        np.testing.assert_array_equal(fast, ref)


def test_hit_axis_without_its_geoms_moves_as_with_them() -> None:
    rng = np.random.default_rng(7)
    bare = HitAxis()
    full = HitAxis()
    full.model = reduced_spec().compile()
    full.data = mujoco.MjData(full.model)
    assert bare.model.ngeom == 0 < full.model.ngeom
    u = np.repeat(rng.uniform(-0.4, 0.4, 30), 100)  # 3 s of random voltage steps
    q_meas = np.full(u.size, -0.4)
    for gains in ((0.0, 0.0), (0.015, 0.011)):
        a, b = (
            replay_input(axis, u, q_meas, 0.001, drive_delay_steps=1.5, gains=gains, start_velocity_rad_s=0.1)
            for axis in (bare, full)
        )
        assert np.ptp(a) > 0.05
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12)


def test_the_replay_backend_follows_the_step_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(STEP_ENV, raising=False)
    assert choose_replay(True) == "c"
    assert choose_replay(False) == "python"
    monkeypatch.setenv(STEP_ENV, "python")
    assert choose_replay(True) == "python"
    monkeypatch.setenv(STEP_ENV, "c")
    assert choose_replay(True) == "c"
    with pytest.raises(TwinError, match="compiled replay loop is not installed"):
        choose_replay(False)


@pytest.mark.skipif(compiled_replay() is None, reason="the compiled replay loop is not running here")
def test_the_compiled_loop_puts_mujocos_clock_back():
    """replay_loop.c swaps MuJoCo's process-global profiling clock (mjcb_time, which the Python
    bindings install) for a zero clock while it runs: after a replay, and after a refused call,
    the bindings' clock is back, and an axis stepped from Python times its steps again."""
    import ctypes
    from pathlib import Path

    lib_path = Path(mujoco.__file__).parent / f"libmujoco.so.{mujoco.__version__}"
    if not lib_path.is_file():
        pytest.skip("MuJoCo's library is not where this test looks for it")
    clock = ctypes.c_void_p.in_dll(ctypes.CDLL(lib_path), "mjcb_time")
    before = clock.value
    assert before is not None  # the bindings' clock: otherwise this test would prove nothing
    axis = HitAxis()
    u = np.repeat(np.random.default_rng(3).uniform(-0.3, 0.3, 10), 50)
    replay_input(axis, u, np.full(u.size, -0.4), 0.001, gains=(0.015, 0.011))
    assert clock.value == before
    with pytest.raises(ValueError, match="out must match q_meas"):
        compiled_replay().corrected(
            axis.model._address,
            axis.data._address,
            0,
            0,
            np.zeros(3),
            np.zeros(4),
            np.empty(4),
            1,
            0.1,
            0,
            0,
            1e-3,
        )
    assert clock.value == before
    timer = axis.data.timer[mujoco.mjtTimer.mjTIMER_STEP]
    spent = timer.duration
    mujoco.mj_step(axis.model, axis.data, nstep=20)
    assert timer.duration > spent
