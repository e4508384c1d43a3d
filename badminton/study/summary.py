"""A finished study in brief: where its files are, and each controller's success rate."""

from __future__ import annotations

from typing import Any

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
        "controllers": {},
    }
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
        }
    return summary
