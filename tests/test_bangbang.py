"""The closed-form bang-bang baseline against an independent integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from badminton_twin.twin import bang_bang_controller, bang_bang_double_integrator


def _integrate(profile, accel, limit, q0, v0):
    """Exact ZOH integration of qddot = accel * u / limit over the samples."""
    q, v = q0, v0
    dt = profile.control_dt_s
    for u in profile.voltages_v:
        a = accel * u / limit
        q += v * dt + 0.5 * a * dt * dt
        v += a * dt
    return q, v


@pytest.mark.parametrize(
    ("q0", "v0", "qt", "vt"),
    [(-math.pi / 4, 0.0, 0.0, 3.0), (-1.0, 0.0, 0.0, 0.0), (0.0, 2.0, -0.5, 0.0), (0.0, 0.0, 0.3, -2.0)],
)
def test_profile_reaches_the_target(q0, v0, qt, vt):
    accel = 47.0
    prof = bang_bang_controller(accel, 0.2, q0, v0, qt, vt, 0.001)
    q, v = _integrate(prof, accel, 0.2, q0, v0)
    # the last sample ends up to one period after T; the motion coasts at v_T meanwhile
    coast = prof.voltages_v.size * prof.control_dt_s - prof.motion_time_s
    assert 0.0 <= coast < prof.control_dt_s
    assert q == pytest.approx(qt + vt * coast, abs=2e-5)
    assert v == pytest.approx(vt, abs=1e-6)


def test_papers_serve_takes_0_21_s_at_47_rad_s2():
    sol = bang_bang_double_integrator(47.0, -math.pi / 4, 0.0, 0.0, 3.0)
    assert sol.motion_time_s == pytest.approx(0.21, abs=0.002)
    assert sol.first_sign == 1
    assert sol.peak_velocity_rad_s > 3.0


def test_no_faster_bang_bang_profile_exists():
    """Any shorter horizon with |u| <= 1 cannot reach the target: check by a continuous solver."""
    accel = 47.0
    sol = bang_bang_double_integrator(accel, -math.pi / 4, 0.0, 0.0, 3.0)
    t_short = 0.97 * sol.motion_time_s
    # the reachable velocity at q = 0 within t_short is bounded by the switching family
    best = -np.inf
    for ts in np.linspace(0.0, t_short, 400):

        def f(t, x, ts=ts):
            return [x[1], accel if t < ts else -accel]

        r = solve_ivp(f, (0.0, t_short), [-math.pi / 4, 0.0], max_step=1e-3, rtol=1e-9, atol=1e-12)
        q_end, v_end = r.y[:, -1]
        if abs(v_end - 3.0) < 0.05:
            best = max(best, q_end)
    assert np.isfinite(best)  # some profiles did reach the target speed
    assert best < 0.0  # cannot get to q = 0 with the right speed in less time
