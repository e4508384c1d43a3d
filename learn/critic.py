"""What the critics of mNAC and eNAC share: solving A [w; v] = b safely, and forgetting.

Both fit the compatible approximation by accumulating a linear system A x = b (A_0 = delta I),
solve it for the natural gradient w, and after an actor update partly forget the statistics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg


@dataclass(frozen=True)
class SolveResult:
    x: np.ndarray | None  #: None when the system was refused
    rcond: float  #: LAPACK's reciprocal condition number estimate (1-norm)
    problem: str | None  #: why it was refused


def safe_solve(A: np.ndarray, b: np.ndarray, min_rcond: float) -> SolveResult:
    """x = A^{-1} b via LU, refusing a singular, ill-conditioned or non-finite system."""
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return SolveResult(None, 0.0, "the statistics A or b hold non-finite values")
    lu, piv, info = scipy.linalg.lapack.dgetrf(A)
    if info != 0:
        return SolveResult(None, 0.0, f"A is singular (LU pivot {info} is zero)")
    anorm = float(np.abs(A).sum(axis=0).max())
    rcond, _ = scipy.linalg.lapack.dgecon(lu, anorm, norm="1")
    rcond = float(rcond)
    if not rcond >= min_rcond:
        return SolveResult(None, rcond, f"A is ill-conditioned (rcond {rcond:.2e} < {min_rcond:.0e})")
    x, info = scipy.linalg.lapack.dgetrs(lu, piv, b)
    if info != 0 or not np.all(np.isfinite(x)):
        return SolveResult(None, rcond, "the critic solution is not finite")
    return SolveResult(x, rcond, None)


def forget(
    A: np.ndarray, b: np.ndarray, z: np.ndarray, A0: np.ndarray, beta: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """After an actor update: A <- beta A + (1 - beta) A_0, b <- beta b, z <- beta z."""
    return beta * A + (1.0 - beta) * A0, beta * b, beta * z
