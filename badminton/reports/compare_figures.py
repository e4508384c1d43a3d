"""Figures 5, 7, 8, 9 and 10 of the paper, regenerated from serves on the twin (matplotlib, Agg)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import save_figure
from badminton_twin.reports.compare_report import COLUMNS
from badminton_twin.reports.layout import fixed_margins
from badminton_twin.twin import ServeTask, ServeTrace


def _pyplot() -> Any:
    """matplotlib's pyplot (Agg), imported when a figure is drawn: the helpers below that draw
    nothing (the policies, the switching curve) leave the caller free of matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def warm_up() -> None:
    """Import matplotlib now: a worker job for the time its process would wait for work."""
    _pyplot()


def _motion_window(trace: ServeTrace, after_s: float = 0.03) -> np.ndarray:
    """Samples from the controller's start until shortly after the hit angle is crossed."""
    t = trace.time_s
    moving = np.flatnonzero(trace.phase >= 1)
    if moving.size == 0:
        return np.zeros(t.size, dtype=bool)
    start = t[moving[0]] - 0.01
    after = np.flatnonzero(trace.phase == 2)
    stop = (t[after[0]] if after.size else t[-1]) + after_s
    return (t >= start) & (t <= stop)


def hit_motion(
    trace: ServeTrace, task: ServeTask, title: str, path: str | Path, *, limit_v: float = 0.2
) -> Path:
    """Figure 5 / 7: drive voltage, hit angle and hit velocity against time since the start."""
    plt = _pyplot()
    sel = _motion_window(trace)
    t = trace.time_s[sel] - trace.t_start_s
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].step(t, trace.u_cmd[sel], where="post", color="tab:blue", label="commanded u")
    axes[0].step(
        t, trace.u_applied[sel], where="post", color="tab:orange", lw=1, ls="--", label="applied (drive)"
    )
    for s in (-1, 1):
        axes[0].axhline(s * limit_v, color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("u [V]")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].plot(t, trace.q[sel], color="tab:green", label="q")
    axes[1].axhline(
        task.hit_angle_rad, color="r", lw=0.8, ls="--", label=f"target q = {task.hit_angle_rad:g} rad"
    )
    axes[1].set_ylabel("q [rad]")
    axes[2].plot(t, trace.qdot[sel], color="tab:purple", label="qdot")
    axes[2].axhline(
        task.hit_velocity_rad_s,
        color="r",
        lw=0.8,
        ls="--",
        label=f"target qdot = {task.hit_velocity_rad_s:g} rad/s",
    )
    axes[2].set_ylabel("qdot [rad/s]")
    axes[2].set_xlabel("time since the start of the motion [s]")
    axes[2].legend(loc="upper right", fontsize=8)
    for i, ax in enumerate(axes):
        ax.axvline(
            trace.t_hit_s - trace.t_start_s,
            color="0.5",
            lw=0.8,
            ls="-.",
            label="t_h: the shuttle at the hit point" if i == 1 else None,
        )
        ax.grid(alpha=0.3)
    axes[1].legend(loc="lower right", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    fixed_margins(fig)  # (tight_layout's, measured: left 0.79, right 0.15-0.24, top 0.34, bottom 0.59 in)
    path = Path(path)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def immediate_rewards(traces: Mapping[str, ServeTrace], path: str | Path) -> Path:
    """Figure 8: the immediate rewards r_k of eq. (9) of each controller, with their sums."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, tr in traces.items():
        t = tr.reward_time_s - tr.t_start_s
        ax.step(t, tr.reward, where="post", label=f"{label} (total {tr.reward.sum():.0f})")
    ax.set_xlabel("time since the start of the motion [s]")
    ax.set_ylabel("r_k, eq. (9)")
    ax.set_title("Immediate rewards (Figure 8)")
    ax.grid(alpha=0.3)
    ax.legend()
    fixed_margins(fig, left=0.95)  # (reward ticks of up to five characters)
    path = Path(path)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def bang_bang_switching_curve(v: np.ndarray, accel: float, task: ServeTask) -> np.ndarray:
    """q on the switching curve through the target of the double integrator (|qddot| <= a).

    Below the target speed the curve is the +a arc into the target, above it the -a arc:
    q_sw(v) = q_T - |v^2 - v_T^2| / (2 a).
    """
    return task.hit_angle_rad - np.abs(v**2 - task.hit_velocity_rad_s**2) / (2.0 * accel)


def _bang_bang_u(q: float, qdot: float, *, accel: float, limit_v: float, q_t: float, v_t: float) -> float:
    q_sw = q_t - abs(qdot * qdot - v_t**2) / (2.0 * accel)
    return limit_v if q < q_sw else -limit_v


def bang_bang_policy(accel: float, limit_v: float, task: ServeTask) -> Callable[[float, float], float]:
    """The time-optimal feedback law of the friction- and resonance-free double integrator
    (a picklable function: the figures may be drawn in another process)."""
    return functools.partial(
        _bang_bang_u, accel=accel, limit_v=limit_v, q_t=task.hit_angle_rad, v_t=task.hit_velocity_rad_s
    )


def policy_map(
    policy: Callable[[float, float], float],
    trajectory: tuple[np.ndarray, np.ndarray],
    task: ServeTask,
    title: str,
    path: str | Path,
    *,
    limit_v: float = 0.2,
    switching_curve: tuple[np.ndarray, np.ndarray] | None = None,
    q_range: tuple[float, float] = (-3 * math.pi / 8, math.pi / 8),
    qdot_range: tuple[float, float] = (-1.0, 8.0),
) -> Path:
    """Figure 9 / 10: u(q, qdot) over the state box, the state trajectory on top."""
    plt = _pyplot()
    qs = np.linspace(*q_range, 121)
    vs = np.linspace(*qdot_range, 121)
    batch = getattr(policy, "batch", None)  # every point in one call, where the policy can
    if batch is not None:
        grid = np.asarray(batch(np.stack(np.meshgrid(qs, vs), axis=-1).reshape(-1, 2))).reshape(
            vs.size, qs.size
        )
    else:
        grid = np.array([[policy(float(q), float(v)) for q in qs] for v in vs])
    fig, ax = plt.subplots(figsize=(7, 5))
    mesh = ax.pcolormesh(
        qs, vs, np.clip(grid, -limit_v, limit_v), cmap="coolwarm", vmin=-limit_v, vmax=limit_v, shading="auto"
    )
    fig.colorbar(mesh, ax=ax, label="u [V] (saturated by the drive)")
    ax.plot(trajectory[0], trajectory[1], color="k", lw=2, label="state trajectory of the serve")
    if switching_curve is not None:
        ax.plot(
            switching_curve[0], switching_curve[1], color="yellow", lw=1.5, ls="--", label="switching curve"
        )
    ax.plot([task.start_angle_rad], [task.start_velocity_rad_s], "o", color="k", label="x_0")
    ax.plot(
        [task.hit_angle_rad], [task.hit_velocity_rad_s], "*", color="lime", ms=14, mec="k", label="target chi"
    )
    ax.set_xlim(*q_range)
    ax.set_ylim(*qdot_range)
    ax.set_xlabel("q [rad]")
    ax.set_ylabel("qdot [rad/s]")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    fixed_margins(fig, left=0.75, top=0.55)  # (a title of two lines; tight_layout's: left 0.66, right 0.25)
    path = Path(path)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def motion_trajectory(trace: ServeTrace) -> tuple[np.ndarray, np.ndarray]:
    """(q, qdot) from the start of the motion to the hit."""
    sel = trace.phase == 1
    return trace.q[sel], trace.qdot[sel]


def motions_overlay(
    traces: Mapping[str, ServeTrace], task: ServeTask, title: str, path: str | Path, *, limit_v: float = 0.2
) -> Path:
    """Every controller's hit motion in one figure: u, q and qdot against the time to t_h
    (each serve starts at t_h - T, so the motions end together at 0)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for label, tr in traces.items():
        sel = _motion_window(tr)
        t = tr.time_s[sel] - tr.t_hit_s
        axes[0].step(t, tr.u_applied[sel], where="post", lw=1.2, label=label)
        axes[1].plot(t, tr.q[sel], lw=1.2, label=label)
        axes[2].plot(t, tr.qdot[sel], lw=1.2, label=label)
    for s in (-1, 1):
        axes[0].axhline(s * limit_v, color="k", lw=0.8, ls=":")
    axes[1].axhline(task.hit_angle_rad, color="r", lw=0.8, ls="--")
    axes[2].axhline(task.hit_velocity_rad_s, color="r", lw=0.8, ls="--", label="target")
    for ax, name in zip(axes, ("applied u [V]", "q [rad]", "qdot [rad/s]"), strict=True):
        ax.axvline(0.0, color="0.5", lw=0.8, ls="-.")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    axes[2].legend(loc="upper left", fontsize=8)
    axes[2].set_xlabel("time to t_h (the shuttle at the hit point) [s]")
    axes[0].set_title(title, fontsize=10)
    fixed_margins(fig)  # (tight_layout's, measured: left 0.79, right 0.15, top 0.34, bottom 0.59 in)
    path = save_figure(fig, path, dpi=120)  # atomic: a failed save leaves no half PNG
    plt.close(fig)
    return path


# ---------------------------------------------------------------- compare's jobs for its workers
_HERE = "badminton_twin.reports.compare_figures"
#: What ``compare --quick`` leaves out (0.25-0.4 CPU-s each): Figure 8's rewards, Figure 9's
#: bang-bang map and the MPC's own motion (its motion is in ``fig_motions.png`` too).
QUICK_LEFT_OUT = ("fig8_rewards.png", "fig9_policy_plan.png", "fig_motion_mpc.png")


class MeanAction:
    """u(q, qdot) of a Gaussian policy's mean (Figure 10's map); picklable, for the figures' worker."""

    def __init__(self, policy: Any) -> None:
        self.features, self.theta = policy.features, policy.theta

    def __call__(self, q: float, qdot: float) -> float:
        return float(self.features(np.array([q, qdot])) @ self.theta)

    def batch(self, points: np.ndarray) -> np.ndarray:
        """u at every row (q, qdot) of ``points``."""
        return np.asarray(self.features.batch(points) @ self.theta)


def draw_model_based(
    drawer: Any,
    out: Path,
    twin: Any,
    task: ServeTask,
    plan: Any,
    serves: Mapping[str, Any],
    mpc: Any,
    leave_out: Collection[str] = (),
) -> list[str]:
    """Figures 5 and 9 of the paper and the MPC's motion, handed to ``drawer``; the file names
    of those drawn (all but ``leave_out``)."""

    limit = twin.drive_limit_v
    motions = {
        "fig5_motion_plan.png": (
            serves["plan"],
            f"Model-based: planned profile on the twin (Figure 5), T* = {plan.motion_time_s:.3f} s",
        ),
        "fig_motion_mpc.png": (
            serves["mpc"],
            f"Beyond the paper: the MPC serve on the twin, T = {mpc.motion_time_s:.3f} s "
            f"= (1 + {mpc.config.margin:g}) T*",
        ),
    }
    motions = {k: v for k, v in motions.items() if k not in leave_out}
    for name, (serve, title) in motions.items():
        drawer.draw(f"{_HERE}:hit_motion", serve.trace, task, title, out / name, limit_v=limit)
    if "fig9_policy_plan.png" in leave_out:
        return list(motions)
    accel = twin.nominal_acceleration_rad_s2()
    v = np.linspace(-1.0, 8.0, 300)
    drawer.draw(
        f"{_HERE}:policy_map",
        bang_bang_policy(accel, limit, task),
        motion_trajectory(serves["plan"].trace),
        task,
        "Equivalent policy of the plan: bang-bang of the friction- and resonance-free\n"
        f"double integrator ({accel:.1f} rad/s^2), with the plan's trajectory on the twin (Figure 9)",
        out / "fig9_policy_plan.png",
        limit_v=limit,
        switching_curve=(bang_bang_switching_curve(v, accel, task), v),
    )
    return [*motions, "fig9_policy_plan.png"]


def draw_model_free(
    drawer: Any,
    out: Path,
    task: ServeTask,
    limit: float,
    serves: Mapping[str, Any],
    mnac_ctrl: Any,
    policy: Any,
    leave_out: Collection[str] = (),
) -> list[str]:
    """Figures 7, 8 and 10 of the paper and every motion in one figure, handed to ``drawer``
    (all but ``leave_out``); the file names of those drawn."""

    drawer.draw(
        f"{_HERE}:hit_motion",
        serves["mnac"].trace,
        task,
        f"Model-free: mNAC policy on the twin (Figure 7), T = {mnac_ctrl.motion_time_s:.3f} s",
        out / "fig7_motion_mnac.png",
        limit_v=limit,
    )
    headers = {c.key: c.header for c in COLUMNS}
    drawer.draw(
        f"{_HERE}:motions_overlay",
        {headers.get(k, k): r.trace for k, r in serves.items()},
        task,
        "Every controller's hit motion on the twin, aligned at t_h",
        out / "fig_motions.png",
        limit_v=limit,
    )
    if "fig8_rewards.png" not in leave_out:
        drawer.draw(
            f"{_HERE}:immediate_rewards", {k: r.trace for k, r in serves.items()}, out / "fig8_rewards.png"
        )
    drawer.draw(
        f"{_HERE}:policy_map",
        MeanAction(policy),
        motion_trajectory(serves["mnac"].trace),
        task,
        "Learned mNAC policy (mean action) with its trajectory on the twin (Figure 10)",
        out / "fig10_policy_mnac.png",
        limit_v=limit,
    )
    drawn = ["fig7_motion_mnac.png", "fig_motions.png", "fig8_rewards.png", "fig10_policy_mnac.png"]
    return [name for name in drawn if name not in leave_out]
