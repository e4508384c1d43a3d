"""Figures of the model-based approach: the FRF and its fit (Figure 4), the planned motion (Figure 5)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from badminton_twin.atomic import save_figure
from badminton_twin.control.lti import LtiModel
from badminton_twin.control.planner import PlanResult
from badminton_twin.reports.layout import fixed_margins


def frf_figure(
    frequency_hz: np.ndarray,
    g_measured: np.ndarray,
    coherence: np.ndarray | None,
    model: LtiModel,
    path: str | Path,
    *,
    band_hz: tuple[float, float] | None = None,
    title: str = "FRF from drive voltage u to hit angle q",
) -> Path:
    """Figure 4: measured FRF (dashed) and the model (solid): magnitude, phase, coherence."""
    f = np.asarray(frequency_hz, dtype=float)
    f_dense = np.geomspace(f.min(), f.max(), 800)
    g_model = model.frequency_response(f_dense)[0]
    rows = 3 if coherence is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(7, 2.6 * rows), sharex=True)
    axes[0].semilogx(f, 20 * np.log10(np.abs(g_measured)), "k--", lw=1.0, label="measured (three-signal)")
    axes[0].semilogx(
        f_dense, 20 * np.log10(np.abs(g_model)), "tab:blue", lw=1.6, label=f"model, {model.n_states} states"
    )
    axes[0].set_ylabel("|q/u| [dB rad/V]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(title)
    ph_meas = np.degrees(np.unwrap(np.angle(g_measured)))
    ph_model = np.degrees(np.unwrap(np.angle(g_model)))
    # same branch for both: shift the model's unwrapped phase to the measurement's at the first line
    ph_model += 360.0 * np.round((ph_meas[0] - np.interp(f[0], f_dense, ph_model)) / 360.0)
    axes[1].semilogx(f, ph_meas, "k--", lw=1.0)
    axes[1].semilogx(f_dense, ph_model, "tab:blue", lw=1.6)
    axes[1].set_ylabel("phase [deg]")
    if coherence is not None:
        axes[2].semilogx(f, coherence, "k--", lw=1.0)
        axes[2].set_ylim(min(0.9, float(np.min(coherence)) - 0.01), 1.005)
        axes[2].set_ylabel("coherence r->q")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        if band_hz is not None:
            for b in band_hz:
                ax.axvline(b, color="tab:gray", lw=0.8, ls=":")
    axes[-1].set_xlabel("frequency [Hz]")
    # (tight_layout's, measured: left 0.84, right 0.15, top 0.36, bottom 0.61 in; a line more per title line)
    fixed_margins(fig, top=0.42 + 0.2 * title.count("\n"))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, p, dpi=120)
    plt.close(fig)
    return p


def plan_figure(
    result: PlanResult, path: str | Path, *, twin_response: dict[str, np.ndarray] | None = None
) -> Path:
    """Figure 5: the planned voltage and the predicted (and, if given, the twin's) q and qdot."""
    spec = result.spec
    t_u = np.arange(result.n_steps + 1) * result.ts_s
    u_step = np.append(result.voltages_v, result.voltages_v[-1])
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].step(t_u, u_step, where="post", color="tab:blue", label="planned u")
    for s in (-1, 1):
        axes[0].axhline(s * spec.drive_limit_v, color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("u [V]")
    axes[0].set_title(
        f"time-optimal plan: T* = {result.motion_time_s:.3f} s "
        f"(N* = {result.n_steps}, Ts = {result.ts_s:g} s), "
        f"{result.switches} switch(es)",
        fontsize=9,
    )
    axes[1].plot(result.time_s, result.q_rad, color="tab:blue", label="model prediction")
    axes[2].plot(result.time_s, result.qdot_rad_s, color="tab:blue", label="model prediction")
    if twin_response is not None:
        axes[1].plot(
            twin_response["time_s"], twin_response["q_rad"], "--", color="tab:orange", label="MuJoCo twin"
        )
        axes[2].plot(
            twin_response["time_s"],
            twin_response["qdot_rad_s"],
            "--",
            color="tab:orange",
            label="MuJoCo twin",
        )
    axes[1].axhline(spec.target_angle_rad, color="k", lw=0.8, ls=":")
    axes[2].axhline(spec.target_velocity_rad_s, color="k", lw=0.8, ls=":")
    axes[1].set_ylabel("q [rad]")
    axes[2].set_ylabel("qdot [rad/s]")
    axes[2].set_xlabel("time since the start of the motion [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, p, dpi=120)
    plt.close(fig)
    return p
