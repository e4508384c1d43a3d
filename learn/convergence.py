"""When a learning curve has converged: the criterion the summaries and the benchmark report."""

from __future__ import annotations

import numpy as np


def convergence_episode(
    total_rewards: np.ndarray, window: int = 10, tol: float = 0.2, final_window: int = 20
) -> int | None:
    """First episode (1-based) from which the running mean of ``window`` episodes stays within
    ``tol`` (relative) of the final level, the mean of the last ``final_window`` episodes.

    None if the run is shorter than ``window + final_window`` episodes or the last running
    mean is not within the band.
    """
    r = np.asarray(total_rewards, dtype=np.float64)
    if r.size < window + final_window or not np.all(np.isfinite(r)):
        return None
    final = r[-final_window:].mean()
    run = np.convolve(r, np.ones(window) / window, mode="valid")  # run[i] = mean(r[i : i + window])
    ok = np.abs(run - final) <= tol * abs(final)
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first = 0 if bad.size == 0 else int(bad[-1]) + 1
    return first + window  # the episode that ends the first window of the band
