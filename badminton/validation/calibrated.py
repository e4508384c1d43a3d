"""Validation on a calibrated twin (``validate --calibration FILE [--mismatch stated|calibration]``).

The calibrated twin is the base (its factors applied to the scene's model, its dead time added
to every serve's drive delay). ``--mismatch stated`` (the default) then draws the hand-set
mismatch ranges around it; ``--mismatch calibration`` draws the model factors from the
calibration's confidence region instead: the 99 % ellipsoid of its fitted log-factors,
correlations kept (``x = L z``, ``z`` standard normal with ``|z|^2`` below the 99 % point of
chi-square with k degrees of freedom, ``L L^T`` the covariance), the held factors (the drive
gain, the common bearing factor) at the calibrated values; the sweeps of the fitted factors
run over each one's extent on the ellipsoid. The sensor, timing and release mismatches keep
their stated ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.stats

from badminton_twin.study.errors import StudyError
from badminton_twin.study.parameters import Distribution, Values
from badminton_twin.twin import ModelVariation

MISMATCHES = ("stated", "calibration")
ELLIPSOID = 0.99


@dataclass(frozen=True)
class CalibratedMismatch:
    file: str
    factors: tuple[tuple[str, float], ...]  #: the calibrated base (ModelVariation keys)
    drive_delay_s: float
    keys: tuple[str, ...]  #: the fitted factors (the ellipsoid's axes)
    covariance: tuple[tuple[float, ...], ...]  #: of their natural logarithms
    mismatch: str = "stated"

    @classmethod
    def of(cls, calibration: Any, mismatch: str) -> CalibratedMismatch:
        if mismatch == "calibration" and not calibration.free_keys:
            raise StudyError(
                f"--mismatch calibration: {calibration.path} fits no factor (every one held, its covariance "
                "empty): there is no confidence region to draw the model mismatch from; use --mismatch stated"
            )
        factors = tuple(zip(ModelVariation.KEYS, calibration.variation.as_tuple(), strict=True))
        cov = tuple(tuple(float(x) for x in row) for row in np.asarray(calibration.covariance))
        return cls(
            calibration.path,
            factors,
            float(calibration.drive_delay_s),
            tuple(calibration.free_keys),
            cov,
            mismatch,
        )

    def radius2(self) -> float:
        return float(scipy.stats.chi2.ppf(ELLIPSOID, max(len(self.keys), 1)))

    def sweeps(self, sweeps: tuple[tuple[str, Distribution], ...]) -> tuple[tuple[str, Distribution], ...]:
        """The stated sweeps, those of the model factors replaced by the ellipsoid's extent."""
        if self.mismatch != "calibration":
            return sweeps
        keep = tuple((n, d) for n, d in sweeps if n not in ModelVariation.KEYS)
        r2 = self.radius2()
        cov = np.asarray(self.covariance)
        model = []
        for i, k in enumerate(self.keys):
            half = math.sqrt(r2 * max(float(cov[i, i]), 0.0))
            model.append((k, Values((math.exp(-half), 1.0, math.exp(half)))))
        return (*model, *keep)

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """The model factors of one combined draw, relative to the calibrated base."""
        out = dict.fromkeys(ModelVariation.KEYS, 1.0)
        if not self.keys:
            return out
        cov = np.asarray(self.covariance)
        lam, vec = np.linalg.eigh(cov)
        chol = vec * np.sqrt(np.clip(lam, 0.0, None))
        r2 = self.radius2()
        while True:
            z = rng.standard_normal(len(self.keys))
            if float(z @ z) <= r2:
                break
        for k, x in zip(self.keys, chol @ z, strict=True):
            out[k] = float(math.exp(x))
        return out

    def describe(self) -> str:
        if self.mismatch == "calibration":
            return f"calibration ({self.file}: its {100 * ELLIPSOID:.0f} % ellipsoid of {len(self.keys)} fitted factors, correlations kept)"
        return f"stated (the hand-set ranges, around the calibrated twin of {self.file})"

    def to_dict(self) -> dict[str, Any]:
        return {
            "mismatch": self.mismatch,
            "distribution": self.describe(),
            "calibration": self.file,
            "factors": dict(self.factors),
            "drive_delay_s": self.drive_delay_s,
        }
