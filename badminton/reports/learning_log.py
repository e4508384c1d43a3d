"""The learning curve of a training run: a Rerun recording and a PNG like the paper's Figure 6.

Kept at the edge (``badminton/``): the algorithm in ``learn/`` only returns its history.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from badminton_twin.atomic import save_figure
from badminton_twin.reports.layout import fixed_margins
from badminton_twin.reports.rerun_sinks import RerunSinks, as_sinks, finish_recording, open_recording

#: (history key, Rerun entity, label) of the curves.
CURVES = (
    ("total_reward", "learning/total_reward", "total reward per episode, eq. (9)"),
    ("motion_time_s", "learning/motion_time_s", "motion time T [s]"),
    ("hit_velocity_rad_s", "learning/hit_velocity_rad_s", "hit velocity [rad/s]"),
    ("sigma", "learning/sigma_v", "exploration sigma [V]"),
    ("steps", "learning/steps", "episode length [steps]"),
)


def running_mean(values: Sequence[float], window: int = 10) -> np.ndarray:
    """Mean of the last ``window`` values at each episode (fewer at the start)."""
    v = np.asarray(values, dtype=np.float64)
    c = np.cumsum(np.insert(v, 0, 0.0))
    idx = np.arange(1, v.size + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def write_learning_rrd(
    where: Path | RerunSinks, history: Mapping[str, Sequence[float]], *, title: str = "mNAC"
) -> Path | None:
    """Record the learning curves (timeline ``episode``), with a blueprint, to ``where`` (a
    file, or sinks: see :mod:`badminton_twin.reports.rerun_sinks`); returns the file written."""
    import rerun as rr
    import rerun.blueprint as rrb

    sinks = as_sinks(where)
    rec, stream = open_recording("badminton_twin_train", sinks)  # a file: in memory, then atomic
    n = len(history["total_reward"])
    episodes = np.arange(1, n + 1)
    for key, entity, _label in CURVES:
        vals = np.asarray(history.get(key, []), dtype=np.float64)
        ok = np.isfinite(vals)
        if not ok.any():
            continue
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("episode", sequence=episodes[ok])],
            columns=rr.Scalars.columns(scalars=vals[ok]),
        )
    rm = running_mean(history["total_reward"])
    rec.send_columns(
        "learning/total_reward_mean10",
        indexes=[rr.TimeColumn("episode", sequence=episodes)],
        columns=rr.Scalars.columns(scalars=rm),
    )
    blueprint = rrb.Blueprint(
        rrb.Vertical(
            rrb.TimeSeriesView(
                origin="/learning",
                contents=["/learning/total_reward", "/learning/total_reward_mean10"],
                name=f"{title}: total reward per episode (Figure 6)",
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(origin="/learning/motion_time_s", name="motion time T [s]"),
                rrb.TimeSeriesView(origin="/learning/hit_velocity_rad_s", name="hit velocity [rad/s]"),
                rrb.TimeSeriesView(origin="/learning/sigma_v", name="exploration sigma [V]"),
            ),
            row_shares=[2, 1],
        ),
        collapse_panels=True,
    )
    rec.send_blueprint(blueprint)
    return finish_recording(rec, stream, sinks)


def plot_learning_curve(
    path: Path,
    history: Mapping[str, Sequence[float]],
    *,
    title: str = "mNAC",
    converged_episode: int | None = None,
) -> Path:
    """A PNG like Figure 6 (total reward per episode), with the motion time below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = np.asarray(history["total_reward"], dtype=np.float64)
    t = np.asarray(history.get("motion_time_s", []), dtype=np.float64)
    ep = np.arange(1, r.size + 1)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, height_ratios=[2, 1])
    ax1.plot(ep, r, ".", ms=3, color="tab:blue", label="total reward of the episode")
    ax1.plot(ep, running_mean(r), "-", color="tab:orange", label="mean of the last 10")
    if converged_episode is not None:
        ax1.axvline(
            converged_episode, color="k", ls="--", lw=1, label=f"converged (episode {converged_episode})"
        )
    ax1.set_ylabel("total reward")
    lo = np.nanpercentile(r, 5) if r.size else -1.0
    ax1.set_ylim(min(lo * 1.1, -1.0), 0.0)
    ax1.set_title(f"{title}: evolution of the total reward per episode")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="lower right", fontsize=8)
    if t.size:
        ax2.plot(ep, t, ".", ms=3, color="tab:green")
    ax2.set_ylabel("motion time T [s]")
    ax2.set_xlabel("episode")
    ax2.grid(True, alpha=0.3)
    fixed_margins(fig, left=1.15)  # (reward ticks of up to six characters; tight_layout's: 1.02 in at five)
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def plot_hit_motion(
    path: Path,
    obs: np.ndarray,
    actions: np.ndarray,
    control_dt_s: float,
    *,
    hit_velocity_rad_s: float | None = None,
    title: str = "final policy",
) -> Path:
    """A PNG like Figure 7: u, q and qdot of one deterministic episode of the final policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = np.asarray(obs, dtype=np.float64)
    u = np.asarray(actions, dtype=np.float64)
    t = np.arange(obs.shape[0]) * control_dt_s
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    axes[0].step(t[:-1], u, where="post", color="tab:red")
    axes[0].set_ylabel("u [V]")
    axes[1].plot(t, obs[:, 0], color="tab:blue")
    axes[1].axhline(0.0, color="k", ls=":", lw=1)
    axes[1].set_ylabel("q [rad]")
    axes[2].plot(t, obs[:, 1], color="tab:green")
    if hit_velocity_rad_s is not None:
        axes[2].axhline(hit_velocity_rad_s, color="k", ls=":", lw=1, label="target")
        axes[2].legend(loc="lower right", fontsize=8)
    axes[2].set_ylabel("qdot [rad/s]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: hit motion (Figure 7)")
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
