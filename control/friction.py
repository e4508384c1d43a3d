"""Bearing friction of the hit axis, identified as on hardware (issue 10).

An LTI fit of the FRF sees the bearing's Coulomb friction as extra viscous damping, by an
amount that depends on the excitation amplitude (the fitted real pole moves from about
2.5 rad/s at a 0.03 V multisine to 0.63 rad/s at 0.15 V; the twin's viscous b / J is
0.26 rad/s). So friction is measured on its own, in the time domain:

1. **Constant-velocity experiment.** The hit axis (other axes locked) runs under a PI
   velocity loop ``u = kp e + ki int e``, ``e = v_ref - qdot``, at several reference
   velocities of both signs. Each run starts at rest at one end of the joint range
   (minus a margin), at the lower end for v_ref > 0 and the upper end for v_ref < 0,
   accelerates, settles and is measured over a short constant-velocity stretch that ends
   before the other end. Only the twin's public API is used (``reset``,
   ``lock_axes``, ``set_drive_voltage``, ``step``, ``hit_angle``, ``hit_velocity``).
2. **Regression.** At constant velocity the drive only holds friction, so the mean
   voltage over the stretch obeys ``u = c sign(v) + b v`` (Coulomb c in V, viscous b in
   V s/rad). Ordinary least squares over the stretches gives c and b and their standard
   errors (residual variance with n - 2 degrees of freedom). The mean acceleration over
   each stretch is checked to be small, so inertia does not leak into the hold.
3. **Correcting the FRF fit.** The fitted velocity response is
   ``H(s) = N(s) / ((s + p_f) D'(s))`` with p_f its slowest nonzero real pole (the
   "friction pole"). Above p_f the response is the rigid body's ``K / s`` with
   ``K = N(0) / D'(0)`` (rad/s^2 per V, the flex mode included at its static ratio). The
   friction pole is replaced by the viscous one, ``sigma = b K``: then
   ``H(0) = 1 / b`` (holding b V per rad/s, as measured) and the response above the
   corner is unchanged. The model is realized again as in the fit (controllable form,
   balanced, ``qdot = C_q A x``). The Coulomb term c is kept apart, as an input offset
   for the planner (``u_eff = u - c sign(qdot)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from badminton_twin.control.errors import ControlError, require_positive
from badminton_twin.control.lti import FrictionTerms, LtiModel
from badminton_twin.control.signal_lite import ss2tf, tf2ss
from badminton_twin.twin.model import Twin

#: Largest |mean acceleration| accepted over a measured stretch (rad/s^2).
MAX_STRETCH_ACCEL_RAD_S2 = 0.1


@dataclass(frozen=True)
class FrictionConfig:
    """The constant-velocity experiment: PI velocity loop, reference speeds, stretches."""

    speeds_rad_s: tuple[float, ...] = (0.3, 0.6, 1.0, 1.4, 1.8, 2.4)  #: each run at +v and -v
    kp_v_s_rad: float = 0.1  #: PI on qdot: about 24 rad/s crossover, below the 10 Hz flex mode
    ki_v_rad: float = 2.0
    ramp_rad_s2: float = 20.0  #: the reference ramps up at this rate (the drive stays unsaturated)
    settle_s: float = 0.35  #: after the ramp, before measuring (the loop settles)
    measure_max_s: float = 0.6  #: longest measured stretch
    measure_min_s: float = 0.1  #: shortest acceptable stretch (else the speed is too high)
    range_margin_rad: float = 0.08  #: start this far inside the joint range, stop this far before the end

    def __post_init__(self) -> None:
        if not self.speeds_rad_s or len(self.speeds_rad_s) < 2:
            raise ControlError("the friction experiment needs at least two speeds")
        for v in self.speeds_rad_s:
            require_positive("friction experiment speed", v)
        if len(set(self.speeds_rad_s)) != len(self.speeds_rad_s):
            raise ControlError("the friction experiment speeds must differ")
        for name in ("kp_v_s_rad", "ki_v_rad", "ramp_rad_s2", "settle_s", "measure_max_s", "measure_min_s"):
            require_positive(name, getattr(self, name))
        require_positive("range_margin_rad", self.range_margin_rad)
        if self.measure_min_s > self.measure_max_s:
            raise ControlError("measure_min_s must not exceed measure_max_s")


@dataclass(frozen=True)
class FrictionStretch:
    """One constant-velocity stretch: reference, measured mean velocity and holding voltage."""

    reference_rad_s: float
    velocity_rad_s: float  #: mean qdot over the stretch
    holding_v: float  #: mean u over the stretch
    duration_s: float
    mean_accel_rad_s2: float
    q_range_rad: tuple[float, float]


@dataclass(frozen=True)
class FrictionEstimate:
    coulomb_v: float
    viscous_v_s_rad: float
    coulomb_std_v: float
    viscous_std_v_s_rad: float
    residual_rms_v: float
    stretches: tuple[FrictionStretch, ...]

    def terms(self) -> FrictionTerms:
        return FrictionTerms(
            coulomb_v=self.coulomb_v,
            viscous_v_s_rad=self.viscous_v_s_rad,
            coulomb_std_v=self.coulomb_std_v,
            viscous_std_v_s_rad=self.viscous_std_v_s_rad,
            details={
                "method": "PI velocity loop at constant speeds, OLS of the mean holding voltage: "
                "u = c sign(v) + b v",
                "residual_rms_v": self.residual_rms_v,
                "velocities_rad_s": [s.velocity_rad_s for s in self.stretches],
                "holding_v": [s.holding_v for s in self.stretches],
                "durations_s": [s.duration_s for s in self.stretches],
            },
        )


def run_stretch(twin: Twin, v_ref: float, config: FrictionConfig) -> FrictionStretch:
    """One run at ``v_ref`` from one end of the joint range; mean u and qdot once settled."""
    lo, hi = twin.hit_range_rad
    margin = config.range_margin_rad
    start, stop = (lo + margin, hi - margin) if v_ref > 0 else (hi - margin, lo + margin)
    if abs(stop - start) <= 0.0:
        raise ControlError("the joint range is too short for the friction experiment")
    dt = twin.timestep_s
    twin.reset(start)
    twin.lock_axes(True)
    limit = twin.drive_limit_v
    kp, ki = config.kp_v_s_rad, config.ki_v_rad
    integ = 0.0
    n_settle = round((abs(v_ref) / config.ramp_rad_s2 + config.settle_s) / dt)
    n_max = n_settle + round(config.measure_max_s / dt)
    us: list[float] = []
    vs: list[float] = []
    qs: list[float] = []
    for k in range(n_max):
        q, v = twin.hit_angle(), twin.hit_velocity()
        if (stop - q) * math.copysign(1.0, v_ref) <= 0.0:
            break  # reached the far end of the usable range
        r = math.copysign(min(abs(v_ref), config.ramp_rad_s2 * k * dt), v_ref)
        e = r - v
        u_raw = kp * e + ki * integ
        u = min(limit, max(-limit, u_raw))
        if u == u_raw:  # anti-windup: integrate only while the drive is not saturated
            integ += e * dt
        if k >= n_settle:
            us.append(u)
            vs.append(v)
            qs.append(q)
        twin.set_drive_voltage(u)
        twin.step()
    twin.set_drive_voltage(0.0)
    duration = len(us) * dt
    if duration < config.measure_min_s:
        raise ControlError(
            f"the friction run at {v_ref:+g} rad/s left only {duration:.3f} s of constant velocity "
            "inside the joint range: lower the speed or the settle time"
        )
    v_arr = np.asarray(vs)
    t_arr = np.arange(v_arr.size) * dt
    accel = float(np.polyfit(t_arr, v_arr, 1)[0]) if v_arr.size > 1 else 0.0  # the trend of qdot
    return FrictionStretch(
        reference_rad_s=v_ref,
        velocity_rad_s=float(np.mean(v_arr)),
        holding_v=float(np.mean(us)),
        duration_s=duration,
        mean_accel_rad_s2=accel,
        q_range_rad=(float(min(qs)), float(max(qs))),
    )


def regress_friction(stretches: tuple[FrictionStretch, ...] | list[FrictionStretch]) -> FrictionEstimate:
    """OLS of u = c sign(v) + b v with standard errors (ControlError if underdetermined)."""
    v = np.array([s.velocity_rad_s for s in stretches])
    u = np.array([s.holding_v for s in stretches])
    if v.size < 3 or np.unique(np.sign(v)).size < 2:
        raise ControlError("friction regression needs at least three stretches with both signs of velocity")
    x = np.column_stack([np.sign(v), v])
    xtx = x.T @ x
    if np.linalg.cond(xtx) > 1e12:
        raise ControlError("friction regression is ill-conditioned: the speeds do not separate c and b")
    coef = np.linalg.solve(xtx, x.T @ u)
    resid = u - x @ coef
    dof = v.size - 2
    s2 = float(resid @ resid) / dof if dof > 0 else 0.0
    cov = s2 * np.linalg.inv(xtx)
    return FrictionEstimate(
        coulomb_v=float(coef[0]),
        viscous_v_s_rad=float(coef[1]),
        coulomb_std_v=float(math.sqrt(max(cov[0, 0], 0.0))),
        viscous_std_v_s_rad=float(math.sqrt(max(cov[1, 1], 0.0))),
        residual_rms_v=float(math.sqrt(np.mean(resid**2))),
        stretches=tuple(stretches),
    )


def identify_friction(twin: Twin, config: FrictionConfig | None = None) -> FrictionEstimate:
    """Run the constant-velocity experiment at +-each speed and regress the holding voltage."""
    cfg = config if config is not None else FrictionConfig()
    stretches = []
    for speed in cfg.speeds_rad_s:
        for v_ref in (speed, -speed):
            s = run_stretch(twin, v_ref, cfg)
            if abs(s.mean_accel_rad_s2) > MAX_STRETCH_ACCEL_RAD_S2:
                raise ControlError(
                    f"the friction run at {v_ref:+g} rad/s did not settle to a constant velocity "
                    f"(mean acceleration {s.mean_accel_rad_s2:.3g} rad/s^2): lengthen settle_s"
                )
            stretches.append(s)
    est = regress_friction(stretches)
    if est.viscous_v_s_rad <= 0.0 or est.coulomb_v < 0.0:
        raise ControlError(
            f"implausible friction estimate: Coulomb {est.coulomb_v:.3g} V, viscous "
            f"{est.viscous_v_s_rad:.3g} V s/rad (expected c >= 0, b > 0)"
        )
    return est


# ---------------------------------------------------------------------------- model correction
def position_model_from_tf(
    num: np.ndarray, den: np.ndarray, metadata: dict[str, Any] | None = None
) -> LtiModel:
    """Realize G(s) = num / den (u -> q, relative degree >= 2) with outputs (q, qdot = C_q A x)."""
    scale = float(den[0])
    import scipy.linalg  # here, not at the top (start-up of the commands that do not fit)

    a_n, b_n, c_n, d_n = tf2ss(np.asarray(num) / scale, np.asarray(den) / scale)
    if abs(float(d_n[0, 0])) > 1e-12 or abs((c_n @ b_n).item()) > 1e-9 * max(1.0, float(np.abs(c_n).max())):
        raise ControlError("the model's position response must have relative degree >= 2")
    _, t = scipy.linalg.matrix_balance(a_n, permute=False, separate=False)
    t_inv = np.linalg.inv(t)
    a_b = t_inv @ a_n @ t
    b_b = t_inv @ b_n
    c_q = c_n @ t
    return LtiModel(a_b, b_b, np.vstack([c_q, c_q @ a_b]), np.zeros((2, 1)), metadata=dict(metadata or {}))


def friction_pole(model: LtiModel) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(num, den of u -> q, the friction pole p_f > 0, the rigid gain K = N(0) / D'(0)).

    The friction pole is the slowest strictly negative real pole; the integrator is the
    pole at 0. ControlError when the model has no integrator or no such pole.
    """
    if np.any(model.d != 0.0):
        raise ControlError("friction correction needs a strictly proper model (D = 0)")
    num, den = ss2tf(model.a, model.b, model.c[:1], np.zeros((1, 1)))
    num = np.real(num[0])
    num = num[int(np.argmax(np.abs(num) > 1e-9 * np.max(np.abs(num)))) :]  # drop round-off leading terms
    poles = np.roots(den)
    scale = max(1.0, float(np.max(np.abs(poles))))
    integ = np.abs(poles) <= 1e-7 * scale
    if not np.any(integ):
        raise ControlError("friction correction needs a model with an integrating pole")
    real_neg = (np.abs(poles.imag) <= 1e-9 * scale) & (poles.real < 0.0) & ~integ
    if not np.any(real_neg):
        raise ControlError("the model has no real friction pole to correct")
    p_f = float(-poles[real_neg].real[np.argmin(np.abs(poles[real_neg]))])
    rest = list(poles)
    rest.pop(int(np.argmin(np.abs(np.asarray(rest) + p_f))))  # drop the friction pole
    rest.pop(int(np.argmin(np.abs(np.asarray(rest)))))  # and the integrator
    d_rest = np.real(np.poly(rest)) * den[0] if rest else np.array([float(den[0])])
    gain = float(np.polyval(num, 0.0) / np.polyval(d_rest, 0.0))
    return num, den, p_f, gain


def correct_friction_pole(model: LtiModel, friction: FrictionTerms) -> LtiModel:
    """The model with its friction pole replaced by the viscous one, sigma = b K (module doc)."""
    viscous = friction.viscous_v_s_rad
    if viscous is None:
        raise ControlError("the friction block has no viscous term to correct the friction pole with")
    require_positive("viscous friction", viscous)
    num, den, p_f, gain = friction_pole(model)
    if gain <= 0.0:
        raise ControlError(f"the model's rigid gain K = {gain:.3g} rad/s^2/V is not positive")
    sigma = viscous * gain
    poles = list(np.roots(den))
    poles[int(np.argmin(np.abs(np.asarray(poles) + p_f)))] = -sigma
    new_den = np.real(np.poly(poles)) * den[0]
    details = dict(friction.details)
    details["pole_correction"] = {
        "method": "friction pole p_f replaced by sigma = b K, K = N(0) / D'(0) (docs/model_format.md)",
        "fitted_pole_rad_s": p_f,
        "viscous_pole_rad_s": sigma,
        "rigid_gain_rad_s2_v": gain,
    }
    terms = FrictionTerms(
        coulomb_v=friction.coulomb_v,
        viscous_v_s_rad=friction.viscous_v_s_rad,
        coulomb_std_v=friction.coulomb_std_v,
        viscous_std_v_s_rad=friction.viscous_std_v_s_rad,
        details=details,
        frf_model=(model.a, model.b, model.c, model.d),
    )
    out = position_model_from_tf(num, new_den, metadata=model.metadata)
    return LtiModel(out.a, out.b, out.c, out.d, model.input_name, model.input_unit, out.metadata, terms)
