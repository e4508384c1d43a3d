"""What the controller sees: the hit-axis encoder and a velocity estimate.

Off by default (an ideal sensor). Quantization and noise are seeded through the
``numpy.random.Generator`` the caller passes in, so a seed gives the same readings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from badminton_twin.twin.errors import TwinError, require_non_negative

VelocityEstimator = Literal["ideal", "backward_difference"]


@dataclass(frozen=True)
class EncoderConfig:
    """Encoder and velocity estimator of the hit axis.

    ``counts_per_rev``: None for an ideal (unquantized) angle, else the encoder's counts
    per revolution (e.g. 4 * 2500 for a 2500-line quadrature encoder).
    ``velocity_estimator``: "ideal" reads the joint velocity (plus noise);
    "backward_difference" differentiates the measured angle over the control period,
    as a drive without a tachometer does.
    """

    counts_per_rev: int | None = None
    angle_noise_std_rad: float = 0.0
    velocity_noise_std_rad_s: float = 0.0
    velocity_estimator: VelocityEstimator = "ideal"

    def __post_init__(self) -> None:
        if self.counts_per_rev is not None and (
            not isinstance(self.counts_per_rev, int) or self.counts_per_rev <= 0
        ):
            raise TwinError(f"counts_per_rev must be a positive integer, got {self.counts_per_rev!r}")
        require_non_negative("angle_noise_std_rad", self.angle_noise_std_rad)
        require_non_negative("velocity_noise_std_rad_s", self.velocity_noise_std_rad_s)
        if self.velocity_estimator not in ("ideal", "backward_difference"):
            raise TwinError(
                "velocity_estimator must be 'ideal' or 'backward_difference', "
                f"got {self.velocity_estimator!r}"
            )

    @property
    def ideal(self) -> bool:
        return (
            self.counts_per_rev is None
            and self.angle_noise_std_rad == 0.0
            and self.velocity_noise_std_rad_s == 0.0
            and self.velocity_estimator == "ideal"
        )

    @property
    def noisy(self) -> bool:
        """Whether a reading draws from the generator (its angle or its velocity is noisy)."""
        return self.angle_noise_std_rad > 0.0 or self.velocity_noise_std_rad_s > 0.0


class Encoder:
    """Turns the true (q, qdot) into the reading (q_meas, qdot_meas) at the control rate.
    ``rng`` may be None for an encoder that draws nothing (:attr:`EncoderConfig.noisy` false)."""

    def __init__(self, config: EncoderConfig, rng: np.random.Generator | None, dt_s: float) -> None:
        if rng is None and config.noisy:
            raise TwinError("a noisy encoder needs a numpy.random.Generator")
        self.config = config
        self.rng = rng
        self.dt_s = dt_s
        self._ideal = config.ideal
        self._resolution = 2.0 * math.pi / config.counts_per_rev if config.counts_per_rev is not None else 0.0
        self._last_q: float | None = None

    def reset(self) -> None:
        self._last_q = None

    def _rng(self) -> np.random.Generator:
        if self.rng is None:
            raise TwinError("a noisy encoder needs a numpy.random.Generator")
        return self.rng

    @property
    def quantized(self) -> bool:
        """Whether a reading rounds to counts (then a non-finite angle raises in :meth:`read`)."""
        return self._resolution > 0.0

    def skip(self, n: int) -> None:
        """Advance the generator as ``n`` readings would, without reading (for an open-loop
        profile, whose voltages read no sensor: the serve's motion loop in C,
        ``twin/step/serve_loops.py``). The draws are the same standard normals as
        :meth:`read`'s, so the generator ends where ``n`` readings leave it."""
        c = self.config
        draws = n * ((c.angle_noise_std_rad > 0.0) + (c.velocity_noise_std_rad_s > 0.0))
        if draws > 0:
            self._rng().standard_normal(draws)

    def read(self, q: float, qdot: float) -> tuple[float, float]:
        if self._ideal:
            return q, qdot
        c = self.config
        qm = q
        if c.angle_noise_std_rad > 0.0:
            qm += c.angle_noise_std_rad * self._rng().standard_normal()
        if self._resolution > 0.0:
            qm = self._resolution * math.floor(qm / self._resolution + 0.5)
        if c.velocity_estimator == "backward_difference":
            vm = 0.0 if self._last_q is None else (qm - self._last_q) / self.dt_s
        else:
            vm = qdot
        if c.velocity_noise_std_rad_s > 0.0:
            vm += c.velocity_noise_std_rad_s * self._rng().standard_normal()
        self._last_q = qm
        return qm, vm
