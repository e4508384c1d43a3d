"""Identification of the hit axis on the twin (Section III, Figure 4).

1. **Experiment.** The hit axis is a near double integrator, so in open loop it drifts
   out of its range. A weak PD loop (closed-loop bandwidth about 0.3 Hz, below the band)
   holds it around the middle of the safe range while a periodic random-phase multisine
   reference r, injected at the drive input, excites 0.3-60 Hz::

       u_k = r_k - kp (q_k - q_c) - kd qdot_k

   The drive voltage u never saturates (checked), and q must stay clear of the buffer
   regions of eq. (8) (checked). The other axes are locked.
2. **FRF, closed-loop unbiased.** In closed loop the input u correlates with every
   disturbance that reaches q, so the direct estimate S_uq / S_uu is biased. The
   indirect (three-signal) estimate uses the external reference instead::

       G(f) = S_rq(f) / S_ru(f)

   with Welch cross spectra (scipy.signal.csd's, in numpy: signal_lite.py) over whole
   periods of the multisine (boxcar window, no overlap, first period dropped as the
   transient), read at the excited lines only; coherences gamma^2_rq and gamma^2_ru are reported.
   q_k and u_k are paired at the same instant (the state before the physics step that
   applies u_k): for MuJoCo's semi-implicit Euler this pairing has no half-sample delay.
3. **Parametric fit.** The hit axis has no spring, so the integrator is structural:
   G(s) = N(s) / (s D(s)), deg N = n - 2, deg D = n - 1 (n = model order, relative
   degree 2). The velocity response H = s G = N / D is fitted by Sanathanan-Koerner
   iterations (linearized least squares, weighted by 1 / (|H| |D_prev|), i.e. relative
   error), then polished by nonlinear least squares on the relative complex error
   (scipy.optimize.least_squares). Unstable fitted poles are reflected into the left
   half plane. The state-space realization (controllable form, balanced) has outputs
   q = C_q x and qdot = C_q A x (C_q B = 0 at relative degree 2), D = 0.
4. **Friction** (on by default, ``control/friction.py``): constant-velocity runs give the
   Coulomb and viscous terms in volts; the fitted friction pole is replaced by the viscous
   one and the model file gains the ``"friction"`` block (the fit as fitted kept in it).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from badminton_twin.control.errors import ControlError, require_positive
from badminton_twin.control.friction import FrictionConfig, correct_friction_pole, identify_friction
from badminton_twin.control.lti import LtiModel
from badminton_twin.control.signal_lite import csd_periods, tf2ss, welch_periods
from badminton_twin.twin.model import Twin
from badminton_twin.twin.rewards import LOWER_BUFFER_RAD, UPPER_BUFFER_RAD

#: Bumped when the experiment or the fit changes (invalidates cached models).
IDENTIFY_VERSION = 3


#: Longest excitation experiment accepted (simulated seconds; 40 s take about 0.3 s).
MAX_EXPERIMENT_S = 3600.0


@dataclass(frozen=True)
class ExcitationConfig:
    """The closed-loop multisine experiment on the twin's hit axis."""

    period_s: float = 10.0  #: multisine period = Welch segment (frequency resolution 1/period)
    periods: int = 4  #: periods simulated; the first is dropped as the transient
    excited_band_hz: tuple[float, float] = (0.3, 60.0)  #: lines excited (flat amplitude spectrum)
    reference_peak_v: float = 0.15  #: peak |r| after crest-factor reduction (see the note on friction)
    centre_angle_rad: float = -math.pi / 8.0  #: q_c, the middle between the buffers of eq. (8)
    kp_v_rad: float = 0.015  #: weak PD loop: about 0.3 Hz closed-loop bandwidth
    kd_v_s_rad: float = 0.011

    def __post_init__(self) -> None:
        require_positive("period_s", self.period_s)
        if not isinstance(self.periods, int) or self.periods < 2:
            raise ControlError(
                f"periods must be an integer >= 2 (one is the transient), got {self.periods!r}"
            )
        if self.period_s * self.periods > MAX_EXPERIMENT_S:
            raise ControlError(
                f"the experiment would simulate {self.period_s * self.periods:g} s "
                f"(period_s x periods); at most {MAX_EXPERIMENT_S:g} s"
            )
        lo, hi = (float(x) for x in self.excited_band_hz)
        if not (0.0 < lo < hi) or not (math.isfinite(lo) and math.isfinite(hi)):
            raise ControlError(f"excited band must be 0 < low < high in Hz, got {self.excited_band_hz!r}")
        require_positive("reference_peak_v", self.reference_peak_v)
        require_positive("kp_v_rad", self.kp_v_rad)
        require_positive("kd_v_s_rad", self.kd_v_s_rad)


@dataclass(frozen=True)
class IdentifyConfig:
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    fit_band_hz: tuple[float, float] = (0.5, 50.0)
    order: int = 4  #: states: integrator + bearing-friction pole + the flex resonance/antiresonance pair
    sk_iterations: int = 30
    friction: FrictionConfig | None = field(default_factory=FrictionConfig)  #: None: no friction step

    def __post_init__(self) -> None:
        if not isinstance(self.order, int) or not 2 <= self.order <= 12:
            raise ControlError(f"model order must be an integer in [2, 12], got {self.order!r}")
        lo, hi = (float(x) for x in self.fit_band_hz)
        if not (0.0 < lo < hi) or not (math.isfinite(lo) and math.isfinite(hi)):
            raise ControlError(f"fit band must be 0 < low < high in Hz, got {self.fit_band_hz!r}")
        elo, ehi = self.excitation.excited_band_hz
        if lo < elo or hi > ehi:
            raise ControlError(
                f"fit band {self.fit_band_hz} Hz must lie inside the excited band {elo}-{ehi} Hz"
            )


@dataclass(frozen=True)
class ExcitationData:
    """Samples of the experiment at the physics rate (q_k, qdot_k before the step applying u_k)."""

    fs_hz: float
    period_samples: int
    r_v: np.ndarray
    u_v: np.ndarray
    q_rad: np.ndarray
    qdot_rad_s: np.ndarray
    excited_lines: np.ndarray  #: multisine line indices (frequency = index / period_s)


@dataclass(frozen=True)
class FrfEstimate:
    frequency_hz: np.ndarray
    g: np.ndarray  #: complex u -> q, rad/V
    coherence_rq: np.ndarray
    coherence_ru: np.ndarray


@dataclass(frozen=True)
class FitReport:
    order: int
    band_hz: tuple[float, float]
    relative_rms_error: float  #: sqrt(mean |G_model - G_meas|^2 / |G_meas|^2) in the band
    max_relative_error: float
    magnitude_rms_error_db: float
    phase_rms_error_deg: float
    poles_hz: list[str]  #: human-readable, e.g. "10.02 Hz, zeta 0.041"
    zeros_hz: list[str]
    sk_iterations: int


@dataclass(frozen=True)
class IdentificationResult:
    model: LtiModel
    frf: FrfEstimate
    fit: FitReport
    data: ExcitationData
    wall_time_s: float


# ---------------------------------------------------------------------------- experiment
def multisine(
    period_samples: int, fs_hz: float, band_hz: tuple[float, float], peak: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One period of a flat-spectrum random-phase multisine scaled to ``peak``.

    The crest factor is lowered by clipping iterations (clip, keep the phases, restore the
    amplitudes), so more power fits under the peak. Returns (signal, excited line indices).
    """
    period_s = period_samples / fs_hz
    k_lo = max(1, math.ceil(band_hz[0] * period_s - 1e-9))
    k_hi = min(period_samples // 2 - 1, math.floor(band_hz[1] * period_s + 1e-9))
    if k_hi < k_lo:
        raise ControlError(f"no multisine line in {band_hz} Hz at period {period_s} s")
    lines = np.arange(k_lo, k_hi + 1)
    spec = np.zeros(period_samples // 2 + 1, dtype=complex)
    spec[lines] = np.exp(2j * math.pi * rng.random(lines.size))
    x = np.fft.irfft(spec, n=period_samples)
    for _ in range(30):
        rms = np.sqrt(np.mean(x * x))
        x = np.clip(x, -1.6 * rms, 1.6 * rms)
        s = np.fft.rfft(x)
        spec[lines] = np.exp(1j * np.angle(s[lines]))
        x = np.fft.irfft(spec, n=period_samples)
    return x * (peak / np.max(np.abs(x))), lines


def run_excitation(twin: Twin, config: ExcitationConfig, rng: np.random.Generator) -> ExcitationData:
    """Run the closed-loop multisine experiment on the twin (MuJoCo physics, axes locked)."""
    dt = twin.timestep_s
    fs = 1.0 / dt
    period = round(config.period_s * fs)
    if config.excited_band_hz[1] >= 0.5 * fs:
        raise ControlError(
            f"excited band up to {config.excited_band_hz[1]:g} Hz reaches the Nyquist frequency "
            f"{0.5 * fs:g} Hz of the {dt:g} s physics step"
        )
    r1, lines = multisine(period, fs, config.excited_band_hz, config.reference_peak_v, rng)
    n = period * config.periods
    r = np.tile(r1, config.periods)
    m, d = twin.model, twin.data
    twin.reset(config.centre_angle_rad)
    twin.lock_axes(True)
    a = twin.addresses
    hq, hv, act = a.hit_qpos, a.hit_qvel, a.ctrl_hit
    qc, kp, kd = config.centre_angle_rad, config.kp_v_rad, config.kd_v_s_rad
    u = np.empty(n)
    q = np.empty(n)
    qd = np.empty(n)
    qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
    for k in range(n):
        qk = qpos[hq]
        vk = qvel[hv]
        uk = r[k] - kp * (qk - qc) - kd * vk
        q[k], qd[k], u[k] = qk, vk, uk
        ctrl[act] = uk
        mujoco.mj_step(m, d)
    ctrl[act] = 0.0
    limit = twin.drive_limit_v
    if np.max(np.abs(u)) >= limit:
        raise ControlError(
            f"the excitation saturates the drive (|u| up to {np.max(np.abs(u)):.3f} V >= {limit} V): "
            "lower the reference amplitude"
        )
    lo, hi = LOWER_BUFFER_RAD[1], UPPER_BUFFER_RAD[0]
    if q.min() <= lo or q.max() >= hi:
        raise ControlError(
            f"the excitation moved q to [{q.min():.3f}, {q.max():.3f}] rad, into a buffer region of eq. (8): "
            "lower the reference amplitude or raise the feedback"
        )
    if not np.all(np.isfinite(q)):
        raise ControlError("the excitation experiment diverged (non-finite angle)")
    return ExcitationData(fs, period, r, u, q, qd, lines)


def estimate_frf(data: ExcitationData) -> FrfEstimate:
    """Three-signal (indirect) FRF u -> q with Welch cross spectra over whole periods."""
    p = data.period_samples
    sl = slice(p, None)  # drop the first period (transient)
    r, u, q = data.r_v[sl], data.u_v[sl], data.q_rad[sl]
    # scipy.signal.csd / welch with a boxcar window over whole periods, no overlap, no detrend,
    # in numpy (signal_lite.py: bit-identical; importing scipy.signal costs more than this fit)
    fs = data.fs_hz
    f, s_rq = csd_periods(r, q, fs, p)
    _, s_ru = csd_periods(r, u, fs, p)
    _, s_rr = welch_periods(r, fs, p)
    _, s_qq = welch_periods(q, fs, p)
    _, s_uu = welch_periods(u, fs, p)
    idx = data.excited_lines
    # magnitude-squared coherence at the excited lines (elsewhere S_rr = 0)
    c_rq = np.abs(s_rq[idx]) ** 2 / (s_rr[idx] * s_qq[idx])
    c_ru = np.abs(s_ru[idx]) ** 2 / (s_rr[idx] * s_uu[idx])
    # scipy's csd(x, y) is E[conj(X) Y]: the ratio is Q/U as a transfer function
    g = s_rq[idx] / s_ru[idx]
    return FrfEstimate(f[idx], g, np.real(c_rq), np.real(c_ru))


# ---------------------------------------------------------------------------- fit
def _polyval_asc(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    """sum_i coef[i] s^i."""
    return np.polynomial.polynomial.polyval(s, coef)


def _sk_fit(
    s: np.ndarray, h: np.ndarray, nb: int, na: int, iterations: int, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Sanathanan-Koerner: H ~ N/D, N = sum b_i s^i (i <= nb), D = s^na + sum a_i s^i (i < na).

    Each iteration solves the linear least-squares problem
    min sum_k |w_k (N(s_k) - H_k D(s_k))|^2 with w_k = 1 / (|H_k| |D_prev(s_k)|).
    Returns ascending coefficients (b, a with the leading 1) and the iterations used.
    """
    d_prev = np.ones_like(s)
    a_full = np.zeros(na + 1)
    a_full[na] = 1.0
    b = np.zeros(nb + 1)
    used = 0
    for it in range(iterations):
        w = 1.0 / (np.abs(h) * np.abs(d_prev)) * (1.0 if weights is None else np.sqrt(weights))
        cols = [s**i for i in range(nb + 1)] + [-h * s**i for i in range(na)]
        m = np.stack(cols, axis=1) * w[:, None]
        rhs = h * s**na * w
        mr = np.concatenate([m.real, m.imag])
        rr = np.concatenate([rhs.real, rhs.imag])
        sol, *_ = np.linalg.lstsq(mr, rr, rcond=None)
        b_new = sol[: nb + 1]
        a_new = np.concatenate([sol[nb + 1 :], [1.0]])
        used = it + 1
        change = np.max(np.abs(a_new - a_full)) + np.max(np.abs(b_new - b))
        b, a_full = b_new, a_new
        d_prev = _polyval_asc(a_full, s)
        if change < 1e-12:
            break
    return b, a_full, used


def _stabilize(a_full: np.ndarray) -> np.ndarray:
    """Reflect right-half-plane roots of D into the left half plane (monic, ascending)."""
    roots = np.roots(a_full[::-1])
    if np.all(roots.real <= 0.0):
        return a_full
    roots = np.where(roots.real > 0.0, -roots.real + 1j * roots.imag, roots)
    return np.real(np.poly(roots))[::-1]


def _describe_roots(roots: np.ndarray) -> list[str]:
    out = []
    for r in sorted(roots, key=lambda z: (abs(z), z.imag)):
        if r.imag < -1e-9:
            continue
        wn = abs(r)
        if abs(r.imag) > 1e-9:
            out.append(f"{wn / (2 * math.pi):.3f} Hz, zeta {-r.real / wn:.4f}")
        else:
            out.append(f"real {r.real:.4g} rad/s ({-r.real / (2 * math.pi):.4g} Hz)")
    return out


def fit_model(
    frf: FrfEstimate,
    order: int,
    band_hz: tuple[float, float],
    sk_iterations: int = 30,
    weighted: bool = False,
) -> tuple[LtiModel, FitReport]:
    """Fit G(s) = N(s) / (s D(s)) of ``order`` states to the FRF inside ``band_hz`` (each line's
    relative error weighted by gamma^2 / (1 - gamma^2) of its coherence when ``weighted``, the
    inverse of its variance, capped at 1e6 so that noise-free lines weigh alike)."""
    sel = (frf.frequency_hz >= band_hz[0]) & (frf.frequency_hz <= band_hz[1])
    if np.count_nonzero(sel) < 2 * order:
        raise ControlError(f"too few FRF lines ({np.count_nonzero(sel)}) in {band_hz} Hz for order {order}")
    f = frf.frequency_hz[sel]
    g = frf.g[sel]
    w0 = 2.0 * math.pi * math.sqrt(band_hz[0] * band_hz[1])  # frequency scaling (conditioning)
    s_phys = 2j * math.pi * f
    s = s_phys / w0
    h = g * s_phys  # velocity response u -> qdot: H = N / D
    nb, na = order - 2, order - 1
    coh = np.clip(frf.coherence_rq[sel], 0.0, 1.0)  # inverse variance of the relative error, capped
    wt = np.minimum(coh / np.maximum(1.0 - coh, 1e-12), 1e6) / 1e6 if weighted else None
    b, a_full, used = _sk_fit(s, h, nb, na, sk_iterations, wt)
    a_full = _stabilize(a_full)

    def residual(theta: np.ndarray) -> np.ndarray:
        bb = theta[: nb + 1]
        aa = np.concatenate([theta[nb + 1 :], [1.0]])
        e = _polyval_asc(bb, s) / _polyval_asc(aa, s) / h - 1.0
        e = e if wt is None else e * np.sqrt(wt)
        return np.concatenate([e.real, e.imag])

    import scipy.linalg  # here, not at the top (start-up of the commands that do not fit)
    import scipy.optimize

    theta0 = np.concatenate([b, a_full[:-1]])
    sol = scipy.optimize.least_squares(residual, theta0, method="lm", xtol=1e-14, ftol=1e-14, max_nfev=2000)
    theta = sol.x if sol.cost <= 0.5 * np.sum(residual(theta0) ** 2) else theta0
    b = theta[: nb + 1]
    a_full = _stabilize(np.concatenate([theta[nb + 1 :], [1.0]]))
    # Realize in the normalized frequency s~ = s / w0 (coefficients of order one), then
    # undo the time scaling: A = w0 A~, B = w0 B~, C = C~. G = H / s = N~ / (w0 s~ D~).
    num_n = b[::-1] / (w0 * a_full[-1])
    den_n = np.polymul(a_full[::-1] / a_full[-1], [1.0, 0.0])
    a_n, b_n, c_n, d_n = tf2ss(num_n, den_n)
    if abs(float(d_n[0, 0])) > 1e-12:
        raise ControlError("internal: the fitted model is not strictly proper")  # pragma: no cover
    _, t = scipy.linalg.matrix_balance(a_n, permute=False, separate=False)
    t_inv = np.linalg.inv(t)
    a_b = w0 * (t_inv @ a_n @ t)
    b_b = w0 * (t_inv @ b_n)
    c_q = c_n @ t
    c_b = np.vstack([c_q, c_q @ a_b])  # qdot = C_q A x (C_q B = 0 at relative degree 2)
    # physical-s polynomials for the report: coefficient of s^i is c_i / w0^i
    num = (b * w0 ** -np.arange(nb + 1))[::-1]
    den = np.polymul((a_full * w0 ** -np.arange(na + 1))[::-1], [1.0, 0.0])
    model = LtiModel(a_b, b_b, c_b, np.zeros((2, 1)))
    g_model = model.frequency_response(f)[0]
    rel = np.abs(g_model - g) / np.abs(g)
    mag_db = 20.0 * np.log10(np.abs(g_model) / np.abs(g))
    ph_deg = np.degrees(np.angle(g_model / g))
    poles = np.roots(den)
    zeros = np.roots(num) if num.size > 1 else np.array([])
    report = FitReport(
        order=order,
        band_hz=(float(band_hz[0]), float(band_hz[1])),
        relative_rms_error=float(np.sqrt(np.mean(rel**2))),
        max_relative_error=float(rel.max()),
        magnitude_rms_error_db=float(np.sqrt(np.mean(mag_db**2))),
        phase_rms_error_deg=float(np.sqrt(np.mean(ph_deg**2))),
        poles_hz=_describe_roots(poles),
        zeros_hz=_describe_roots(zeros),
        sk_iterations=used,
    )
    return model, report


# ---------------------------------------------------------------------------- whole
def identify_twin(
    twin: Twin, config: IdentifyConfig | None = None, rng: np.random.Generator | None = None
) -> IdentificationResult:
    """Excite the twin in closed loop, estimate the FRF, fit the model; metadata in the model."""
    cfg = config if config is not None else IdentifyConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    t0 = time.perf_counter()
    data = run_excitation(twin, cfg.excitation, rng)
    frf = estimate_frf(data)
    model, fit = fit_model(frf, cfg.order, cfg.fit_band_hz, cfg.sk_iterations)
    exc = cfg.excitation
    meta: dict[str, Any] = {
        "source": "badminton identify: closed-loop multisine on the MuJoCo twin",
        "fit": {
            "method": "Sanathanan-Koerner + nonlinear least squares, relative error, G = N / (s D)",
            **asdict(fit),
        },
        "experiment": {
            "estimator": "three-signal (indirect): G = S_rq / S_ru, Welch over whole periods",
            "excitation": "random-phase flat multisine reference at the drive input, crest-factor reduced",
            "sample_time_s": 1.0 / data.fs_hz,
            "period_s": exc.period_s,
            "periods": exc.periods,
            "transient_periods_dropped": 1,
            "excited_band_hz": list(exc.excited_band_hz),
            "reference_peak_v": exc.reference_peak_v,
            "feedback": {
                "kp_v_rad": exc.kp_v_rad,
                "kd_v_s_rad": exc.kd_v_s_rad,
                "centre_angle_rad": exc.centre_angle_rad,
            },
            "peak_abs_u_v": float(np.max(np.abs(data.u_v))),
            "q_range_rad": [float(data.q_rad.min()), float(data.q_rad.max())],
            "min_coherence_rq_in_band": float(
                np.min(
                    frf.coherence_rq[
                        (frf.frequency_hz >= cfg.fit_band_hz[0]) & (frf.frequency_hz <= cfg.fit_band_hz[1])
                    ]
                )
            ),
        },
        "frf": {
            "frequency_hz": frf.frequency_hz.tolist(),
            "real": frf.g.real.tolist(),
            "imag": frf.g.imag.tolist(),
            "coherence": frf.coherence_rq.tolist(),
        },
    }
    model = LtiModel(model.a, model.b, model.c, model.d, metadata=meta)
    if cfg.friction is not None:
        model = correct_friction_pole(model, identify_friction(twin, cfg.friction).terms())
    return IdentificationResult(model, frf, fit, data, time.perf_counter() - t0)
