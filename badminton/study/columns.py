"""The columns of a study's rows: ids, every parameter, every score and check, and their types."""

from __future__ import annotations

import functools
from dataclasses import fields
from typing import Any

from badminton_twin.study.criteria import CHECK_NAMES
from badminton_twin.study.parameters import PARAMETERS
from badminton_twin.study.scenarios import ServeJob
from badminton_twin.twin import ServeScore

#: Columns every row has before the parameters and the scores.
ID_COLUMNS = ("serve_id", "scenario", "controller", "seed", "status", "error", "success")
#: Score keys (ServeScore) that are not scalar and are flattened or dropped.
SCORE_SKIP = (
    "controller",
    "shuttle_velocity_after_hit_m_s",
    "landing_point_m",
    "mujoco_warnings",
    "contacts",
)


def score_columns() -> list[str]:
    """The score, check and margin columns, in row order."""

    cols = [f.name for f in fields(ServeScore) if f.name not in SCORE_SKIP]
    cols += [
        "shuttle_vx_after_hit_m_s",
        "shuttle_vy_after_hit_m_s",
        "shuttle_vz_after_hit_m_s",
        "landing_x_m",  #: landing_point_m, court frame (twin.court)
        "landing_y_m",
        "mujoco_warnings",
    ]
    cols += [f"check_{name}" for name in CHECK_NAMES]
    cols += ["min_margin"]  #: smallest normalized margin of the error checks (None: no contact)
    return cols


def columns() -> list[str]:
    """Every column of a study's rows, in file order."""
    return [*ID_COLUMNS, *PARAMETERS, *score_columns()]


@functools.cache
def _column_names() -> tuple[str, ...]:
    return tuple(columns())


def blank_row(job: ServeJob) -> dict[str, Any]:
    """The row of ``job`` before it ran: its ids and parameters, no score, not a success."""
    row: dict[str, Any] = dict.fromkeys(_column_names())
    row.update(serve_id=job.serve_id, scenario=job.index, controller=job.controller, seed=job.seed)
    row.update(dict(job.params))
    row["success"] = False
    return row


def column_kinds() -> dict[str, type]:
    """Each column's Python type (str, int, float or bool), for typed CSV reading and Parquet."""

    kinds: dict[str, type] = {
        "serve_id": str,
        "scenario": int,
        "controller": str,
        "seed": int,
        "status": str,
        "error": str,
        "success": bool,
        "mujoco_warnings": str,
    }
    for name, p in PARAMETERS.items():
        kinds[name] = p.kind
    for f in fields(ServeScore):
        if f.name in SCORE_SKIP:
            continue
        t = str(f.type)
        kinds[f.name] = {"bool": bool, "int": int, "str": str}.get(t.split(" ")[0].split("|")[0], float)
    for c in columns():
        if c.startswith("check_"):
            kinds[c] = bool
        kinds.setdefault(c, float)
    return kinds
