"""Physics measured from simulated responses, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from badminton_twin.twin import Twin

RHO = 1.204  # air, kg/m^3
CD = 0.62  # the shuttle's drag coefficient (twin/aero.py, assets/README.md step 2)
AREA = 28e-4  # the skirt's cross-section S [Cohen 2015], m^2
G = 9.81


def _released_twin(height_m: float) -> Twin:
    tw = Twin()
    tw.release_shuttle(np.array([0.0, 0.0, height_m]))
    return tw


def test_shuttle_terminal_velocity_matches_quadratic_drag():
    tw = _released_twin(200.0)
    tw.step(8000)  # 8 s: many time constants v_t / g = 0.7 s
    v = -tw.shuttle_velocity()[2]
    closed_form = math.sqrt(2 * tw.shuttle_mass_kg() * G / (RHO * AREA * CD))
    assert 6.7 <= v <= 7.0
    assert v == pytest.approx(closed_form, rel=0.01)


def test_drop_time_matches_the_closed_form_fall_with_quadratic_drag(runner):
    """Fall from rest with drag: t = (v_t/g) arccosh(exp(g h / v_t^2)), h the cork's fall to its
    place at the hit (cork-down, the shuttle flies along its axis all the way)."""
    tw = runner.twin
    tw.reset()
    height = tw.shuttle_cork_position()[2] - tw.cork_hit_position()[2]
    vt = math.sqrt(2 * tw.shuttle_mass_kg() * G / (RHO * AREA * CD))
    t = vt / G * math.acosh(math.exp(G * height / vt**2))
    assert runner.drop_time_s == pytest.approx(t, abs=2e-3)
    assert runner.drop_time_s > math.sqrt(2 * height / G)  # drag slows the fall


def test_first_resonance_of_voltage_to_angle_response_is_near_10_hz():
    """Excite the hit motor with white noise (weak PD keeps it in range); Welch FRF."""
    tw = Twin()
    tw.reset(-0.4)
    tw.lock_axes(True)
    rng = np.random.default_rng(3)
    dt = tw.timestep_s
    n = 40000
    noise = 0.05 * rng.standard_normal(n)
    u = np.empty(n)
    q = np.empty(n)
    for i in range(n):
        qi, vi = tw.hit_angle(), tw.hit_velocity()
        u[i] = noise[i] - 0.3 * (qi + 0.4) - 0.05 * vi
        q[i] = qi
        tw.set_drive_voltage(u[i])
        tw.step()
    f, puq = signal.csd(u, q, fs=1 / dt, nperseg=4096)
    _, puu = signal.welch(u, fs=1 / dt, nperseg=4096)
    frf = puq / puu
    band = (f > 3.0) & (f < 30.0)
    # remove the double integrator: |G| (2 pi f)^2 is flat but for the flex mode
    shaped = np.abs(frf[band]) * (2 * np.pi * f[band]) ** 2
    f_peak = f[band][np.argmax(shaped)]
    f_dip = f[band][np.argmin(shaped)]
    assert 9.0 <= f_peak <= 11.0
    assert f_dip < f_peak  # the antiresonance comes first, as for a motor driving a flexible load


def test_low_frequency_response_deviates_from_a_double_integrator_by_friction():
    """Viscous bearing friction b adds a pole at -b/J: a constant voltage tends to a speed."""
    tw = Twin()
    tw.reset(-1.1)
    tw.lock_axes(True)
    m = tw.model
    b = m.dof_damping[tw.addresses.hit_qvel]
    fc = m.dof_frictionloss[tw.addresses.hit_qvel]
    u = 0.005
    tw.set_drive_voltage(u)
    tw.step(1500)
    accel_free = u * tw.torque_per_volt_nm_v / tw.hit_inertia_kg_m2()
    v = tw.hit_velocity()
    # the speed is less than the frictionless ramp, and above the Coulomb + viscous bound
    ramp = accel_free * 1.5
    assert v < ramp
    tau = u * tw.torque_per_volt_nm_v - fc
    j = tw.hit_inertia_kg_m2()
    expected = tau / b * (1 - math.exp(-b / j * 1.5))
    assert v == pytest.approx(expected, rel=0.05)


def test_gravity_does_not_load_the_vertical_hit_axis():
    tw = Twin()
    tw.reset(-0.3)
    tw.lock_axes(True)
    tw.step(500)
    assert abs(tw.hit_velocity()) < 1e-6  # a horizontal axis would reach ~1 rad/s
