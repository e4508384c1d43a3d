"""The serve task: start and target states (eqs. 1-2), reward (9), absorbing set (8)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from badminton_twin.twin.errors import TwinError, require_finite, require_non_negative

#: Buffer regions of eq. (8): entering either ends the motion (mechanical safety).
LOWER_BUFFER_RAD = (-math.pi / 2.0, -3.0 * math.pi / 8.0)
UPPER_BUFFER_RAD = (math.pi / 8.0, math.pi / 4.0)


@dataclass(frozen=True)
class ServeTask:
    """Start (eq. 1) and target (eq. 2) of the hit motion, reward weights of eq. (9)."""

    start_angle_rad: float = -math.pi / 4.0
    start_velocity_rad_s: float = 0.0
    hit_angle_rad: float = 0.0
    hit_velocity_rad_s: float = 3.0
    q_weight: float = 1.0  #: Q = diag(q_weight, qdot_weight)  [paper, IV-B]
    qdot_weight: float = 10.0
    u_weight: float = 0.2  #: R  [paper, IV-B]

    def __post_init__(self) -> None:
        for name in ("start_angle_rad", "start_velocity_rad_s", "hit_angle_rad", "hit_velocity_rad_s"):
            require_finite(name, getattr(self, name))
        for name in ("q_weight", "qdot_weight", "u_weight"):
            require_non_negative(name, getattr(self, name))
        if self.hit_velocity_rad_s <= 0.0:
            raise TwinError(
                f"hit velocity must be > 0 rad/s (the racket crosses the hit angle forwards), "
                f"got {self.hit_velocity_rad_s}"
            )
        lo, hi = LOWER_BUFFER_RAD[1], UPPER_BUFFER_RAD[0]
        if not lo < self.hit_angle_rad < hi:
            raise TwinError(
                f"hit angle {self.hit_angle_rad} rad must lie between the buffer regions of eq. (8), "
                f"({lo:.4f}, {hi:.4f})"
            )
        if not lo < self.start_angle_rad < self.hit_angle_rad:
            raise TwinError(
                f"start angle {self.start_angle_rad} rad must lie in ({lo:.4f}, hit angle "
                f"{self.hit_angle_rad})"
            )

    def reward_terms(self, q: float, qdot: float, u: float) -> tuple[float, float]:
        """The two terms of eq. (9): (state term, action term); their sum is r_k."""
        eq = self.hit_angle_rad - q
        ev = self.hit_velocity_rad_s - qdot
        return -(self.q_weight * eq * eq + self.qdot_weight * ev * ev), -self.u_weight * u * u

    def reward_series(self, q: np.ndarray, qdot: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (9) at many samples at once: (state terms, action terms), arrays like ``q``.

        Equal to :meth:`reward_terms` sample by sample up to rounding: the squares are taken
        first here (``w * e**2``), the weight first there (``w * e * e``).
        """
        eq = self.hit_angle_rad - np.asarray(q, dtype=float)
        ev = self.hit_velocity_rad_s - np.asarray(qdot, dtype=float)
        u = np.asarray(u, dtype=float)
        return -(self.q_weight * eq**2 + self.qdot_weight * ev**2), -(self.u_weight * u**2)

    def reward(self, q: float, qdot: float, u: float) -> float:
        """r_k = -(chi - x_k)^T Q (chi - x_k) - R u_k^2, eq. (9)."""
        s, a = self.reward_terms(q, qdot, u)
        return s + a


def in_buffer(q: float) -> bool:
    """Whether q lies in one of the buffer regions of eq. (8)."""
    return q <= LOWER_BUFFER_RAD[1] or q >= UPPER_BUFFER_RAD[0]
