"""The MPC's compiled solve (control/mpc_solve.c) held to its numpy reference by random sweeps.

The two solvers do the same steps in a different summation order, so they agree to
round-off, not to the bit: the sweeps bound the difference of the inputs (1e-9 V against
a 0.2 V bound) and require the same branch (tail kept, exact, soft) and the same fallback
mode on every problem, as MuJoCo's rollout_test.py holds its rollout to mj_step.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from test_mpc import flexible_model, run_on_plant  # tests/ is on sys.path (pytest's prepend import mode)

from badminton_twin.control.errors import ControlError
from badminton_twin.control.kalman import KalmanFilter
from badminton_twin.control.mpc import MpcConfig, MpcController, mpc_for_model
from badminton_twin.control.mpc_solver import (
    SOLVER_ENV,
    NativeFilter,
    NativeSolver,
    PythonSolver,
    choose_solver,
    native_rows,
)
from badminton_twin.control.planner import PlanSpec
from badminton_twin.twin import EncoderConfig, ModelVariation, ServeConfig, ServeRunner, Twin

if native_rows() == 0 and not os.environ.get("BADMINTON_TWIN_REQUIRE_NATIVE"):  # .ci/run sets it
    pytest.skip("installed without the compiled MPC solve (no C compiler?)", allow_module_level=True)

#: Inputs of the two solvers agree to this (V; the bound is 0.2 V).
U_TOL_V = 1e-9


def pair(mpc: MpcController) -> tuple[PythonSolver, NativeSolver]:
    """The numpy and the C solver of ``mpc``'s remaining problem, each with its own state."""
    s = mpc.solver
    kw = {
        "limit_v": s.limit_v,
        "offset_v": s.offset_v,
        "hard_max_iter": s.hard_max_iter,
        "soft_max_iter": s.soft_max_iter,
    }
    args = (s.gen_rev, s.free, s.cum, s.y_t, s.soft)
    return PythonSolver(*args, **kw), NativeSolver(*args, **kw)


def sweep(
    mpc: MpcController, rng: np.random.Generator, cases: int, c: NativeSolver | None = None
) -> dict[str, int]:
    """Random remaining problems (states near the serve's path and far from it, every horizon
    from 1 to n_max, cold and warm starts, tails) solved by both solvers (``c``: another C
    solver in place of the mirror); returns the branch counts. Fails on any disagreement."""
    py, mirror = pair(mpc)
    c = mirror if c is None else c
    _, path = run_on_plant(mpc, mpc.n_steps, mpc.x0)
    n_max = py.n_max
    counts = {"tail": 0, "exact": 0, "soft": 0}
    for case in range(cases):
        k = int(rng.integers(0, mpc.n_steps))
        spread = float(rng.choice([0.0, 1e-4, 1e-2, 0.3]))
        n = int(rng.choice([rng.integers(1, 8), rng.integers(1, n_max + 1), max(1, mpc.n_steps - k)]))
        n = min(n, n_max)
        if rng.random() < 0.15:  # the serve's last samples, on its path: where the tail is kept
            n = int(rng.integers(1, 5))
            k, spread = mpc.n_steps - n - 1, 0.0
        x = path[k] * (1.0 + spread * rng.standard_normal(path[k].size))
        if rng.random() < 0.5:  # a cold start
            py.reset()
            c.reset()
        tail = None
        if n < n_max and rng.random() < 0.7:  # warm: the previous period's problem first
            u_py, _ = py.solve(x, n + 1, None)
            u_c, _ = c.solve(x, n + 1, None)
            np.testing.assert_allclose(u_c, u_py, rtol=0, atol=U_TOL_V, err_msg=f"case {case} (warm-up)")
            tail = u_py[1:]
            x = mpc.ad @ x + mpc.bd[:, 0] * (u_py[0] - mpc.offset_v)
        tail_c = None if tail is None else tail.copy()
        u_py, soft_py = py.solve(x, n, tail)
        u_c, soft_c = c.solve(x, n, tail_c)
        where = f"case {case}: k {k}, spread {spread}, n {n}"
        assert soft_c == soft_py, where
        kept = tail is not None and u_py is tail
        assert (tail_c is not None and u_c is tail_c) == kept, where
        np.testing.assert_allclose(u_c, u_py, rtol=0, atol=U_TOL_V, err_msg=where)
        assert np.all(np.abs(u_c) <= mpc.limit_v), where
        assert bool(c._state[2]) == py._soft_mode, where  # the same fallback mode next period
        counts["tail" if kept else ("soft" if soft_py else "exact")] += 1
    return counts


@pytest.mark.parametrize("head_at_rest", [True, False])
def test_random_problems_give_the_same_inputs_in_c_and_numpy(head_at_rest: bool) -> None:
    mpc = mpc_for_model(flexible_model(), PlanSpec(head_at_rest=head_at_rest), MpcConfig(margin=0.02))
    counts = sweep(mpc, np.random.default_rng(2612), 300)
    # the sweep reaches every branch: exact, soft and (with 4 rows) the kept tail
    assert counts["exact"] > 30, counts
    assert counts["soft"] > 30, counts
    if head_at_rest:
        assert counts["tail"] > 0, counts


def test_random_problems_on_the_twins_identified_model(twin, runner) -> None:
    """The same on the MPC the twin serves with (its identified realization, whose C has
    entries up to ~1e6)."""
    from badminton_twin.controllers import build_controller

    mpc = build_controller("mpc", twin, runner.config.task)
    counts = sweep(mpc, np.random.default_rng(2613), 200)
    assert counts["exact"] > 20, counts
    assert counts["soft"] > 20, counts


def test_the_sweep_sees_a_mirror_that_differs() -> None:
    """The comparison has teeth: a C solve with fewer Newton iterations than the reference
    is caught (the sweep fails) on the same draws."""
    mpc = mpc_for_model(flexible_model(), PlanSpec(), MpcConfig(margin=0.02))
    py, _ = pair(mpc)
    weak = NativeSolver(
        py.gen_rev, py.free, py.cum, py.y_t, py.soft, limit_v=py.limit_v, offset_v=py.offset_v,
        hard_max_iter=py.hard_max_iter, soft_max_iter=2,
    )  # fmt: skip
    with pytest.raises(AssertionError):
        sweep(mpc, np.random.default_rng(2612), 300, weak)


def test_a_closed_loop_on_a_mismatched_noisy_plant_stays_together() -> None:
    """Round-off differences fed back through the plant do not grow: a 15 % weak plant
    (the soft fallback for much of the serve) with encoder noise, every input compared."""
    model = flexible_model()
    spec = PlanSpec()
    base = mpc_for_model(model, spec, MpcConfig(margin=0.02))
    runs = {}
    for solver in ("python", "c"):
        mpc = MpcController(model, spec, base.n_steps, base.config, solver=solver)
        assert mpc.solver.name == solver
        mpc.bd = 0.85 * base.bd  # the plant run_on_plant simulates is weaker than the model
        runs[solver] = run_on_plant(mpc, mpc.n_steps + 10, mpc.x0, noise=(2e-4, 0.02), seed=5), mpc.stats
    (u_py, _), stats_py = runs["python"]
    (u_c, _), stats_c = runs["c"]
    assert stats_py == stats_c
    assert stats_c["soft_solves"] > 20
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    ("variation", "encoder"),
    [
        (ModelVariation(), EncoderConfig()),
        (ModelVariation(drive_gain_scale=0.9), EncoderConfig()),
        (
            ModelVariation(),
            EncoderConfig(counts_per_rev=4096, angle_noise_std_rad=5e-4, velocity_noise_std_rad_s=0.05),
        ),
    ],
)
def test_twin_serves_agree_between_the_solvers(twin, runner, variation, encoder) -> None:
    from badminton_twin.controllers import build_controller

    base = build_controller("mpc", twin, runner.config.task)
    on = ServeRunner(Twin(variation=variation), ServeConfig(encoder=encoder))
    scores = {}
    for solver in ("python", "c"):
        mpc = MpcController(base.model, base.spec, base.n_steps, base.config, solver=solver)
        res = on.run(mpc, np.random.default_rng(11))
        scores[solver] = (res.score, mpc.stats, res.trace)
    (a, sa, ta), (b, sb, tb) = scores["python"], scores["c"]
    assert sa == sb
    assert a.intercepted
    assert b.intercepted
    assert a.first_contact_part == b.first_contact_part
    assert a.contact_time_s == b.contact_time_s
    assert abs(a.hit_velocity_rad_s - b.hit_velocity_rad_s) < 1e-6
    assert abs(a.contact_offset_m - b.contact_offset_m) < 1e-6
    np.testing.assert_allclose(tb.qpos, ta.qpos, rtol=0, atol=1e-9)


def test_the_filter_in_c_follows_numpy_through_every_friction_branch() -> None:
    """The Kalman filter's predict and update in C (the MPC's with the C solve) against
    numpy's on random commands and readings: moving, held by friction and breaking away."""
    mpc = mpc_for_model(flexible_model(coulomb_v=0.004), PlanSpec(), MpcConfig(margin=0.02), solver="python")
    py = mpc.filter
    assert type(py) is KalmanFilter
    c = NativeFilter(
        mpc.ad,
        mpc.bd,
        mpc.model.c,
        drive_limit_v=mpc.limit_v,
        coulomb_v=mpc.offset_v,
        config=py.config,
        gain=py.gain,
    )
    assert type(mpc_for_model(flexible_model(), PlanSpec(), solver="c").filter) is NativeFilter
    rng = np.random.default_rng(2614)
    branches = {"moving": 0, "held": 0, "breaking away": 0}
    for step in range(3000):
        if step % 50 == 0:  # at rest again: the stick branches
            py.reset(mpc.x0)
            c.reset(mpc.x0)
        u = float(rng.choice([rng.uniform(-0.3, 0.3), rng.uniform(-0.004, 0.004), 0.0]))
        v = float(py.c[1] @ py.x)
        sat = min(max(u, -mpc.limit_v), mpc.limit_v)
        moving = abs(v) > py.config.stick_velocity_rad_s
        branches["moving" if moving else ("held" if abs(sat) <= mpc.offset_v else "breaking away")] += 1
        py.predict(u)
        c.predict(u)
        scale = 1.0 + float(np.abs(py.x).max())
        np.testing.assert_allclose(c.x, py.x, rtol=0, atol=1e-12 * scale, err_msg=f"predict, step {step}")
        y = py.c @ py.x + np.array([5e-4, 0.05]) * rng.standard_normal(2) * float(rng.choice([0.0, 1.0]))
        out_py = py.update(float(y[0]), float(y[1]))
        out_c = c.update(float(y[0]), float(y[1]))
        assert out_c is c.x
        np.testing.assert_allclose(out_c, out_py, rtol=0, atol=1e-12 * scale, err_msg=f"update, step {step}")
    assert min(branches.values()) > 50, branches


def test_a_new_target_reaches_both_solvers() -> None:
    """The vision MPC turns the hit angle by setting ``y_t``: both solvers solve for the new
    target (the C solver's copy of the problem included), and differ from the old one."""
    model, spec = flexible_model(), PlanSpec()
    base = mpc_for_model(model, spec, MpcConfig(margin=0.02))
    _, path = run_on_plant(base, 100, base.x0)
    out = {}
    for solver in ("python", "c"):
        mpc = MpcController(model, spec, base.n_steps, base.config, solver=solver)
        before = mpc.solve(path[100], base.n_steps - 100).copy()
        mpc.reset()
        mpc.y_t = mpc.y_t + np.r_[0.02, 0.0, np.zeros(mpc.y_t.size - 2)]  # 20 mrad further on
        out[solver] = mpc.solve(path[100], base.n_steps - 100)
        assert np.max(np.abs(out[solver] - before)) > 1e-3
        g, r = mpc.remaining(path[100], base.n_steps - 100)
        np.testing.assert_allclose(g @ out[solver], r, atol=1e-9)  # the new rows are met
    np.testing.assert_allclose(out["c"], out["python"], rtol=0, atol=U_TOL_V)
    with pytest.raises(ControlError, match="rows"):
        mpc.y_t = np.zeros(2)


def test_an_mpc_serve_is_the_same_on_either_step_backend(twin, runner) -> None:
    """The solver does not follow the step backend: with the solver the rule chooses (the C
    solve, unless BADMINTON_MPC_SOLVER says otherwise), a seed gives the same MPC serve, bit
    for bit, on the C step and on the Python step."""
    from badminton_twin.controllers import build_controller

    base = build_controller("mpc", twin, runner.config.task)
    traces = []
    for step in ("c", "python"):
        mpc = MpcController(base.model, base.spec, base.n_steps, base.config, solver=choose_solver(None, 4))
        on = ServeRunner(Twin(variation=ModelVariation(drive_gain_scale=0.9), step=step))
        traces.append(on.run(mpc, np.random.default_rng(4)).trace)
    a, b = traces
    assert np.array_equal(a.qpos, b.qpos)
    assert np.array_equal(a.u_cmd, b.u_cmd)


def test_the_choice_rule(monkeypatch) -> None:
    monkeypatch.delenv(SOLVER_ENV, raising=False)
    assert choose_solver(None, 4) == "c"
    assert choose_solver(None, native_rows() + 1) == "python"  # more rows than C takes: numpy
    with pytest.raises(ControlError, match="at most"):
        choose_solver("c", native_rows() + 1)
    monkeypatch.setenv(SOLVER_ENV, "python")
    assert choose_solver(None, 4) == "python"
    assert choose_solver("c", 4) == "c"  # the caller's choice first
    monkeypatch.setenv(SOLVER_ENV, "fortran")
    with pytest.raises(ControlError, match=SOLVER_ENV):
        choose_solver(None, 4)
    # the twin's step backend does not choose the MPC's solver
    monkeypatch.delenv(SOLVER_ENV)
    monkeypatch.setenv("BADMINTON_TWIN_STEP", "python")
    assert choose_solver(None, 4) == "c"


def test_the_compiled_solve_refuses_bad_buffers() -> None:
    from badminton_twin.control._mpc_solve import solve

    mpc = mpc_for_model(flexible_model(), PlanSpec(), MpcConfig(margin=0.02), solver="c")
    c = mpc.solver
    assert isinstance(c, NativeSolver)
    m, ns, n_max = c.gen_rev.shape[0], c.free.shape[2], c.n_max
    good = (m, ns, n_max, 12, 50, c._consts, c._state, mpc.x0, 5, None, np.empty(5))
    assert solve(*good) in (1, 2)
    for i, bad in (
        (5, c._consts[:-1]),
        (7, mpc.x0[:-1]),
        (10, np.empty(4)),
        (10, np.empty(5, dtype=np.float32)),
    ):
        with pytest.raises(ValueError, match="contiguous float64"):
            solve(*good[:i], bad, *good[i + 1 :])
    with pytest.raises(ValueError, match="out of range"):
        solve(m, ns, n_max, 12, 50, c._consts, c._state, mpc.x0, n_max + 1, None, np.empty(n_max + 1))
    with pytest.raises(TypeError, match="solve"):
        solve(*good[:-1])
