"""A study's files: the manifest, one JSON part per finished chunk, and the combined rows.

Parts are written atomically as each chunk ends, so an interrupted study resumes without
redoing finished serves; at the end the rows are combined into one columnar file (CSV, or
Parquet with pyarrow). Every file goes through :mod:`badminton_twin.atomic`.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from badminton_twin.atomic import atomic_open, write_text_atomic
from badminton_twin.study.columns import column_kinds, columns
from badminton_twin.study.errors import StudyError

MANIFEST_FORMAT = "badminton-study/1"


def part_path(out_dir: Path, cid: int) -> Path:
    """The file of chunk ``cid``'s rows."""
    return out_dir / "parts" / f"part-{cid:06d}.json"


def write_part(out_dir: Path, cid: int, rows: list[dict[str, Any]]) -> Path:
    """Chunk ``cid``'s rows, atomically (a part exists only once complete)."""
    return write_text_atomic(part_path(out_dir, cid), json.dumps({"chunk": cid, "rows": rows}))


def read_parts(out_dir: Path) -> dict[int, list[dict[str, Any]]]:
    """The finished chunks in ``out_dir/parts`` (a part exists only once complete)."""
    parts = {}
    pdir = Path(out_dir) / "parts"
    if pdir.is_dir():
        for p in sorted(pdir.glob("part-*.json")):
            try:
                doc = json.loads(p.read_text(encoding="utf-8"))
                rows = doc["rows"]
                if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
                    continue
                parts[int(p.stem.split("-")[1])] = rows
            except (ValueError, KeyError, TypeError, RecursionError, OSError):
                continue  # unreadable part (UnicodeDecodeError is a ValueError): its serves are run again
    return parts


def manifest(name: str, digest: str, n_serves: int, chunk_size: int, n_chunks: int) -> dict[str, Any]:
    """What ``manifest.json`` says about a study's results (and what resuming checks)."""
    return {
        "format": MANIFEST_FORMAT,
        "study": name,
        "digest": digest,
        "n_serves": n_serves,
        "chunk_size": chunk_size,
        "n_chunks": n_chunks,
        "columns": columns(),
    }


def finished_parts(
    out: Path, new_manifest: dict[str, Any], resume: bool, *, force: bool = False
) -> dict[int, list[dict[str, Any]]]:
    """The finished chunks ``out`` already holds for this study (empty for a fresh folder).

    StudyError when ``out`` holds results and ``resume`` is not set, or holds another
    study's results (a different digest or chunk size). ``force``: the old results are
    discarded (their parts removed) and the study starts afresh."""
    mpath = out / "manifest.json"
    if force and not resume:
        for p in (Path(out) / "parts").glob("part-*.json"):
            p.unlink()
        return {}
    parts = read_parts(out)
    if not (mpath.exists() and parts):  # a manifest without finished serves is overwritten
        return {}
    try:
        old = json.loads(mpath.read_text(encoding="utf-8"))
        if not isinstance(old, dict):
            raise ValueError
    except (ValueError, RecursionError, OSError):
        raise StudyError(f"{mpath}: unreadable manifest; use another --out") from None
    if not resume:
        raise StudyError(
            f"{out} already holds study results: pass --resume to continue, --force to start afresh, "
            "or another --out"
        )
    if old.get("digest") != new_manifest["digest"] or old.get("chunk_size") != new_manifest["chunk_size"]:
        raise StudyError(f"{out} holds the results of a different study file; use another --out")
    return {cid: rows for cid, rows in parts.items() if 0 <= cid < new_manifest["n_chunks"]}


def start_folder(out: Path, new_manifest: dict[str, Any], source_text: str) -> None:
    """Create ``out/parts`` and write the manifest and the study file as read."""
    (out / "parts").mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "manifest.json", json.dumps(new_manifest, indent=1))
    write_text_atomic(out / "study.toml", source_text)


def write_rows(path: Path, rows: list[dict[str, Any]]) -> Path:
    """All rows to one CSV or Parquet file (by suffix), atomically."""
    cols = columns()
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows], schema=_arrow_schema(pa))
        with atomic_open(path, "wb") as fh:
            pq.write_table(table, fh)
        return path
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else _csv_value(r.get(c))) for c in cols})
    with atomic_open(path, "w", newline="") as fh:
        fh.write(buf.getvalue())
    return path


def _csv_value(v: Any) -> Any:
    return repr(v) if isinstance(v, float) else v


def _arrow_schema(pa: Any) -> Any:
    m = {str: pa.string(), int: pa.int64(), float: pa.float64(), bool: pa.bool_()}
    kinds = column_kinds()
    return pa.schema([(c, m[kinds[c]]) for c in columns()])


def _typed(value: str, kind: type) -> Any:
    if value == "":
        return None
    if kind is bool:
        return value == "True"
    if kind is int:
        return int(value)
    if kind is float:
        return float(value)
    return value


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a study's CSV or Parquet file, typed (None for empty cells)."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    kinds = column_kinds()
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return [{k: _typed(v, kinds.get(k, str)) for k, v in raw.items()} for raw in csv.DictReader(fh)]
