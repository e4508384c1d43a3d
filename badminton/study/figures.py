"""Figures of a study (matplotlib, Agg): success rate over one or two varied parameters,
the distributions of the contact offset and of the hit velocity error, and where the
shuttles landed on the court with the fraction of legal serves (``landing.png``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import save_figure
from badminton_twin.study.criteria import wilson_interval
from badminton_twin.study.parameters import PARAMETERS
from badminton_twin.twin.court import BWF, line_segments

#: Above this many distinct values a parameter axis is binned.
MAX_DISTINCT = 12
N_BINS = 8


def _axis(values: list[Any], max_distinct: int = MAX_DISTINCT) -> tuple[list[Any], np.ndarray, list[str]]:
    """(axis positions, index of each value, tick labels): exact values or equal-width bins."""
    distinct = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    if len(distinct) <= max_distinct or isinstance(distinct[0], str):
        pos = {v: i for i, v in enumerate(distinct)}
        return distinct, np.array([pos[v] for v in values]), [_fmt(v) for v in distinct]
    arr = np.asarray(values, dtype=float)
    edges = np.linspace(arr.min(), arr.max(), N_BINS + 1)
    idx = np.clip(np.searchsorted(edges, arr, side="right") - 1, 0, N_BINS - 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return list(centres), idx, [_fmt(c) for c in centres]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def plot_study(rows: list[dict[str, Any]], out_dir: str | Path, spec: Any) -> list[Path]:
    """Write ``success_rate.png``, ``distributions.png`` and ``landing.png`` into ``out_dir``;
    return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    labels = [c.label for c in spec.controllers]
    by_ctrl = {lab: [r for r in rows if r["controller"] == lab] for lab in labels}
    paths = []

    # ---- success rate
    px, py = spec.plot_x, spec.plot_y
    exact = 60 if spec.sampling == "grid" else MAX_DISTINCT  # a grid shows its own values
    if px is not None and py is not None:
        fig = _success_maps(plt, by_ctrl, px, py, exact)
    elif px is not None:
        fig = _success_curves(plt, by_ctrl, px, exact, spec.name)
    else:
        fig = _success_bars(plt, by_ctrl, spec.name)
    if px is None or py is None:
        fig.tight_layout()
    p = out / "success_rate.png"
    save_figure(fig, p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    # ---- distributions
    fig = _distributions(plt, by_ctrl, spec.tolerances)
    fig.suptitle(f"{spec.name}: {len(rows)} serves")
    fig.tight_layout()
    p = out / "distributions.png"
    save_figure(fig, p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    # ---- landing points on the court, legal fraction
    fig = _landing(plt, by_ctrl, spec, exact)
    p = out / "landing.png"
    save_figure(fig, p, dpi=110, bbox_inches="tight")  # atomic, as every figure
    plt.close(fig)
    paths.append(p)
    return paths


def _draw_court(ax: Any) -> None:
    """The court of twin.court (lines, net, the serve's target court shaded), court frame."""
    from matplotlib.patches import Rectangle

    for _name, a, b in line_segments(BWF):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.35", lw=1.0, zorder=1)
    ax.plot([-BWF.post_x_m, BWF.post_x_m], [0, 0], color="k", lw=2.5, zorder=1, label="net")
    t = BWF.serve_target()
    ax.add_patch(
        Rectangle(
            (t.x_min_m, t.y_min_m),
            t.x_max_m - t.x_min_m,
            t.y_max_m - t.y_min_m,
            color="tab:green",
            alpha=0.12,
            zorder=0,
            label="target service court",
        )
    )
    ax.set_aspect("equal")
    ax.set_xlim(-BWF.doubles_width_m / 2 - 0.5, BWF.doubles_width_m / 2 + 0.5)
    ax.set_ylim(-BWF.half_length_m - 0.5, BWF.half_length_m + 0.5)
    ax.set_xlabel("x across the court [m]")
    ax.set_ylabel("y towards the receiver [m]")


def _legal(r: dict[str, Any]) -> bool:
    return bool(r.get("serve_legal"))


def _landing(plt: Any, by_ctrl: dict[str, list[dict[str, Any]]], spec: Any, exact: int) -> Any:
    """Per controller: the landing points over the court (legal / fault), and the fraction of
    legal serves over (plot_x, plot_y) with the best net clearance of each cell."""
    labels = list(by_ctrl)
    px, py = spec.plot_x, spec.plot_y
    cols = 2 if px is not None else 1
    fig, axes = plt.subplots(len(labels), cols, figsize=(5.0 * cols + 1, 6.4 * len(labels)), squeeze=False)
    for k, lab in enumerate(labels):
        rs = by_ctrl[lab]
        ax = axes[k][0]
        _draw_court(ax)
        for legal, color, name in ((False, "tab:red", "fault"), (True, "tab:green", "legal")):
            pts = [
                (r["landing_x_m"], r["landing_y_m"])
                for r in rs
                if r.get("landing_x_m") is not None and _legal(r) == legal
            ]
            if pts:
                xy = np.array(pts, dtype=float)
                ax.scatter(xy[:, 0], xy[:, 1], s=10, color=color, label=f"{name} ({len(pts)})", zorder=2)
        n_legal = sum(_legal(r) for r in rs)
        ax.set_title(f"{lab}: {n_legal} of {len(rs)} serves legal")
        ax.legend(fontsize=7, loc="lower left")
        if px is not None:
            _legal_map(axes[k][1], rs, px, py, exact, lab)
    fig.tight_layout()
    return fig


def _legal_map(ax: Any, rs: list[dict[str, Any]], px: str, py: str | None, exact: int, lab: str) -> None:
    """Legal fraction over px (and py), each cell annotated with its best net clearance [m]."""
    xs, xi, xt = _axis([r[px] for r in rs], exact)
    if py is None:
        ys, yi, yt = [0], np.zeros(len(rs), dtype=int), [""]
    else:
        ys, yi, yt = _axis([r[py] for r in rs], exact)
    legal = np.zeros((len(ys), len(xs)))
    cnt = np.zeros((len(ys), len(xs)))
    best = np.full((len(ys), len(xs)), np.nan)
    for r, a, b in zip(rs, xi, yi, strict=True):
        cnt[b, a] += 1
        legal[b, a] += _legal(r)
        c = r.get("net_clearance_m")
        if c is not None and (not np.isfinite(best[b, a]) or c > best[b, a]):
            best[b, a] = c
    rate = np.where(cnt > 0, legal / np.maximum(cnt, 1), np.nan)
    im = ax.imshow(rate, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn")
    if len(xs) <= 24 and len(ys) <= 24:
        for b, a in zip(*np.nonzero(cnt), strict=True):
            txt = "-" if not np.isfinite(best[b, a]) else f"{best[b, a]:+.2f}"
            ax.text(a, b, txt, ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(xs)), xt, rotation=45, fontsize=7)
    ax.set_yticks(range(len(ys)), yt, fontsize=7)
    ax.set_xlabel(px)
    if py is not None:
        ax.set_ylabel(py)
    ax.set_title(
        f"{lab}: legal fraction (text: best net clearance [m], - = never reached the net)", fontsize=8
    )
    ax.figure.colorbar(im, ax=ax, shrink=0.8, label="legal fraction")


def _success_maps(plt: Any, by_ctrl: dict[str, list[dict[str, Any]]], px: str, py: str, exact: int) -> Any:
    """One success-rate map over (px, py) per controller."""
    labels = list(by_ctrl)
    fig, axes = plt.subplots(1, len(labels), figsize=(5.2 * len(labels) + 1, 4.6), squeeze=False)
    fig.subplots_adjust(wspace=0.3)
    for j, (ax, lab) in enumerate(zip(axes[0], labels, strict=True)):
        rs = by_ctrl[lab]
        xs, xi, xt = _axis([r[px] for r in rs], exact)
        ys, yi, yt = _axis([r[py] for r in rs], exact)
        succ = np.zeros((len(ys), len(xs)))
        cnt = np.zeros((len(ys), len(xs)))
        for r, a, b in zip(rs, xi, yi, strict=True):
            cnt[b, a] += 1
            succ[b, a] += bool(r["success"])
        rate = np.where(cnt > 0, succ / np.maximum(cnt, 1), np.nan)
        im = ax.imshow(rate, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn")
        if len(xs) <= 12 and len(ys) <= 12:
            for b, a in zip(*np.nonzero(cnt), strict=True):
                ax.text(a, b, f"{rate[b, a]:.2f}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(xs)), xt, rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), yt, fontsize=7)
        ax.set_xlabel(px)
        if j == 0:
            ax.set_ylabel(py)
        ax.set_title(f"{lab}: success rate")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.85, label="success rate")
    return fig


def _rate_by_value(rs: list[dict[str, Any]], px: str, exact: int) -> tuple[list[Any], ...]:
    """(x positions, success rates, interval lows, interval highs) of ``rs`` over ``px``."""
    xs, xi, _xt = _axis([r[px] for r in rs], exact)
    rate, lo, hi, xv = [], [], [], []
    for k in range(len(xs)):
        sel = [r for r, i in zip(rs, xi, strict=True) if i == k]
        if not sel:
            continue
        s = sum(bool(r["success"]) for r in sel)
        a, b = wilson_interval(s, len(sel))
        rate.append(s / len(sel))
        lo.append(a)
        hi.append(b)
        xv.append(k if isinstance(xs[0], str) else xs[k])
    return xv, rate, lo, hi


def _success_curves(
    plt: Any, by_ctrl: dict[str, list[dict[str, Any]]], px: str, exact: int, name: str
) -> Any:
    """Success rate over ``px`` with its Wilson band, one curve per controller."""
    fig, ax = plt.subplots(figsize=(7, 4.6))
    for lab, rs in by_ctrl.items():
        xv, rate, lo, hi = _rate_by_value(rs, px, exact)
        ax.plot(xv, rate, "o-", label=lab)
        ax.fill_between(xv, lo, hi, alpha=0.2)
    if px in PARAMETERS and PARAMETERS[px].kind is not str and PARAMETERS[px].nominal is not None:
        ax.axvline(PARAMETERS[px].nominal, color="0.5", ls=":", lw=1, label="nominal")
    ax.set_xlabel(px)
    ax.set_ylabel("success rate (95 % Wilson band)")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"{name}: success rate over {px}")
    return fig


def _success_bars(plt: Any, by_ctrl: dict[str, list[dict[str, Any]]], name: str) -> Any:
    """One bar per controller: its success rate with the Wilson interval."""
    fig, ax = plt.subplots(figsize=(5, 4))
    for k, rs in enumerate(by_ctrl.values()):
        s = sum(bool(r["success"]) for r in rs)
        a, b = wilson_interval(s, len(rs))
        p = s / len(rs) if rs else math.nan
        # the interval's bounds carry round-off (a lower bound of 1e-17 at 0 successes):
        # matplotlib refuses a negative error bar
        ax.bar(k, p, yerr=[[max(p - a, 0.0)], [max(b - p, 0.0)]], capsize=6)
    ax.set_xticks(range(len(by_ctrl)), list(by_ctrl))
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (95 % Wilson interval)")
    ax.set_title(name)
    return fig


def _distributions(plt: Any, by_ctrl: dict[str, list[dict[str, Any]]], tol: Any) -> Any:
    """Histograms of the contact offset and of the hit velocity error, with the tolerances."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for lab, rs in by_ctrl.items():
        off = np.array(
            [r["contact_offset_m"] for r in rs if r.get("contact_offset_m") is not None], dtype=float
        )
        hv = np.array(
            [r["hit_velocity_error_rad_s"] for r in rs if r.get("hit_velocity_error_rad_s") is not None],
            dtype=float,
        )
        miss = sum(1 for r in rs if not r.get("intercepted"))
        if off.size:
            a1.hist(
                off * 1000.0, bins=40, histtype="step", lw=1.5, label=f"{lab} ({miss} of {len(rs)} missed)"
            )
        if hv.size:
            a2.hist(hv, bins=40, histtype="step", lw=1.5, label=lab)
    a1.axvline(tol.max_contact_offset_m * 1000.0, color="r", ls="--", lw=1, label="tolerance")
    a1.set_xlabel("contact offset from the sweet spot [mm]")
    a1.set_ylabel("serves")
    a1.legend(fontsize=8)
    a1.set_title("contact offset (intercepted serves)")
    for s in (-1, 1):
        a2.axvline(s * tol.max_abs_hit_velocity_error_rad_s, color="r", ls="--", lw=1)
    a2.set_xlabel("hit velocity error qdot(T) - target [rad/s]")
    a2.set_ylabel("serves")
    a2.legend(fontsize=8)
    a2.set_title("hit velocity error")
    return fig
