"""control/signal_lite.py against scipy.signal: the identification's spectra and realizations
without importing scipy.signal (``badminton compare``'s start-up, docs/speed.md)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from badminton_twin.control.errors import ControlError
from badminton_twin.control.identify import IdentifyConfig, estimate_frf, run_excitation
from badminton_twin.control.signal_lite import csd_periods, ss2tf, tf2ss, welch_periods
from badminton_twin.twin import Twin


def _close(a: np.ndarray, b: np.ndarray) -> None:
    """Equal to scipy's within round-off of the largest entry (on scipy 1.17 they are bit-identical)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert a.dtype == b.dtype
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * float(np.max(np.abs(b), initial=0.0)))


def _scipy_kw(fs: float, p: int) -> dict[str, object]:
    return {"fs": fs, "window": "boxcar", "nperseg": p, "noverlap": 0, "detrend": False}


@pytest.mark.parametrize(("p", "extra"), [(8, 0), (7, 3), (100, 0), (1000, 999), (64, 0)])
@pytest.mark.parametrize("segments", [1, 3])
def test_spectra_equal_scipy_welch_and_csd(p, extra, segments):
    rng = np.random.default_rng(p + extra + segments)
    fs = float(rng.choice([1000.0, 333.3, 1.0]))
    n = p * segments + extra  # a trailing partial segment is dropped, as scipy does
    x, y = rng.standard_normal(n), rng.standard_normal(n) + 0.3 * np.sin(np.arange(n))
    f, s_xy = csd_periods(x, y, fs, p)
    f_ref, s_ref = scipy.signal.csd(x, y, **_scipy_kw(fs, p))
    _close(f, f_ref)
    _close(s_xy, s_ref)
    f, s_xx = welch_periods(y, fs, p)
    f_ref, s_ref = scipy.signal.welch(y, **_scipy_kw(fs, p))
    _close(f, f_ref)
    _close(s_xx, s_ref)


def test_the_identifications_frf_equals_the_scipy_estimate():
    """The three-signal FRF of a real (short) excitation of the twin, as estimate_frf computed it
    with scipy.signal: the same lines, gain and coherences."""
    cfg = IdentifyConfig().excitation
    data = run_excitation(Twin(), type(cfg)(period_s=5.0, periods=3), np.random.default_rng(3))
    est = estimate_frf(data)
    p = data.period_samples
    r, u, q = data.r_v[p:], data.u_v[p:], data.q_rad[p:]
    kw = _scipy_kw(data.fs_hz, p)
    f, s_rq = scipy.signal.csd(r, q, **kw)
    _, s_ru = scipy.signal.csd(r, u, **kw)
    _, s_rr = scipy.signal.welch(r, **kw)
    _, s_qq = scipy.signal.welch(q, **kw)
    idx = data.excited_lines
    _close(est.frequency_hz, f[idx])
    np.testing.assert_allclose(est.g, s_rq[idx] / s_ru[idx], rtol=1e-12)
    np.testing.assert_allclose(est.coherence_rq, np.abs(s_rq[idx]) ** 2 / (s_rr[idx] * s_qq[idx]), rtol=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3, 5, 6])
@pytest.mark.parametrize("relative_degree", [0, 1, 2])
def test_tf2ss_equals_scipys(order, relative_degree):
    rng = np.random.default_rng(10 * order + relative_degree)
    den = np.concatenate([[rng.uniform(0.5, 3.0)], rng.standard_normal(order)])
    m = order + 1 - relative_degree
    num = rng.standard_normal(max(m, 1))
    for ours, ref in zip(tf2ss(num, den), scipy.signal.tf2ss(num, den), strict=True):
        _close(ours, ref)


def test_tf2ss_drops_leading_zeros_as_scipy_does():
    num, den = np.array([1e-15, 0.0, 2.0, 1.0]), np.array([0.0, 2.0, 3.0, 1.0, 0.5])
    with pytest.warns(scipy.signal.BadCoefficients):
        ref = scipy.signal.tf2ss(num, den)
    for ours, r in zip(tf2ss(num, den), ref, strict=True):
        _close(ours, r)
    for ours, r in zip(tf2ss([3.0], [2.0]), scipy.signal.tf2ss([3.0], [2.0]), strict=True):  # a gain
        _close(ours, r)


@pytest.mark.parametrize(("n", "outputs"), [(1, 1), (3, 1), (5, 2), (7, 1)])
def test_ss2tf_equals_scipys(n, outputs):
    rng = np.random.default_rng(n * outputs)
    a = rng.standard_normal((n, n))
    b = rng.standard_normal((n, 1))
    c = rng.standard_normal((outputs, n))
    d = rng.standard_normal((outputs, 1))
    for ours, ref in zip(ss2tf(a, b, c, d), scipy.signal.ss2tf(a, b, c, d), strict=True):
        _close(ours, ref)


def test_round_trip_of_a_position_model():
    """tf2ss then ss2tf gives the transfer function back (the friction correction's path)."""
    num, den = np.array([0.0, 0.0, 40.0, 2.0e4]), np.array([1.0, 25.0, 4.0e4, 1.0e4, 0.0])
    a, b, c, d = tf2ss(num, den)
    num2, den2 = ss2tf(a, b, c, d)
    # (the coefficients come back through the eigenvalues of A: round-off of the largest one)
    np.testing.assert_allclose(den2, den, rtol=0, atol=1e-12 * np.max(np.abs(den)))
    np.testing.assert_allclose(num2[0][-num.size :], num, rtol=0, atol=1e-12 * np.max(np.abs(num)))


def test_bad_input_is_a_control_error():
    with pytest.raises(ControlError, match="improper"):
        tf2ss([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ControlError, match="at least 10 samples"):
        welch_periods(np.ones(9), 1.0, 10)
    with pytest.raises(ControlError, match="differ in shape"):
        csd_periods(np.ones(20), np.ones(21), 1.0, 10)
    with pytest.raises(ControlError, match="ss2tf needs"):
        ss2tf(np.eye(2), np.ones((2, 2)), np.ones((1, 2)), np.zeros((1, 1)))
