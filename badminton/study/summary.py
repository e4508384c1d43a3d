"""A finished study in brief: where its files are, each controller's success rate and its
serves' outcome on the court (legal fraction, faults, landing spread)."""

from __future__ import annotations

from typing import Any

import numpy as np

from badminton_twin.study.criteria import wilson_interval
from badminton_twin.study.run import StudyRun
from badminton_twin.study.schema import StudySpec
from badminton_twin.study.store import read_rows


def summarize(spec: StudySpec, res: StudyRun) -> dict[str, Any]:
    """The summary ``badminton study --json`` prints: counts, timing, files, and per
    controller its serves, success rate with the 95 % Wilson interval, interceptions and
    the count of each row status."""
    rows = read_rows(res.rows_path)
    summary: dict[str, Any] = {
        "study": spec.name,
        "out": str(res.out_dir),
        "rows": str(res.rows_path),
        "n_serves": res.n_serves,
        "n_run": res.n_run,
        "n_skipped": res.n_skipped,
        "elapsed_s": res.elapsed_s,
        "serves_per_s": res.serves_per_s if res.n_run else None,
        "figures": [str(p) for p in res.figures],
        "criterion": spec.criterion,
        "controllers": {},
    }
    if spec.calibrated is not None:  # the calibrated twin the serves ran on
        summary["calibration"] = spec.calibrated.record()
    for c in spec.controllers:
        rs = [r for r in rows if r["controller"] == c.label]
        ok = sum(bool(r["success"]) for r in rs)
        lo, hi = wilson_interval(ok, len(rs))
        statuses: dict[str, int] = {}
        for r in rs:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        summary["controllers"][c.label] = {
            "serves": len(rs),
            "success_rate": ok / len(rs) if rs else None,
            "success_interval_95": [lo, hi],
            "intercepted": sum(bool(r["intercepted"]) for r in rs),
            "status": statuses,
            **serve_outcomes(rs),
        }
        if spec.criterion == "legal_serve" and spec.plot_x is not None:
            summary["controllers"][c.label]["smallest_legal"] = smallest_legal(rs, spec.plot_x)
    return summary


#: what :func:`smallest_legal` reports of the row it picks
_LEGAL_KEYS = (
    "target_hit_velocity_rad_s",
    "face_angle_deg",
    "shuttle_presentation",
    "robot_y_m",
    "hit_velocity_rad_s",
    "shuttle_speed_after_hit_m_s",
    "net_clearance_m",
    "landing_x_m",
    "landing_y_m",
)


def smallest_legal(rows: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    """The legal serve with the smallest ``key`` (the study's plot_x, e.g. the drive's
    authority), ties to the best net clearance: its value and what the row says of it."""
    legal = [r for r in rows if r.get("serve_legal") and r.get(key) is not None]
    if not legal:
        return None
    best = min(legal, key=lambda r: (float(r[key]), -float(r.get("net_clearance_m") or 0.0)))
    return {"key": key, "value": best[key], **{k: best.get(k) for k in _LEGAL_KEYS if k in best}}


def serve_outcomes(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The serves' outcome on the court: the legal fraction (95 % Wilson interval), the count
    of each fault, the landing points' spread (court frame: mean, std, min, max of x and y)
    and the best net clearance (by how much the closest serve cleared or missed the net)."""
    legal = sum(bool(r.get("serve_legal")) for r in rows)
    lo, hi = wilson_interval(legal, len(rows))
    faults: dict[str, int] = {}
    for r in rows:
        if r.get("serve_fault"):
            faults[r["serve_fault"]] = faults.get(r["serve_fault"], 0) + 1
    landing: dict[str, Any] = {"n": 0}
    pts = [(r["landing_x_m"], r["landing_y_m"]) for r in rows if r.get("landing_x_m") is not None]
    if pts:
        xy = np.array(pts, dtype=float)
        landing = {"n": len(pts)}
        for k, axis in (("x_m", 0), ("y_m", 1)):
            v = xy[:, axis]
            landing[k] = {
                "mean": float(v.mean()),
                "std": float(v.std()),
                "min": float(v.min()),
                "max": float(v.max()),
            }
    clear = [float(r["net_clearance_m"]) for r in rows if r.get("net_clearance_m") is not None]
    return {
        "legal": legal,
        "legal_fraction": legal / len(rows) if rows else None,
        "legal_interval_95": [lo, hi],
        "faults": faults,
        "landing": landing,
        "best_net_clearance_m": max(clear) if clear else None,
    }


def format_summary(summary: dict[str, Any]) -> str:
    """The text summary ``badminton study`` prints: per controller, what the study asks
    first (a legal-serve study: legal serves, their 95 % interval, the faults, where the
    serves land, the best net clearance), then the interception success and the statuses."""
    rate = f"{summary['serves_per_s']:.0f} serves/s" if summary["n_run"] else "nothing left to run"
    lines = [
        f"study {summary['study']!r}: {summary['n_serves']} serves ({summary['n_run']} run now, "
        f"{summary['n_skipped']} resumed), {summary['elapsed_s']:.1f} s, {rate}"
    ]
    if summary.get("calibration"):
        lines.append(f"on the calibrated twin of {summary['calibration']['file']}")
    for label, s in summary["controllers"].items():
        lo, hi = s["success_interval_95"]
        status = ", ".join(f"{k} {v}" for k, v in sorted(s["status"].items()))
        success = (
            f"success {_rate(s['success_rate'])} (95 % [{lo:.3f}, {hi:.3f}]), "
            f"intercepted {s['intercepted']}/{s['serves']}; status: {status}"
        )
        if summary.get("criterion") == "legal_serve":
            llo, lhi = s["legal_interval_95"]
            faults = ", ".join(f"{k} {v}" for k, v in sorted(s["faults"].items(), key=lambda kv: -kv[1]))
            clear = s["best_net_clearance_m"]
            lines.append(
                f"  {label}: legal serves {s['legal']}/{s['serves']} (95 % [{llo:.3f}, {lhi:.3f}]); "
                f"faults: {faults or 'none'}"
            )
            lines.append(
                f"    landing: {_landing(s['landing'])}; best net clearance "
                + ("-" if clear is None else f"{clear * 1000:+.0f} mm")
            )
            lines.append(f"    interception: {success}")
            low = s.get("smallest_legal")
            if low is not None:
                what = ", ".join(
                    f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in low.items()
                    if k not in ("key", "value")
                )
                lines.append(f"    smallest {low['key']} with a legal serve: {low['value']:g} ({what})")
        else:
            lines.append(f"  {label}: {success}")
    return "\n".join(lines)


def _rate(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _landing(landing: dict[str, Any]) -> str:
    if not landing.get("n"):
        return "no serve landed"
    x, y = landing["x_m"], landing["y_m"]
    return (
        f"{landing['n']} serves, x {x['min']:+.2f}..{x['max']:+.2f} m, y {y['min']:+.2f}..{y['max']:+.2f} m "
        "(court frame, net at y = 0)"
    )
