"""A steady-state Kalman filter of the identified hit-axis model, for the MPC serve.

The model (ZOH at the control period Ts)::

    x_{k+1} = Ad x_k + Bd u_eff,k + w_k,      y_k = (q, qdot)_k = C x_k + v_k

with the *effective* input the model sees: the command as the drive applies it (saturated
to +-u_max) minus the bearing's Coulomb friction (the model file's friction block, in V):

    u_eff = sat(u) - c sign(qdot)          while moving (|qdot| > v_stick)
    u_eff = sat(u) - c sign(sat(u))        at rest, when |sat(u)| > c (breaking away)
    u_eff = 0                              at rest, |sat(u)| <= c (friction holds the axis)

The sign is taken from the filter's own velocity estimate. The process noise enters at
the input (``input_noise_std_v``: what the model gets wrong about the drive, e.g. its
gain, expressed in volts) plus a small state noise; the measurement noise is the
encoder's (``angle_noise_std_rad``, ``velocity_noise_std_rad_s``). The gain is the
steady-state one (discrete algebraic Riccati equation), computed once; the filter is
the textbook predict / update pair, O(n^2) per sample.

The default input noise, 3 mV (1.5 % of the bound), was chosen on ``badminton validate``:
a filter that trusts the model this much smooths the encoder's noise out of the
velocity estimate, and the re-solves still see a 10 % weaker drive in time. With 20 mV the
MPC at a 2 % margin passed validation with a smallest sweep margin of 0.07 (the
-10 % drive gain point), with 6 mV 0.19; at a 1 % margin 20 mV failed that point,
3 mV passed every sweep and 300 of 300 combined serves.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.linalg

from badminton_twin.control.errors import ControlError, require_positive


@dataclass(frozen=True)
class FilterConfig:
    """Noise levels that set the steady-state gain (standard deviations per sample)."""

    input_noise_std_v: float = 0.003  #: model error at the input (1.5 % of the 0.2 V bound; module doc)
    state_noise_rel: float = 1e-3  #: extra state noise, relative to the input noise's effect
    angle_noise_std_rad: float = 5e-4  #: encoder angle noise and quantization
    velocity_noise_std_rad_s: float = 0.05  #: velocity estimate noise
    stick_velocity_rad_s: float = 1e-3  #: |qdot| below this counts as at rest (friction holds)

    def __post_init__(self) -> None:
        for name in ("input_noise_std_v", "angle_noise_std_rad", "velocity_noise_std_rad_s"):
            require_positive(name, getattr(self, name))
        for name in ("state_noise_rel", "stick_velocity_rad_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ControlError(f"{name} must be a finite number >= 0, got {v!r}")

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def steady_state_gain(
    ad: np.ndarray, bd: np.ndarray, c: np.ndarray, config: FilterConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(L, P): the steady-state Kalman gain (measurement update x += L (y - C x)) and the
    a-priori error covariance, from the discrete algebraic Riccati equation."""
    n = ad.shape[0]
    q_in = config.input_noise_std_v**2 * (bd @ bd.T)
    q_state = (config.state_noise_rel**2) * float(np.trace(q_in)) / n * np.eye(n)
    qn = q_in + q_state + 1e-30 * np.eye(n)
    rn = np.diag([config.angle_noise_std_rad**2, config.velocity_noise_std_rad_s**2])
    try:
        p = scipy.linalg.solve_discrete_are(ad.T, c.T, qn, rn)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ControlError(f"the Kalman filter's Riccati equation has no solution: {exc}") from None
    s = c @ p @ c.T + rn
    gain = p @ c.T @ np.linalg.inv(s)
    if not np.all(np.isfinite(gain)):
        raise ControlError("the Kalman gain is not finite")
    return gain, p


class KalmanFilter:
    """Predict with the saturated, friction-offset input; update with the encoder reading."""

    def __init__(
        self,
        ad: np.ndarray,
        bd: np.ndarray,
        c: np.ndarray,
        *,
        drive_limit_v: float,
        coulomb_v: float = 0.0,
        config: FilterConfig | None = None,
        gain: np.ndarray | None = None,
    ) -> None:
        self.config = config if config is not None else FilterConfig()
        self.ad, self.bd, self.c = ad, bd[:, 0].copy(), c
        self.drive_limit_v = require_positive("drive_limit_v", drive_limit_v)
        self.coulomb_v = float(coulomb_v)
        if gain is None:
            gain, _ = steady_state_gain(ad, bd, c, self.config)
        if gain.shape != (ad.shape[0], c.shape[0]):
            raise ControlError(f"Kalman gain must be {ad.shape[0]} x {c.shape[0]}, got {gain.shape}")
        self.gain = gain
        self.x = np.zeros(ad.shape[0])
        self._q_row, self._v_row = c[0], c[1]

    def reset(self, x0: np.ndarray) -> None:
        """Start from the known state ``x0`` (the serve starts at rest at a known angle)."""
        self.x = np.asarray(x0, dtype=float).copy()

    def effective_input(self, u_v: float) -> float:
        """What the model sees of the command ``u_v``: saturated, minus Coulomb friction."""
        lim = self.drive_limit_v
        u = lim if u_v > lim else (-lim if u_v < -lim else u_v)
        c = self.coulomb_v
        if c <= 0.0:
            return u
        v = float(self._v_row @ self.x)
        if abs(v) > self.config.stick_velocity_rad_s:
            return u - math.copysign(c, v)
        if abs(u) <= c:
            return 0.0
        return u - math.copysign(c, u)

    def predict(self, u_v: float) -> None:
        """x <- Ad x + Bd u_eff: one control period under the command ``u_v``."""
        self.x = self.ad @ self.x + self.bd * self.effective_input(u_v)

    def update(self, q_rad: float, qdot_rad_s: float) -> np.ndarray:
        """Measurement update with the encoder reading; returns the estimate."""
        innov = np.array([q_rad - self._q_row @ self.x, qdot_rad_s - self._v_row @ self.x])
        self.x = self.x + self.gain @ innov
        return self.x

    def to_json_dict(self) -> dict[str, Any]:
        """What a robot needs to run this filter (with the model's Ad, Bd, C at the period)."""
        return {
            "form": "x <- Ad x + Bd u_eff (predict); x <- x + L (y - C x) (update, y = (q, qdot))",
            "effective_input": "sat(u) - c sign(qdot_hat) moving; at rest 0 if |sat(u)| <= c, "
            "else sat(u) - c sign(u)",
            "Ad": self.ad.tolist(),
            "Bd": [[float(b)] for b in self.bd],
            "C": self.c.tolist(),
            "L": self.gain.tolist(),
            "coulomb_v": self.coulomb_v,
            "drive_limit_v": self.drive_limit_v,
            "config": self.config.to_dict(),
        }
