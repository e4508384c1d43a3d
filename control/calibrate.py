"""Calibration: the twin's physical factors fitted to measured logs by output error (issue 22).

Each log's command is replayed (:func:`.twin.replay.replay_input`: the same MuJoCo physics
as a serve, through the drive delay) on the twin with a candidate :class:`ModelVariation`; the
residual of a log is ``(q_sim - q_meas) / (range(q_meas) sqrt(N))``, so its sum of squares is
the log's NRMSE^2 and every log weighs the same.

**The search.** :func:`scipy.optimize.least_squares` (trust region, bounds) over the logarithms
of the factors at a grid delay, the replay with a weak correction towards the measured angle
(a near double integrator with factors several per cent off would drift away over a long
log), with a forward-difference Jacobian (``DIFF_STEP``). It starts where the logs' FRF says
(:mod:`.calibrate_start`: a linear two-mass fit, milliseconds), because from the nominal twin
the flex mode sits several bandwidths away and the search crawls. The dead time: the FRF's
delay rounded to the 1 ms grid is fitted first; then the continuous delay one Gauss-Newton
step away (the residual's one-sided derivative in the delay joins the Jacobian: the replay
interpolates the command between grid delays) says whether a neighbouring grid delay is
nearer, which is then fitted too, and the better fit is kept.

**The refinement** (:mod:`.calibrate_refine`) fits again from there at that delay with the
plain replay (no correction: it would feed the quantised angle into the simulated axis) and
each log's start angle fitted too; its factors are the result.

**What the logs cannot separate.** Scaling the drive gain, both inertias, both frictions
and the flex stiffness and damping by one common factor leaves q(t) unchanged but for the
unscaled hub (1.5e-3 kg m^2, 1.3 % of the axis inertia): ``drive_gain_scale`` is held at
nominal and listed as unidentifiable; the fitted factors are then relative to the gain
(acceleration per volt, friction and flex per inertia are what is determined).
``bearing_friction_scale`` multiplies both frictions, which are fitted apart: it is held.
``hold`` holds more (at nominal). Intervals and the verdict on the rest:
:mod:`.calibrate_stats`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.ndimage
import scipy.optimize
import scipy.stats

from badminton_twin.control.calibrate_refine import START_UNIT_RAD, Refinement, factors
from badminton_twin.control.calibrate_stats import covariance, interval_covariance, judge
from badminton_twin.control.errors import ControlError
from badminton_twin.control.measurement_log import MeasurementLog
from badminton_twin.twin.experiment import HitAxis
from badminton_twin.twin.replay import REPLAY_KD_V_S_RAD, REPLAY_KP_V_RAD, replay_input
from badminton_twin.twin.variation import ModelVariation, VariationApplier

_log = logging.getLogger(__name__)

#: Fitted by default (drive gain and the common bearing factor held: module doc).
FREE_KEYS = (
    "rotor_inertia_scale",
    "racket_inertia_scale",
    "coulomb_friction_scale",
    "viscous_friction_scale",
    "flex_stiffness_scale",
    "flex_damping_scale",
)
HELD_KEYS = ("drive_gain_scale", "bearing_friction_scale")
#: Reasons a held key is listed as unidentifiable.
HELD_REASON = {
    "drive_gain_scale": "confounded with a common scale of inertias, frictions and flex (held at nominal)",
    "bearing_friction_scale": "the product of the Coulomb and viscous factors, fitted apart (held at nominal)",
}
FACTOR_BOUNDS = (0.2, 5.0)
MAX_DELAY_S = 0.02
#: Forward-difference step of the log-factors. The replay is smooth far below it; the
#: earlier 1e-3 made the racket and flex columns 5-20 % wrong, and the fit crawl.
DIFF_STEP = 1e-5
#: Most least-squares iterations of a fit (each one Jacobian: a replay per free factor),
#: and of the refinement without the replay's corrector (:mod:`.calibrate_refine`).
MAX_ITERATIONS = 20
REFINE_ITERATIONS = 3


@dataclass
class CalibrationResult:
    variation: ModelVariation
    drive_delay_s: float
    free_keys: tuple[str, ...]
    covariance: np.ndarray  #: of the free log-factors
    delay_ci_s: tuple[float, float]
    residual_nrmse: dict[str, float]
    holdout_nrmse: dict[str, float]
    unidentifiable: list[str]
    warnings: list[str]
    cpu_time_s: float
    evaluations: int
    details: dict[str, Any] = field(default_factory=dict)

    def parameters(self) -> dict[str, dict[str, float]]:
        """Each ModelVariation key and drive_delay_s: value, ci_low, ci_high (95 %)."""
        z = scipy.stats.norm.ppf(0.975)
        out: dict[str, dict[str, float]] = {}
        for key in ModelVariation.KEYS:
            v = float(getattr(self.variation, key))
            if key in self.free_keys:
                i = self.free_keys.index(key)
                sd = math.sqrt(max(float(self.covariance[i, i]), 0.0))
                out[key] = {"value": v, "ci_low": v * math.exp(-z * sd), "ci_high": v * math.exp(z * sd)}
            else:
                out[key] = {"value": v, "ci_low": v, "ci_high": v}
        lo, hi = self.delay_ci_s
        out["drive_delay_s"] = {"value": self.drive_delay_s, "ci_low": lo, "ci_high": hi}
        return out


class Replayer:
    """Replays logs on one twin whose factors are set, variation after variation."""

    def __init__(self, scene: str | None = None) -> None:
        self.twin = HitAxis(scene)
        self.applier = VariationApplier(self.twin.model)
        self.evaluations = 0
        self._velocity: dict[int, float] = {}

    def simulate(
        self,
        log: MeasurementLog,
        variation: ModelVariation,
        delay_steps: float,
        *,
        corrected: bool = True,
        start_offset_rad: float = 0.0,
    ) -> np.ndarray:
        """The replayed q: the log's command through the drive delay (:func:`replay_input`),
        with its correction towards the measured angle or (``corrected=False``) without,
        from the first measured angle plus ``start_offset_rad`` at :func:`start_velocity`."""
        self.applier.apply(variation)
        self.evaluations += 1
        v0 = self._velocity.get(id(log))
        if v0 is None:
            v0 = self._velocity[id(log)] = start_velocity(log)
        return replay_input(
            self.twin,
            log.u_v,
            log.q_rad,
            log.sample_time_s,
            start_velocity_rad_s=v0,
            drive_delay_steps=delay_steps,
            gains=(REPLAY_KP_V_RAD, REPLAY_KD_V_S_RAD) if corrected else (0.0, 0.0),
            start_angle_rad=float(log.q_rad[0]) + start_offset_rad,
        )


#: The measured velocity the replay's corrector sees is smoothed over this (centred, no lag):
#: the sensor's noise then barely reaches the replayed angle.
VELOCITY_SMOOTHING_S = 0.02


def start_velocity(log: MeasurementLog) -> float:
    """The velocity the replay starts with: 0 when the angle reading holds one count over a quiet
    lead-in (the reference, or the command, constant: the axis rests, friction holds it; excite's
    files start so), else the mean measured qdot over the lead-in, else the first sample's."""
    v = log.qdot_rad_s if log.qdot_rad_s is not None else np.gradient(log.q_rad, log.sample_time_s)
    x = log.ref if log.ref is not None else log.u_v  # the input the loop was given
    changed = np.flatnonzero(x != x[0])
    quiet = int(changed[0]) if changed.size else log.u_v.size
    if quiet < 5:
        return float(v[0])
    if np.ptp(log.q_rad[:quiet]) == 0.0 and log.metadata.get("counts_per_rev") is not None:
        return 0.0
    return float(np.mean(v[:quiet]))


def measured_velocity(log: MeasurementLog) -> np.ndarray:
    """The log's qdot (or, without the column, dq/dt), a centred moving average over 20 ms."""
    v = log.qdot_rad_s if log.qdot_rad_s is not None else np.gradient(log.q_rad, log.sample_time_s)
    n = max(1, round(VELOCITY_SMOOTHING_S / log.sample_time_s)) | 1
    return scipy.ndimage.uniform_filter1d(np.asarray(v, dtype=float), n, mode="nearest")


def closed_loop(log: MeasurementLog) -> bool:
    return log.loop is not None and log.loop.kind != "open"


def nrmse(q_sim: np.ndarray, log: MeasurementLog) -> float:
    span = float(np.ptp(log.q_rad))
    return float(np.sqrt(np.mean((q_sim - log.q_rad) ** 2)) / max(span, 1e-12))


class _Problem:
    """The residual: q of every log, normalised by its range and length (a log's sum of
    squares is its NRMSE^2)."""

    def __init__(
        self, rep: Replayer, logs: list[MeasurementLog], keys: tuple[str, ...], fixed: dict[str, float]
    ) -> None:
        self.rep, self.logs, self.keys, self.fixed = rep, logs, keys, fixed
        self.scale = [1.0 / (max(float(np.ptp(lg.q_rad)), 1e-12) * math.sqrt(lg.q_rad.size)) for lg in logs]

    def raw(self, theta: np.ndarray, delay: float) -> list[np.ndarray]:
        var = factors(self.keys, theta, self.fixed)
        return [self.rep.simulate(lg, var, delay) - lg.q_rad for lg in self.logs]

    def residual(self, theta: np.ndarray, delay: float) -> np.ndarray:
        return np.concatenate([r * s for r, s in zip(self.raw(theta, delay), self.scale, strict=True)])

    def fit(self, theta0: np.ndarray, delay: float, max_nfev: int) -> scipy.optimize.OptimizeResult:
        """Least squares over the log-factors at a fixed delay (steps), from ``theta0``."""
        lo, hi = math.log(FACTOR_BOUNDS[0]), math.log(FACTOR_BOUNDS[1])
        last: dict[str, np.ndarray] = {}

        def fun(x: np.ndarray) -> np.ndarray:
            last["x"], last["r"] = x.copy(), self.residual(x, delay)
            return last["r"]

        def jac(x: np.ndarray) -> np.ndarray:  # forward differences, the residual at x reused
            r = last["r"] if "x" in last and np.array_equal(last["x"], x) else fun(x)
            out = np.empty((r.size, x.size))
            for i in range(x.size):
                e = np.zeros_like(x)
                e[i] = DIFF_STEP
                out[:, i] = (self.residual(x + e, delay) - r) / DIFF_STEP
            return out

        x0 = np.clip(theta0, lo + 1e-9, hi - 1e-9)
        return scipy.optimize.least_squares(
            fun, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0,
            xtol=1e-4, ftol=1e-5, gtol=1e-15, max_nfev=max_nfev,
        )  # fmt: skip


def _checked(logs: list[MeasurementLog], holdout: list[MeasurementLog], dt_phys: float) -> None:
    for lg in [*logs, *holdout]:
        if abs(round(lg.sample_time_s / dt_phys) * dt_phys - lg.sample_time_s) > 1e-9:
            raise ControlError(
                f"log {lg.name}: sample time {lg.sample_time_s:g} s is not a multiple of the twin's {dt_phys:g} s step"
            )
        lg.require_duration(0.5, "calibration")
        if lg.loop is None and lg.ref is not None:
            raise ControlError(
                f"log {lg.name} has a ref column but states no loop: say its loop in the metadata"
            )
        if float(np.ptp(lg.q_rad)) < 1e-3:
            raise ControlError(f"log {lg.name}: q moves less than 1 mrad, nothing to calibrate on")


def _start(prob: _Problem, delay_guess: int | None) -> tuple[np.ndarray, float | None]:
    """The log-factors to start from (:mod:`.calibrate_start`, or nominal where its start is
    worse) and the FRF's delay tau in steps."""
    from badminton_twin.control.calibrate_start import frf_start

    dt = prob.rep.twin.timestep_s
    f, tau = frf_start(prob.logs, prob.rep.twin, prob.fixed, prob.keys)
    theta = np.log(np.clip([f[k] for k in prob.keys], *FACTOR_BOUNDS))
    d = delay_guess if delay_guess is not None else round(max(tau or 0.0, 0.0) / dt)
    nominal = np.zeros(len(prob.keys))
    if np.sum(prob.residual(nominal, float(d)) ** 2) < np.sum(prob.residual(theta, float(d)) ** 2):
        theta = nominal
    return theta, None if tau is None else tau / dt


class _DelaySearch:
    """Fits on the 1 ms grid and the continuous delay one Gauss-Newton step from a grid fit."""

    def __init__(self, prob: _Problem, max_steps: int) -> None:
        self.prob, self.max_steps = prob, max_steps
        self.fits: dict[int, scipy.optimize.OptimizeResult] = {}

    def fit(self, d: int, theta0: np.ndarray) -> scipy.optimize.OptimizeResult:
        if d not in self.fits:
            self.fits[d] = self.prob.fit(theta0, float(d), MAX_ITERATIONS)
        return self.fits[d]

    def continuous(self, d: int) -> tuple[float, float]:
        """(delay, its standard deviation) in steps: the residual's one-sided derivative in the
        delay (the replay interpolates the command between grid delays) joins the Jacobian."""
        sol = self.fits[d]
        found: list[tuple[float, float]] = []
        for side in (1, -1):
            if not 0 <= d + side <= self.max_steps:
                continue
            col = (self.prob.residual(sol.x, float(d + side)) - sol.fun) * side
            jac = np.column_stack([sol.jac, col])
            a = float(np.linalg.lstsq(jac, -sol.fun, rcond=None)[0][-1])
            sd = math.sqrt(max(float(covariance(self.prob.logs, self.prob.scale, jac, sol.fun)[-1, -1]), 0.0))
            found.append((d + a, sd) if a * side > 0 else (float(d), sd))
        moved = [c for c in found if c[0] != d]
        return moved[0] if moved else (found[0] if found else (float(d), 0.0))

    def run(self, d: int, theta0: np.ndarray) -> tuple[int, float, float]:
        """The grid delay fitted best near the continuous one, the continuous one and its sd."""
        sol = self.fit(d, theta0)
        for _ in range(3):
            d_cont, sd = self.continuous(d)
            nxt = min(max(round(d_cont), 0), self.max_steps)
            if nxt == d or nxt in self.fits:
                break
            if self.fit(nxt, sol.x).cost >= sol.cost:
                break
            d, sol = nxt, self.fits[nxt]
        best = min(self.fits, key=lambda k: self.fits[k].cost)
        if best != d:
            d_cont, sd = self.continuous(best)
        return best, d_cont, sd


def calibrate(
    logs: list[MeasurementLog],
    *,
    scene: str | None = None,
    holdout: list[MeasurementLog] | None = None,
    free_keys: tuple[str, ...] = FREE_KEYS,
    fixed_delay_s: float | None = None,
    seed: int = 0,
) -> CalibrationResult:
    """Fit ``free_keys`` (and the delay, unless ``fixed_delay_s``) of ``twin`` to ``logs``;
    ``seed`` seeds the intervals' sensor bootstrap (:mod:`.calibrate_stats`)."""
    if not logs:
        raise ControlError("calibrate needs at least one log")
    rep = Replayer(scene)
    dt = rep.twin.timestep_s
    _checked(logs, holdout or [], dt)
    unknown = [k for k in free_keys if k not in ModelVariation.KEYS]
    if unknown:
        raise ControlError(f"unknown parameter {unknown[0]!r}")
    t0 = time.process_time()
    fixed = {k: 1.0 for k in ModelVariation.KEYS if k not in free_keys}
    prob = _Problem(rep, logs, tuple(free_keys), fixed)
    guess = None if fixed_delay_s is None else round(fixed_delay_s / dt)
    theta0, tau = _start(prob, guess)
    stages = {"start": rep.evaluations}
    z = scipy.stats.norm.ppf(0.975)
    if guess is None:
        search = _DelaySearch(prob, round(MAX_DELAY_S / dt))
        d0 = min(max(round(tau or 0.0), 0), search.max_steps)
        delay_steps, d_cont, sd = search.run(d0, theta0)
        sol = search.fits[delay_steps]
        lo_d = min(delay_steps, math.ceil(d_cont - z * sd - 1e-9))
        hi_d = max(delay_steps, math.floor(d_cont + z * sd + 1e-9))
        delay_ci = (max(0, lo_d) * dt, hi_d * dt)
        grid_fits = sorted(search.fits)
    else:
        delay_steps = guess
        sol = prob.fit(theta0, float(delay_steps), MAX_ITERATIONS)
        delay_ci = (delay_steps * dt, delay_steps * dt)
        d_cont, grid_fits = float(delay_steps), [delay_steps]
    stages["fit"] = rep.evaluations - stages["start"]
    ref = Refinement(rep, logs, prob.keys, fixed, prob.scale, float(delay_steps))
    fin = ref.fit(sol.x, REFINE_ITERATIONS)
    stages["refine"] = rep.evaluations - stages["fit"] - stages["start"]
    p = len(prob.keys)
    cov_all, excess = interval_covariance(
        logs, prob.scale, fin.jac, fin.fun, ref.simulated(fin), np.random.default_rng(seed)
    )
    cov = cov_all[:p, :p]
    var = factors(prob.keys, fin.x[:p], fixed)
    resid, start = {}, 0
    for lg in logs:  # a log's scaled sum of squares is its NRMSE^2
        resid[lg.name] = float(np.sqrt(np.sum(fin.fun[start : start + lg.q_rad.size] ** 2)))
        start += lg.q_rad.size
    held = {lg.name: nrmse(rep.simulate(lg, var, delay_steps), lg) for lg in holdout or []}
    unident, warns = judge(prob.keys, cov)
    rep.applier.restore()
    return CalibrationResult(
        variation=var,
        drive_delay_s=delay_steps * dt,
        free_keys=prob.keys,
        covariance=cov,
        delay_ci_s=delay_ci,
        residual_nrmse=resid,
        holdout_nrmse=held,
        unidentifiable=[*[k for k in HELD_KEYS if k not in free_keys], *unident],
        warnings=warns,
        cpu_time_s=time.process_time() - t0,
        evaluations=rep.evaluations,
        details={
            "continuous_delay_steps": d_cont,
            "frf_delay_steps": tau,
            "grid_delays_fitted": grid_fits,
            "search_cost": float(sol.cost),
            "cost": float(fin.cost),
            "iterations": int(sol.nfev),
            "refine_iterations": fin.iterations,
            "start_offsets_rad": [float(x) * START_UNIT_RAD for x in fin.x[p:]],
            "model_error_share": excess,
            "evaluations": stages,
        },
    )


def calibrate_to_file(
    log_paths: list[str],
    out: str,
    *,
    holdout: list[str] | None = None,
    scene: str | None = None,
    hold: list[str] | None = None,
) -> dict[str, Any]:
    """Load and check the logs, calibrate, write the calibration file; its document."""
    from badminton_twin.control.calibration_file import calibration_document, write_calibration
    from badminton_twin.control.measurement_log import load_log, refuse_same_samples
    from badminton_twin.twin.model import Twin

    bad = [k for k in hold or [] if k not in FREE_KEYS]
    if bad:
        raise ControlError(f"--hold {bad[0]}: not a fitted factor (one of {', '.join(FREE_KEYS)})")
    free = tuple(k for k in FREE_KEYS if k not in (hold or []))
    if not free:
        raise ControlError("every factor is held: nothing to calibrate")
    base = Twin(scene_path=scene)
    names = [*log_paths, *(holdout or [])]
    if len({str(p) for p in names}) != len(names):
        raise ControlError("a log is given twice (a holdout log must not also be fitted)")
    logs = [load_log(p, base.drive_limit_v) for p in log_paths]
    held = [load_log(p, base.drive_limit_v) for p in holdout or []]
    refuse_same_samples([*logs, *held])
    result = calibrate(logs, holdout=held, scene=scene, free_keys=free)
    doc = calibration_document(
        result, base.physics_fingerprint(), [str(p) for p in log_paths], [str(p) for p in holdout or []]
    )
    write_calibration(out, doc)
    return doc
