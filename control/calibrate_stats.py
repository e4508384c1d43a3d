"""The calibration's intervals and its verdict on what the logs determine (issue 22).

**Intervals.** The fitted log-factors' covariance is that of a parametric bootstrap of the
sensor each log states (:func:`sensor_covariance`): the fitted trajectories read again through
the encoder (its zero drawn within a count) and the stated angle noise, one Gauss-Newton step
of the refinement's central-difference Jacobian per draw. Where the residual is larger than
the sensor explains (model error: a real robot's), the excess share of it adds the residual's
Newey-West sandwich ``A^-1 B A^-1`` (:func:`covariance`; Bartlett weights out to
``NW_BANDWIDTH_S``, the logs independent): :func:`interval_covariance`. The residuals are far
from white (the quantization error is constant while the axis rests within a count and a
sawtooth while it moves), so a white-noise formula would give intervals several times too
narrow. ``tests/test_calibrate.py`` checks the intervals against a parametric bootstrap of
full refits, ``scripts/bench_calibrate.py`` their coverage.

**Unidentifiable.** A factor whose 95 % interval is wider than ``WIDE_CI``, or that
correlates above ``HIGH_CORRELATION`` with another while its interval is wider than
``TIGHT_CI``, is listed and warned of. Strong correlation alone is no defect: the rotor and
racket inertias always correlate (the axis's total inertia is what a log pins first), and a
factor known to a fraction of a per cent is determined whatever it correlates with.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import scipy.stats

from badminton_twin.control.measurement_log import MeasurementLog, sensor_resolution_rad

_log = logging.getLogger(__name__)

#: Interval half-width (relative) and correlation beyond which a parameter is unidentifiable,
#: and the half-width below which a correlation does not make it so.
WIDE_CI = 0.20
HIGH_CORRELATION = 0.95
TIGHT_CI = 0.03


#: Bartlett bandwidth of the residuals' autocovariance (s): several time constants of the
#: replay's corrector (0.3 Hz), whose slow response to the sensor noise is in every residual.
NW_BANDWIDTH_S = 2.0


def newey_west(jac: np.ndarray, resid: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J, J^T Sigma J) with Sigma the residuals' Bartlett-weighted autocovariance up to
    ``max_lag`` (the lagged products of the scores J_k r_k by FFT)."""
    g = jac * resid[:, None]
    n, p = g.shape
    lag = max(0, min(int(max_lag), n - 1))
    spec = np.fft.rfft(g, n=2 * n, axis=0)
    cross = np.fft.irfft(np.conj(spec)[:, :, None] * spec[:, None, :], n=2 * n, axis=0)[: lag + 1]
    w = 1.0 - np.arange(lag + 1) / (lag + 1.0)
    s = (
        cross[0] + np.tensordot(w[1:], cross[1:] + np.transpose(cross[1:], (0, 2, 1)), axes=1)
        if lag
        else cross[0]
    )
    return jac.T @ jac, np.asarray(s).reshape(p, p)


def covariance(
    logs: list[MeasurementLog], scale: list[float], jac: np.ndarray, resid: np.ndarray
) -> np.ndarray:
    """Sandwich covariance of the fitted parameters (columns of ``jac``, rows and ``resid`` in
    the problem's scaled units) with each log's residuals' Newey-West autocovariance."""
    p = jac.shape[1]
    a = np.zeros((p, p))
    b = np.zeros((p, p))
    start = 0
    for lg, s in zip(logs, scale, strict=True):
        rows = slice(start, start + lg.q_rad.size)
        start += lg.q_rad.size
        aa, bb = newey_west(jac[rows] / s, resid[rows] / s, round(NW_BANDWIDTH_S / lg.sample_time_s))
        a += aa
        b += bb
    a_inv = np.linalg.pinv(a)
    return a_inv @ b @ a_inv


def judge(keys: tuple[str, ...], cov: np.ndarray) -> tuple[list[str], list[str]]:
    """The factors the logs do not determine (module doc) and a warning line for each."""
    z = scipy.stats.norm.ppf(0.975)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    corr = cov / np.outer(np.maximum(sd, 1e-300), np.maximum(sd, 1e-300))
    out, warns = [], []
    for i, k in enumerate(keys):
        half = math.exp(z * sd[i]) - 1.0
        partner = [keys[j] for j in range(len(keys)) if j != i and abs(corr[i, j]) > HIGH_CORRELATION]
        if half > WIDE_CI or (partner and half > TIGHT_CI):
            out.append(k)
            why = (
                f"its 95 % interval is +-{100 * half:.0f} %"
                if half > WIDE_CI
                else f"+-{100 * half:.0f} %, correlation above {HIGH_CORRELATION} with {partner[0]}"
            )
            warns.append(
                f"the logs cannot determine {k} ({why}): excite what sets it, or hold it (--hold {k})"
            )
    for w in warns:
        _log.warning(w)
    return out, warns


#: Draws of the sensor bootstrap (:func:`sensor_covariance`), taken in chunks of _CHUNK.
SENSOR_DRAWS = 400
_CHUNK = 100


def sensor_covariance(
    jac: np.ndarray,
    q_fitted: list[np.ndarray],
    logs: list[MeasurementLog],
    scale: list[float],
    rng: np.random.Generator,
) -> tuple[np.ndarray, float]:
    """The fit's covariance under the sensor each log states, by a parametric bootstrap
    conditioned on the logged commands: every draw reads the fitted trajectories
    ``q_fitted`` through the encoder (its zero drawn uniformly within a count, as a real
    encoder's sits anywhere relative to the axis) plus the stated white angle noise, and
    takes the Gauss-Newton step (``jac``: the plain replay's, start angles included) that
    those readings give. Also the 95th percentile of the draws' residual sum of squares."""
    pinv = np.linalg.pinv(jac)
    steps = np.zeros((SENSOR_DRAWS, jac.shape[1]))
    ss = np.zeros(SENSOR_DRAWS)
    start = 0
    for q, lg, s in zip(q_fitted, logs, scale, strict=True):
        res = sensor_resolution_rad(lg)
        noise = lg.metadata.get("angle_noise_std_rad")
        p_log = pinv[:, start : start + q.size].T
        start += q.size
        for b in range(0, SENSOR_DRAWS, _CHUNK):  # a chunk of draws at once
            rows = slice(b, min(b + _CHUNK, SENSOR_DRAWS))
            qm = np.broadcast_to(q, (rows.stop - b, q.size))
            if isinstance(noise, int | float) and noise > 0:
                qm = qm + float(noise) * rng.standard_normal(qm.shape)
            if res > 0.0:
                off = rng.uniform(-0.5, 0.5, (rows.stop - b, 1)) * res
                qm = res * np.floor((qm + off) / res + 0.5) - off
            r = (q - qm) * s
            steps[rows] -= r @ p_log
            ss[rows] += np.einsum("ij,ij->i", r, r)
    return np.atleast_2d(np.cov(steps, rowvar=False)), float(np.percentile(ss, 95))


def interval_covariance(
    logs: list[MeasurementLog],
    scale: list[float],
    jac: np.ndarray,
    resid: np.ndarray,
    q_fitted: list[np.ndarray],
    rng: np.random.Generator,
) -> tuple[np.ndarray, float]:
    """The intervals' covariance: the sensor's (:func:`sensor_covariance`) plus, for the share
    ``f`` of the residual's sum of squares beyond the sensor's 95th percentile (model error:
    0 on the twin's own logs but in one draw of twenty), ``f`` times the residual's
    Newey-West sandwich (:func:`covariance`). Returns it and ``f``."""
    cov_s, floor = sensor_covariance(jac, q_fitted, logs, scale, rng)
    total = float(resid @ resid)
    excess = max(0.0, 1.0 - floor / total) if total > 0.0 else 0.0
    if excess == 0.0:
        return cov_s, 0.0
    return cov_s + excess * covariance(logs, scale, jac, resid), excess
