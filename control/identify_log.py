"""The paper's identification (Section III) on measured logs (``badminton identify --log``).

The FRF is estimated over whole multisine periods of the log (the first dropped as the
transient), at the lines its metadata says were excited:

* a closed-loop log with its ``ref`` column by the three-signal (indirect) estimate of
  :func:`.identify.estimate_frf`, ``G = S_rq / S_ru``;
* an open-loop log (no ``ref``) by the direct H1 estimate ``G = S_uq / S_uu``.

The parametric fit is :func:`.identify.fit_model` with each line's relative error weighted by
its coherence. A friction log (PI velocity loop, ``experiment: friction``) gives the friction
block: its constant-reference stretches, after ``settle_s``, are regressed as in
:mod:`.friction`. The twin's own identification with realistic sensing or a variation runs
the same experiments on the twin through :func:`.excite.run_on_twin` and this estimator.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from badminton_twin.control.errors import ControlError
from badminton_twin.control.excite import design_frf, design_friction, run_on_twin
from badminton_twin.control.friction import (
    MAX_STRETCH_ACCEL_RAD_S2,
    FrictionConfig,
    FrictionEstimate,
    FrictionStretch,
    correct_friction_pole,
    regress_friction,
)
from badminton_twin.control.identify import (
    ExcitationData,
    FrfEstimate,
    IdentificationResult,
    IdentifyConfig,
    estimate_frf,
    fit_model,
)
from badminton_twin.control.lti import LtiModel
from badminton_twin.control.measurement_log import LogError, MeasurementLog
from badminton_twin.twin.model import Twin
from badminton_twin.twin.sensors import EncoderConfig
from badminton_twin.twin.variation import ModelVariation


@dataclass(frozen=True)
class LogIdentification:
    result: IdentificationResult
    estimator: str
    friction: FrictionEstimate | None


def _lines(log: MeasurementLog, period: int) -> np.ndarray:
    band = log.metadata.get("excited_band_hz")
    period_s = period * log.sample_time_s
    if band is not None and not (
        isinstance(band, list)
        and len(band) == 2
        and all(isinstance(b, int | float) and not isinstance(b, bool) and math.isfinite(b) for b in band)
        and 0 <= band[0] < band[1]
    ):
        raise LogError(
            f"log {log.name}: metadata excited_band_hz must be [lo, hi] Hz, 0 <= lo < hi, got {band!r}"
        )
    if isinstance(band, list):
        k_lo = max(1, math.ceil(float(band[0]) * period_s - 1e-9))
        k_hi = min(period // 2 - 1, math.floor(float(band[1]) * period_s + 1e-9))
        if k_hi >= k_lo:
            return np.arange(k_lo, k_hi + 1)
    x = log.ref if log.ref is not None else log.u_v  # the lines the input carries
    spec = np.abs(np.fft.rfft(x[:period]))
    lines = np.flatnonzero(spec > 1e-3 * spec.max())
    return lines[lines > 0]


def _skip(log: MeasurementLog, n: int) -> MeasurementLog:
    """The log without its first ``n`` samples (a lead-in at rest)."""
    from dataclasses import replace

    cut = {k: getattr(log, k)[n:] for k in ("t_s", "u_v", "q_rad")}
    for k in ("qdot_rad_s", "ref"):
        v = getattr(log, k)
        cut[k] = None if v is None else v[n:]
    return replace(log, **cut)


def frf_from_log(
    log: MeasurementLog, period_s: float | None = None
) -> tuple[FrfEstimate, str, ExcitationData]:
    """The FRF u -> q of an frf log (indirect with ``ref``, H1 without) and the estimator's name."""
    p_s = period_s if period_s is not None else log.metadata.get("period_s")
    if isinstance(p_s, bool) or not isinstance(p_s, int | float) or not p_s > 0:
        raise LogError(f"log {log.name}: the multisine period is not known (metadata period_s, or --period)")
    if not p_s <= log.duration_s / 2:  # also inf: two whole periods at least
        log.require_duration(2 * float(p_s), f"an FRF over whole {p_s:g} s periods (two at least)")
    period = round(float(p_s) / log.sample_time_s)
    lead = log.metadata.get("lead_in_s", 0.0)
    if isinstance(lead, bool) or not isinstance(lead, int | float) or not 0 <= lead < log.duration_s:
        raise LogError(
            f"log {log.name}: metadata lead_in_s must be in [0, {log.duration_s:g}) s, got {lead!r}"
        )
    if lead > 0:
        log = _skip(log, round(float(lead) / log.sample_time_s))
    log.require_duration(
        2 * period * log.sample_time_s, f"an FRF over whole {p_s:g} s periods (two at least)"
    )
    n = (log.t_s.size // period) * period
    lines = _lines(log, period)
    if lines.size < 4:
        raise LogError(f"log {log.name}: fewer than 4 excited lines in the multisine period")
    fs = 1.0 / log.sample_time_s
    qd = log.qdot_rad_s if log.qdot_rad_s is not None else np.gradient(log.q_rad, log.sample_time_s)
    closed = log.ref is not None
    r = log.ref[:n] if log.ref is not None else log.u_v[:n]
    spec = np.abs(np.fft.rfft(r[:period]))
    if not spec[lines].max() > 1e-9 * max(float(spec.max()), 1e-300):  # zero, or no power on the lines
        raise LogError(
            f"log {log.name}: its {'ref' if closed else 'u_V'} column carries no multisine on the excited "
            "lines: nothing to estimate an FRF from"
        )
    data = ExcitationData(fs, period, r, log.u_v[:n], log.q_rad[:n], qd[:n], lines)
    if closed:
        return estimate_frf(data), "three-signal (indirect): G = S_rq / S_ru, Welch over whole periods", data
    kw: dict[str, Any] = {"fs": fs, "window": "boxcar", "nperseg": period, "noverlap": 0, "detrend": False}
    u, q = log.u_v[period:n], log.q_rad[period:n]
    f, s_uq = scipy.signal.csd(u, q, **kw)
    _, s_uu = scipy.signal.welch(u, **kw)
    _, s_qq = scipy.signal.welch(q, **kw)
    coh = np.real(np.abs(s_uq[lines]) ** 2 / (s_uu[lines] * s_qq[lines]))
    frf = FrfEstimate(f[lines], s_uq[lines] / s_uu[lines], coh, np.ones(lines.size))
    return frf, "direct H1 (open loop): G = S_uq / S_uu, Welch over whole periods", data


def friction_from_log(log: MeasurementLog, config: FrictionConfig | None = None) -> FrictionEstimate:
    """Coulomb and viscous terms from a friction log's constant-reference stretches."""
    cfg = config if config is not None else FrictionConfig()
    if log.ref is None or log.loop is None or log.loop.kind != "pi_velocity":
        raise LogError(f"friction log {log.name} must be a pi_velocity loop log with its ref column (rad/s)")
    dt = log.sample_time_s
    ref = log.ref
    v = log.qdot_rad_s if log.qdot_rad_s is not None else np.gradient(log.q_rad, dt)
    edges = np.flatnonzero(np.diff(ref) != 0.0) + 1
    bounds = np.concatenate([[0], edges, [ref.size]])
    settle = round(cfg.settle_s / dt)
    stretches = []
    for a, b in itertools.pairwise(bounds):
        if ref[a] == 0.0 or (b - a - settle) * dt < cfg.measure_min_s:
            continue
        s = slice(a + settle, b)
        vs = v[s]
        t = np.arange(vs.size) * dt
        accel = float(np.polyfit(t, vs, 1)[0])
        if abs(accel) > MAX_STRETCH_ACCEL_RAD_S2:
            continue  # the loop did not hold the speed
        stretches.append(
            FrictionStretch(
                float(ref[a]),
                float(np.mean(vs)),
                float(np.mean(log.u_v[s])),
                vs.size * dt,
                accel,
                (float(log.q_rad[s].min()), float(log.q_rad[s].max())),
            )
        )
    try:
        return regress_friction(stretches)
    except ControlError as exc:
        raise LogError(f"friction log {log.name}: {exc}") from None


def identify_from_log(
    log: MeasurementLog,
    config: IdentifyConfig,
    friction_log: MeasurementLog | None = None,
    period_s: float | None = None,
) -> LogIdentification:
    """FRF, coherence-weighted fit and (with ``friction_log``) the friction block."""
    t0 = time.perf_counter()
    frf, estimator, data = frf_from_log(log, period_s)
    model, fit = fit_model(frf, config.order, config.fit_band_hz, config.sk_iterations, weighted=True)
    sel = (frf.frequency_hz >= config.fit_band_hz[0]) & (frf.frequency_hz <= config.fit_band_hz[1])
    if not np.any(sel):
        raise LogError(f"log {log.name}: no excited line in the fit band {config.fit_band_hz} Hz")
    meta: dict[str, Any] = {
        "source": f"badminton identify --log {log.name}",
        "fit": {
            "method": "Sanathanan-Koerner + nonlinear least squares, relative error weighted by coherence",
            **fit.__dict__,
        },
        "experiment": {
            "estimator": estimator,
            "log": log.name,
            "sample_time_s": log.sample_time_s,
            "period_s": data.period_samples * log.sample_time_s,
            "periods": log.t_s.size // data.period_samples,
            "transient_periods_dropped": 1,
            "loop": None if log.loop is None else log.loop.to_dict(),
            "peak_abs_u_v": float(np.max(np.abs(log.u_v))),
            "q_range_rad": [float(log.q_rad.min()), float(log.q_rad.max())],
            "min_coherence_rq_in_band": float(np.min(frf.coherence_rq[sel])),
        },
        "frf": {
            "frequency_hz": frf.frequency_hz.tolist(),
            "real": frf.g.real.tolist(),
            "imag": frf.g.imag.tolist(),
            "coherence": frf.coherence_rq.tolist(),
        },
    }
    model = LtiModel(model.a, model.b, model.c, model.d, metadata=meta)
    friction = None
    if friction_log is not None:
        friction = friction_from_log(friction_log, config.friction)
        terms = friction.terms()
        terms.details["log"] = friction_log.name
        model = correct_friction_pole(model, terms)
    return LogIdentification(
        IdentificationResult(model, frf, fit, data, time.perf_counter() - t0), estimator, friction
    )


def identify_twin_measured(
    config: IdentifyConfig,
    seed: int,
    *,
    scene: str | None = None,
    variation: ModelVariation | None = None,
    drive_delay_s: float = 0.0,
    encoder: EncoderConfig | None = None,
    noise_seed: int = 0,
) -> LogIdentification:
    """The twin's identification as a robot's: the frf (and friction) experiments played on the
    twin (``variation``, sensor ``encoder``) and the logs identified by :func:`identify_from_log`."""
    from badminton_twin.control.measurement_log import MeasurementLog as Log

    twin = Twin(scene_path=scene, variation=variation)
    enc = encoder if encoder is not None else EncoderConfig()
    rng = np.random.default_rng(noise_seed)
    steps = round(drive_delay_s / twin.timestep_s)
    nominal = Twin(scene_path=scene)

    def as_log(exc: Any) -> MeasurementLog:
        cols, meta, _ = run_on_twin(exc, twin, enc, rng, steps)
        return Log(
            cols["t_s"],
            cols["u_V"],
            cols["q_rad"],
            cols["qdot_rad_s"],
            cols["ref"],
            exc.sample_time_s,
            exc.experiment,
            exc.loop,
            meta,
            f"<twin {exc.experiment}>",
        )

    frf_log = as_log(design_frf(nominal, config.excitation, np.random.default_rng(seed)))
    fric = as_log(design_friction(nominal, config.friction)) if config.friction is not None else None
    return identify_from_log(frf_log, config, fric)


def identify_measured_to_file(
    config: IdentifyConfig,
    seed: int,
    out: str,
    *,
    log: str | None = None,
    friction_log: str | None = None,
    period_s: float | None = None,
    scene: str | None = None,
    variation: ModelVariation | None = None,
    drive_delay_s: float = 0.0,
    encoder: EncoderConfig | None = None,
    noise_seed: int = 0,
    calibration: dict[str, Any] | None = None,
) -> LogIdentification:
    """``identify --log`` (the logs) or the twin measured as a robot; the model written to ``out``
    (recording ``calibration``, the record of the calibrated twin identified, if any)."""
    from badminton_twin.control.lti import save_model_file
    from badminton_twin.control.measurement_log import load_log

    if log is not None:
        limit = Twin(scene_path=scene).drive_limit_v
        frf_log = load_log(log, limit)
        fric = load_log(friction_log, limit) if friction_log is not None else None
        found = identify_from_log(frf_log, config, fric, period_s)
    else:
        found = identify_twin_measured(
            config,
            seed,
            scene=scene,
            variation=variation,
            drive_delay_s=drive_delay_s,
            encoder=encoder,
            noise_seed=noise_seed,
        )
    if calibration is not None:
        found.result.model.metadata["calibration"] = calibration
    save_model_file(found.result.model, out)
    return found
