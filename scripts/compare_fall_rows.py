"""Rows of a study with the shuttle's fall computed three ways, compared value by value.

``whole``: the whole twin falls (``badminton_twin.study.worker.FALL_ALONE`` off); ``own``: the
shuttle falls alone after the release, rolled from its own release point, the robot frozen
from the release (the shortcut of issue 26's second session); ``moved``: the same, the shuttle
alone's fall computed once per release attitude and moved to each release point
(``twin.serve_timeline.ShuttleAlone``); ``held``: that, and the robot frozen from the start,
not from the release (``ShuttleAlone.held_frozen``, the default). Prints, for each pair,
whether every status, success, check, fault and first part agree, and the largest differences
of the numeric columns (landing point as a distance). One process, one seed, the same jobs.

    python scripts/compare_fall_rows.py [--study studies/hardware_mismatch.toml] [--serves 1000]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _rows(spec: Any, how: str) -> list[dict[str, Any]]:
    import badminton_twin.study.worker as W
    from badminton_twin.study.run import calibration_factors
    from badminton_twin.study.scenarios import make_jobs
    from badminton_twin.twin.serve_timeline import ShuttleAlone

    moved = ShuttleAlone.fall

    def own_point(self: ShuttleAlone, first: np.ndarray, nstep: int) -> tuple[np.ndarray, np.ndarray]:
        self.flight.data.warning.number[:] = 0
        return self.flight.roll(first, nstep)[0], self.flight.data.warning.number.copy()

    W.FALL_ALONE = how != "whole"
    ShuttleAlone.fall = own_point if how == "own" else moved  # type: ignore[method-assign]
    ShuttleAlone.held_frozen = how == "held"
    try:
        ctx = W.RunContext(
            spec.controllers, spec.task, spec.tolerances, spec.scene, (), calibration_factors(spec)
        )
        state = W.WorkerState(ctx)
        return [W.run_serve(state, job)[0] for job in make_jobs(spec)]
    finally:
        W.FALL_ALONE = True
        ShuttleAlone.fall = moved  # type: ignore[method-assign]
        ShuttleAlone.held_frozen = True


def compare(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> dict[str, Any]:
    """Discrete columns equal? and the largest numeric differences."""
    discrete = [k for k in a[0] if k.startswith("check_") or k in ("status", "success", "error", "serve_fault",
                "first_contact_part", "intercepted", "serve_legal", "reached_hit_angle", "mujoco_warnings")]  # fmt: skip
    unequal = {k: sum(x[k] != y[k] for x, y in zip(a, b, strict=True)) for k in discrete}
    out: dict[str, Any] = {"discrete_unequal": {k: v for k, v in unequal.items() if v}}
    d_land = []
    for x, y in zip(a, b, strict=True):
        if x["landing_x_m"] is not None and y["landing_x_m"] is not None:
            d_land.append(
                math.hypot(x["landing_x_m"] - y["landing_x_m"], x["landing_y_m"] - y["landing_y_m"])
            )
    if d_land:
        q = np.quantile(d_land, [0.5, 0.9, 0.99, 1.0])
        out["landing_m"] = {
            "median": q[0],
            "p90": q[1],
            "p99": q[2],
            "max": q[3],
            "over_1mm": int(np.sum(np.array(d_land) > 1e-3)),
        }
    largest = {}
    for k in (
        "hit_velocity_rad_s",
        "contact_time_s",
        "shuttle_vx_after_hit_m_s",
        "shuttle_vz_after_hit_m_s",
        "min_margin",
    ):
        diffs = [
            abs(x[k] - y[k])
            for x, y in zip(a, b, strict=True)
            if isinstance(x[k], float) and isinstance(y[k], float)
        ]
        largest[k] = max(diffs) if diffs else None
    out["largest"] = largest
    out["identical_rows"] = sum(x == y for x, y in zip(a, b, strict=True))
    out["success_rate"] = (np.mean([bool(x["success"]) for x in a]), np.mean([bool(y["success"]) for y in b]))
    return out


def main() -> int:
    from badminton_twin.study import load_study

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=ROOT / "studies" / "hardware_mismatch.toml")
    ap.add_argument("--serves", type=int, default=1000)
    args = ap.parse_args()
    spec = load_study(args.study)
    spec = replace(spec, serves=args.serves) if spec.sampling == "random" else spec
    rows = {how: _rows(spec, how) for how in ("whole", "own", "moved", "held")}
    print(f"study {spec.name!r}, {len(rows['moved'])} serves, seed {spec.seed}")
    for a, b in (("own", "moved"), ("whole", "own"), ("moved", "held"), ("whole", "held")):
        print(f"{a} vs {b}: {compare(rows[a], rows[b])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
