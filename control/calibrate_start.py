"""Where the calibration's output-error fit starts: a linear two-mass fit to the logs' FRF (issue 22).

The output-error cost of :mod:`.calibrate` is far from quadratic while the flex mode's
frequencies are off by more than its bandwidth (4 % damping; a 20 % inertia or stiffness
factor moves them several bandwidths), so a local search from the nominal twin crawls. It
starts instead from what the logs' frequency response says, which takes milliseconds:

* the drive-to-angle FRF of every log, Welch over Hann segments of about 4 s: the
  three-signal estimate ``S_rq / S_ru`` when the log has its ``ref`` column (sensor noise fed
  back by the robot's loop does not bias it), else ``S_uq / S_uu``; 2-40 Hz, each line
  weighted by its coherence;
* fitted by the twin's own hit axis, linearised: the hub side (rotor and hub, ``J1``, viscous
  friction ``b``) and the racket (``J2``) on the flex spring and damper (``k``, ``c``), the
  drive gain ``K`` and a pure delay ``tau``::

      G(s) = K (J2 s^2 + c s + k) e^{-s tau} / ([(J1 + J2) s^2 + b s] (J2 s^2 + c s + k) - J2^2 s^4)

  every value read from the MuJoCo model, so the fitted numbers are factors of the twin's:
  a grid over the flex stiffness and racket factors (the flex frequencies) first, then
  least squares;
* the Coulomb and viscous factors regressed on a friction log's constant-speed stretches
  (:func:`.identify_log.friction_from_log`), when a log is one.

``tau`` (about the dead time less 0.1 ms on the twin) gives the grid delay the fit starts at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.optimize
import scipy.signal

from badminton_twin.control.errors import ControlError
from badminton_twin.control.measurement_log import MeasurementLog
from badminton_twin.twin.experiment import HitAxis

#: Welch segment (s) and the band of the fit (Hz).
SEGMENT_S = 4.096
BAND_HZ = (2.0, 40.0)
#: The factors the FRF fit moves (those of them that are free), in this order.
FRF_KEYS = ("rotor_inertia_scale", "racket_inertia_scale", "flex_stiffness_scale", "flex_damping_scale")


@dataclass(frozen=True)
class AxisValues:
    """The nominal linear hit axis of a model (SI units)."""

    gain_nm_v: float  #: K
    hub_kg_m2: float  #: J1 less the rotor armature
    rotor_kg_m2: float  #: the hit joint's armature
    racket_kg_m2: float  #: J2 about the axis
    viscous_nm_s: float  #: b
    coulomb_nm: float  #: the hit joint's frictionloss
    flex_stiffness_nm: float  #: k
    flex_damping_nm_s: float  #: c

    @classmethod
    def of(cls, axis: HitAxis) -> AxisValues:
        m = axis.model
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        hit, flex = int(m.joint("hit").dofadr[0]), int(m.joint("racket_flex").dofadr[0])
        j2 = float(full[flex, flex])
        arm = float(m.dof_armature[hit])
        return cls(
            gain_nm_v=float(m.actuator_gear[axis.ctrl_hit, 0]),
            hub_kg_m2=float(full[hit, hit]) - j2 - arm,
            rotor_kg_m2=arm,
            racket_kg_m2=j2,
            viscous_nm_s=float(m.dof_damping[hit]),
            coulomb_nm=float(m.dof_frictionloss[hit]),
            flex_stiffness_nm=float(m.jnt_stiffness[m.joint("racket_flex").id]),
            flex_damping_nm_s=float(m.dof_damping[flex]),
        )

    def frf(self, s: np.ndarray, f: dict[str, float], tau_s: float) -> np.ndarray:
        """G(s) with the factors ``f`` (every ModelVariation key)."""
        j1 = self.rotor_kg_m2 * f["rotor_inertia_scale"] + self.hub_kg_m2
        j2 = self.racket_kg_m2 * f["racket_inertia_scale"]
        k = self.flex_stiffness_nm * f["flex_stiffness_scale"]
        c = self.flex_damping_nm_s * f["flex_damping_scale"]
        b = self.viscous_nm_s * f["bearing_friction_scale"] * f["viscous_friction_scale"]
        gain = self.gain_nm_v * f["drive_gain_scale"]
        flex = j2 * s * s + c * s + k
        den = ((j1 + j2) * s * s + b * s) * flex - j2 * j2 * s**4
        out: np.ndarray = gain * flex / den * np.exp(-s * tau_s)
        return out


def log_frf(log: MeasurementLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frequency Hz, G u -> q, weight) of one log in the fit band (empty if too short)."""
    fs = 1.0 / log.sample_time_s
    nper = min(round(SEGMENT_S * fs), log.q_rad.size // 2)
    kw = {"fs": fs, "window": "hann", "nperseg": nper, "noverlap": nper // 2, "detrend": "linear"}
    x = log.ref if log.ref is not None and log.loop is not None and log.loop.kind != "open" else log.u_v
    f, s_xq = scipy.signal.csd(x, log.q_rad, **kw)
    _, s_xu = scipy.signal.csd(x, log.u_v, **kw)
    _, s_xx = scipy.signal.welch(x, **kw)
    _, s_qq = scipy.signal.welch(log.q_rad, **kw)
    _, s_uu = scipy.signal.welch(log.u_v, **kw)
    keep = (f >= BAND_HZ[0]) & (f <= BAND_HZ[1]) & (np.abs(s_xu) > 0) & (s_xx > 0)
    f, s_xq, s_xu, s_xx, s_qq, s_uu = (a[keep] for a in (f, s_xq, s_xu, s_xx, s_qq, s_uu))
    coh = np.real(np.abs(s_xq) ** 2 / (s_xx * np.maximum(s_qq, 1e-300)))
    coh = np.clip(np.nan_to_num(coh), 0.0, 0.99)
    segments = max(1, 2 * log.q_rad.size // nper - 1)
    return f, s_xq / s_xu, np.sqrt(segments * coh / (1.0 - coh))


def frf_start(
    logs: list[MeasurementLog], axis: HitAxis, fixed: dict[str, float], free: tuple[str, ...]
) -> tuple[dict[str, float], float | None]:
    """The free factors the logs' FRF and friction stretches say, and tau (s; None without an FRF).

    ``fixed`` holds the held factors; a free factor neither estimate reaches starts at 1."""
    from badminton_twin.control.identify_log import friction_from_log

    vals = AxisValues.of(axis)
    f = {**fixed, **{k: 1.0 for k in free}}
    for lg in logs:  # the friction block first: the FRF fit uses the viscous term
        if lg.experiment == "friction" and lg.ref is not None and lg.loop is not None:
            try:
                est = friction_from_log(lg)
            except ControlError:
                continue
            gain = vals.gain_nm_v * f["drive_gain_scale"] / f["bearing_friction_scale"]
            for key, value in (
                ("coulomb_friction_scale", est.coulomb_v * gain / vals.coulomb_nm),
                ("viscous_friction_scale", est.viscous_v_s_rad * gain / vals.viscous_nm_s),
            ):
                if key in free and value > 0:
                    f[key] = value
            break
    parts = [log_frf(lg) for lg in logs if lg.q_rad.size >= 400]
    hz = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
    moved = [k for k in FRF_KEYS if k in free]
    if hz.size < 2 * (len(moved) + 1):
        return f, None
    g = np.concatenate([p[1] for p in parts])
    w = np.concatenate([p[2] for p in parts]) / np.abs(g)
    s = 2j * math.pi * hz

    def residual(x: np.ndarray) -> np.ndarray:
        trial = {**f, **{k: math.exp(v) for k, v in zip(moved, x[:-1], strict=True)}}
        e = (vals.frf(s, trial, float(x[-1])) - g) * w
        return np.concatenate([e.real, e.imag])

    x0 = np.zeros(len(moved) + 1)
    best = (math.inf, x0)
    grid = np.linspace(-0.6, 0.6, 13)
    for a in grid if "flex_stiffness_scale" in moved else [0.0]:
        for b in grid if "racket_inertia_scale" in moved else [0.0]:
            x = x0.copy()
            if "flex_stiffness_scale" in moved:
                x[moved.index("flex_stiffness_scale")] = a
            if "racket_inertia_scale" in moved:
                x[moved.index("racket_inertia_scale")] = b
            r = residual(x)
            cost = float(r @ r)
            if cost < best[0]:
                best = (cost, x)
    lo, hi = math.log(0.2), math.log(5.0)
    bounds = (np.append(np.full(len(moved), lo), -0.05), np.append(np.full(len(moved), hi), 0.05))
    sol = scipy.optimize.least_squares(residual, best[1], bounds=bounds, method="trf", max_nfev=200)
    f.update({k: math.exp(v) for k, v in zip(moved, sol.x[:-1], strict=True)})
    return f, float(sol.x[-1])
