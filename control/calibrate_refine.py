"""The calibration's last stage: output error without the replay's corrector (issue 22).

The search (:mod:`.calibrate`) replays each log with a weak correction towards the measured
angle, so that a near double integrator with factors still several per cent off does not
drift away over a 10 s log. Near the optimum that correction does harm: it feeds the
encoder's quantised angle into the simulated axis, and the fitted factors inherit a
trajectory-locked error that is several times the intervals' width (the coverage of
the Newey-West intervals on it was 67 % over 20 variations).

This stage starts from the search's factors at its grid delay and fits again with the
plain replay: the logged command through the drive delay, nothing else. The quantised
angle then enters the fit only as the residual, never the simulation. Each log's start
angle is fitted too (an extra parameter per log, from its first reading): that reading is up
to half a count off, and a plain replay carries the offset through the whole log. (The start
velocity is :func:`.calibrate.start_velocity`'s: 0 from a lead-in at rest, where the mean of
the noisy velocity readings would be off by their standard error, and a plain replay would
not forget it.) By Gauss-Newton steps (the problem is all but linear there). On the twin's own logs the factors come back several times closer than
through the corrector; the intervals: :func:`.calibrate_stats.interval_covariance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from badminton_twin.control.measurement_log import MeasurementLog
from badminton_twin.twin.variation import ModelVariation


class Replayer(Protocol):
    """What the refinement needs of :class:`.calibrate.Replayer`: the replayed q of a log."""

    def simulate(
        self,
        log: MeasurementLog,
        variation: ModelVariation,
        delay_steps: float,
        *,
        corrected: bool = True,
        start_offset_rad: float = 0.0,
    ) -> np.ndarray: ...


def factors(keys: tuple[str, ...], log_factors: np.ndarray, fixed: dict[str, float]) -> ModelVariation:
    """The variation of the log-factors ``log_factors`` of ``keys``, the others ``fixed``."""
    values = dict(fixed)
    values.update({k: float(math.exp(x)) for k, x in zip(keys, log_factors, strict=True)})
    return ModelVariation(**values)


#: A log's start angle is fitted in these units (rad), from its first reading.
START_UNIT_RAD = 1e-3
#: Forward-difference steps of a log-factor and of a start angle (in START_UNIT_RAD).
DIFF_STEP = 1e-5
START_STEP = 1e-3
#: Step of the central differences of the last Jacobian (the one the intervals use). The
#: plain replay's response to the inertias and the flex stiffness has kinks finer than this
#: (each shift of a stick-slip transition of the Coulomb friction over a 10 s log), and a
#: least-squares optimum sits at one: there a one-sided slope over 1e-5 was 11-13 % off in
#: the racket and flex columns, and the intervals 3.7 times too narrow along the shallow
#: rotor/racket direction (docs/robot_data.md). The symmetric difference over 1e-4 is the
#: slope across the kink; the intervals it gives there are within 15 % of those of central
#: differences over 1e-5 and 1e-3.
CENTRAL_STEP = 1e-4
#: A Gauss-Newton step that moves no log-factor by more than this ends the refinement.
TOL = 2e-5


@dataclass
class Refined:
    x: np.ndarray  #: the log-factors, then each log's start offset (START_UNIT_RAD)
    fun: np.ndarray  #: the scaled residual there
    jac: np.ndarray
    cost: float  #: half its sum of squares
    iterations: int


class Refinement:
    """The log-factors and each log's start offset against the plain replay at one delay."""

    def __init__(
        self,
        rep: Replayer,
        logs: list[MeasurementLog],
        keys: tuple[str, ...],
        fixed: dict[str, float],
        scale: list[float],
        delay_steps: float,
    ) -> None:
        self.rep, self.logs, self.keys, self.fixed = rep, logs, keys, fixed
        self.scale, self.delay = scale, delay_steps
        self.sizes = [lg.q_rad.size for lg in logs]

    def one(self, j: int, theta: np.ndarray, start: float) -> np.ndarray:
        """Log ``j``'s scaled residual at the log-factors ``theta`` and its start offset (in
        START_UNIT_RAD)."""
        lg = self.logs[j]
        q = self.rep.simulate(
            lg,
            factors(self.keys, theta, self.fixed),
            self.delay,
            corrected=False,
            start_offset_rad=start * START_UNIT_RAD,
        )
        return (q - lg.q_rad) * self.scale[j]

    def _start(self, x: np.ndarray, j: int) -> float:
        return float(x[len(self.keys) + j])

    def residual(self, x: np.ndarray) -> np.ndarray:
        p = len(self.keys)
        return np.concatenate([self.one(j, x[:p], self._start(x, j)) for j in range(len(self.logs))])

    def jacobian(self, x: np.ndarray, r: np.ndarray, *, central: bool = False) -> np.ndarray:
        """Forward differences (``DIFF_STEP``) or ``central`` ones (``CENTRAL_STEP``, twice the
        replays): a full replay per factor, one log's replay per start angle."""
        p = len(self.keys)
        h = CENTRAL_STEP if central else DIFF_STEP
        out = np.zeros((r.size, x.size))
        for i in range(p):
            e = np.zeros_like(x)
            e[i] = h
            out[:, i] = (self.residual(x + e) - (self.residual(x - e) if central else r)) / (
                (2.0 if central else 1.0) * h
            )
        start = 0
        for j, n in enumerate(self.sizes):
            rows = slice(start, start + n)
            start += n
            s0 = self._start(x, j)
            below = self.one(j, x[:p], s0 - START_STEP) if central else r[rows]
            out[rows, p + j] = (self.one(j, x[:p], s0 + START_STEP) - below) / (
                (2.0 if central else 1.0) * START_STEP
            )
        return out

    def step(self, x: np.ndarray, r: np.ndarray, jac: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The Gauss-Newton step of ``jac`` from ``x``, halved until it lowers the cost: the
        new (x, r), or None when no step does (at the optimum to the replay's resolution)."""
        step = -np.linalg.lstsq(jac, r, rcond=None)[0]
        cost = float(r @ r)
        for _ in range(6):
            r_new = self.residual(x + step)
            if float(r_new @ r_new) < cost:
                return x + step, r_new
            step = 0.5 * step
        return None

    def fit(self, theta0: np.ndarray, max_iterations: int) -> Refined:
        """Gauss-Newton from ``theta0`` and zero start offsets (the search leaves the factors
        near the optimum), forward-difference Jacobians, until a step moves no factor by more
        than ``TOL``; then one step of the central-difference Jacobian (``CENTRAL_STEP``),
        which is the Jacobian returned (a step before x: the intervals use it)."""
        p = len(self.keys)
        x = np.concatenate([theta0, np.zeros(len(self.logs))])
        r = self.residual(x)
        iterations = 0
        while iterations < max_iterations:
            iterations += 1
            new = self.step(x, r, self.jacobian(x, r))
            if new is None:
                break
            moved = float(np.max(np.abs(new[0][:p] - x[:p])))
            x, r = new
            if moved < TOL:
                break
        jac = self.jacobian(x, r, central=True)
        new = self.step(x, r, jac)
        if new is not None:
            x, r = new
        return Refined(x, r, jac, 0.5 * float(r @ r), iterations + 1)

    def simulated(self, fit: Refined) -> list[np.ndarray]:
        """Each log's replayed q (unscaled) of ``fit``, from its residual."""
        out, start = [], 0
        for lg, s in zip(self.logs, self.scale, strict=True):
            out.append(fit.fun[start : start + lg.q_rad.size] / s + lg.q_rad)
            start += lg.q_rad.size
        return out
