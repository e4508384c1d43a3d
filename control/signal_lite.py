"""The four scipy.signal functions the identification uses, in numpy (``compare``'s start-up).

``import scipy.signal`` costs about 0.9 CPU-s on scipy 1.17 (it parses the docstrings of
hundreds of functions for their array-API notes, and imports scipy.stats), more than the
whole identification. The identification needs only Welch spectra over whole periods of
its multisine and the controllable-form realization of a transfer function, and back:

* :func:`csd_periods` / :func:`welch_periods`: ``scipy.signal.csd(x, y, fs, window="boxcar",
  nperseg=p, noverlap=0, detrend=False)`` and ``scipy.signal.welch(...)`` with the same
  arguments (density scaling, one-sided, the mean over segments, a trailing partial
  segment dropped);
* :func:`tf2ss` / :func:`ss2tf`: ``scipy.signal.tf2ss`` for one numerator and
  ``scipy.signal.ss2tf`` for one input.

Each repeats scipy's operations in scipy's order (numpy's and scipy's FFT are the same
pocketfft), so on scipy 1.17 the results are bit-identical; ``tests/test_signal_lite.py``
holds them to scipy.signal on random inputs and on the identification's own data.
"""

from __future__ import annotations

import numpy as np

from badminton_twin.control.errors import ControlError

__all__ = ["csd_periods", "ss2tf", "tf2ss", "welch_periods"]


def _segment_spectra(x: np.ndarray, fs: float, nperseg: int) -> np.ndarray:
    """The scaled FFT of each whole segment of ``x``, shape (frequency, segment)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or nperseg < 1 or x.size < nperseg:
        raise ControlError(f"a spectrum needs a 1-D signal of at least {nperseg} samples, got {x.shape}")
    win = np.ones(nperseg)  # boxcar, scaled to unit power density (scipy's ShortTimeFFT 'psd')
    fac = 1 / np.sqrt(sum(win.real**2 + win.imag**2) / (1 / fs))
    n_seg = x.size // nperseg
    seg = x[: n_seg * nperseg].reshape(n_seg, nperseg) * (win * fac)
    return np.ascontiguousarray(np.fft.rfft(seg, n=nperseg, axis=-1).T)


def _one_sided_mean(s: np.ndarray, nperseg: int) -> np.ndarray:
    s[1 : -1 if nperseg % 2 == 0 else None, :] *= 2  # every line but DC (and Nyquist) counts twice
    mean: np.ndarray = s.mean(axis=-1) if s.shape[-1] > 1 else s[:, 0]
    return mean


def csd_periods(x: np.ndarray, y: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """(f, S_xy): the cross spectral density E[conj(X) Y] averaged over whole segments."""
    if np.shape(x) != np.shape(y):
        raise ControlError(f"the two signals differ in shape: {np.shape(x)} and {np.shape(y)}")
    sx, sy = _segment_spectra(x, fs, nperseg), _segment_spectra(y, fs, nperseg)
    s_xy = _one_sided_mean(sy * sx.conj(), nperseg).astype(complex)
    return np.fft.rfftfreq(nperseg, 1 / fs), s_xy


def welch_periods(x: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """(f, S_xx): the power spectral density averaged over whole segments (real)."""
    sx = _segment_spectra(x, fs, nperseg)
    s_xx = _one_sided_mean(sx.real**2 + sx.imag**2, nperseg).astype(complex).real
    return np.fft.rfftfreq(nperseg, 1 / fs), s_xx


def tf2ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of num(s) / den(s) (coefficients in descending powers) in controller
    canonical form; leading numerator coefficients within 1e-14 of zero are dropped."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if num.ndim != 1 or den.ndim != 1 or den.size == 0 or num.size == 0:
        raise ControlError("a transfer function needs 1-D numerator and denominator coefficients")
    num, den = num / den[0], den / den[0]
    lead = 0
    while lead < num.size - 1 and abs(num[lead]) <= 1e-14:
        lead += 1
    num = num[lead:][np.newaxis, :]
    m, k = num.shape[1], den.size
    if m > k:
        raise ControlError("improper transfer function: the numerator is longer than the denominator")
    num = np.hstack((np.zeros((1, k - m)), num))
    d = np.atleast_2d(num[:, 0])
    if k == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), d.reshape(num.shape)
    a = np.r_[-np.array([den[1:]]), np.eye(k - 2, k - 1)]
    b = np.eye(k - 1, 1)
    c = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return a, b, c, d.reshape((c.shape[0], b.shape[1]))


def ss2tf(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of C (sI - A)^-1 B + D for one input: num has a row per output."""
    a, b, c, d = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (a, b, c, d))
    n = a.shape[0]
    if n == 0 or a.shape != (n, n) or b.shape != (n, 1) or c.shape[1] != n or d.shape != (c.shape[0], 1):
        raise ControlError(
            f"ss2tf needs A (n, n), B (n, 1), C (q, n), D (q, 1) with n >= 1, got "
            f"{a.shape}, {b.shape}, {c.shape}, {d.shape}"
        )
    den = np.poly(a)
    num = np.empty((c.shape[0], n + 1))
    for k in range(c.shape[0]):
        num[k] = np.poly(a - np.dot(b, np.atleast_2d(c[k, :]))) + (d[k] - 1) * den
    return num, den
