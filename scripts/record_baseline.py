"""Record the JSON output of a fixed set of `badminton` commands, and compare two recordings.

Used to show that a refactoring changes no behaviour: record before, record after, compare.

    python scripts/record_baseline.py record runs/baseline-before
    python scripts/record_baseline.py record runs/baseline-after
    python scripts/record_baseline.py compare runs/baseline-before runs/baseline-after

Every command runs with fixed seeds in a fresh temporary folder (its own model cache), through
the installed `badminton` executable beside this interpreter. `compare` reports every JSON
value that differs, except the fields named in ``IGNORED`` (wall times, paths, and the
environment-id strings that the package rename changed); it exits 1 when anything else
differs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

#: Fields whose values are wall-clock times, paths or the renamed environment id (the temporary
#: folder itself is written as ``<tmp>``).
IGNORED = {
    "wall_s",
    "wall_time_s",
    "elapsed_s",
    "seconds",
    "serves_per_s",
    "plan_wall_s",
    "identify_wall_s",
    "train_wall_s",
    "solve_time_s",
    "timings_s",
    "env",
    "env_id",
}


def _commands(tmp: Path) -> list[tuple[str, list[str]]]:
    plan = tmp / "plan.json"
    model = tmp / "model.json"
    policy = tmp / "train" / "policy.json"
    return [
        ("serve_bangbang", ["serve", "--json"]),
        ("identify", ["identify", "--json", "--out", str(model)]),
        ("plan", ["plan", "--json", "--model", str(model), "--out", str(plan)]),
        ("serve_plan", ["serve", "--controller", "plan", "--plan", str(plan), "--json"]),
        ("train50", ["train", "--episodes", "50", "--seed", "0", "--out", str(tmp / "train"), "--json"]),
        ("serve_policy", ["serve", "--controller", "policy", "--policy", str(policy), "--json"]),
        ("compare_quick", ["compare", "--quick", "--seed", "0", "--out", str(tmp / "compare"), "--json"]),
        (
            "validate_plan",
            ["validate", "--controller", "plan", "--plan", str(plan), "--json", "--no-rrd", "--serves", "60"],
        ),
        (
            "validate_policy",
            [
                "validate",
                "--controller",
                "policy",
                "--policy",
                str(policy),
                "--json",
                "--no-rrd",
                "--serves",
                "60",
            ],
        ),
        (
            "study_smoke",
            [
                "study",
                str(Path(__file__).resolve().parent.parent / "studies" / "smoke.toml"),
                "--out",
                str(tmp / "study"),
                "--json",
            ],
        ),
    ]


def record(out_dir: Path) -> int:
    exe = Path(sys.executable).with_name("badminton")
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="badminton-baseline-") as tmp_name:
        tmp = Path(tmp_name)
        env = dict(
            os.environ, BADMINTON_TWIN_CACHE_DIR=str(tmp / "cache"), RERUN_ANALYTICS="0", MPLBACKEND="Agg"
        )
        for name, argv in _commands(tmp):
            proc = subprocess.run(
                [str(exe), *argv], capture_output=True, text=True, env=env, cwd=tmp, check=False
            )
            entry: dict[str, Any] = {"argv": argv, "exit": proc.returncode}
            try:
                entry["json"] = json.loads(proc.stdout.replace(str(tmp), "<tmp>"))
            except json.JSONDecodeError:
                entry["stdout"] = proc.stdout
                entry["stderr"] = proc.stderr[-2000:]
            if name == "study_smoke":
                csv = tmp / "study" / "serves.csv"
                entry["serves_csv"] = csv.read_text().replace(str(tmp), "<tmp>") if csv.is_file() else None
            (out_dir / f"{name}.json").write_text(json.dumps(entry, indent=1, sort_keys=True) + "\n")
            print(f"{name}: exit {proc.returncode}")
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def _diff(a: Any, b: Any, where: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in IGNORED:
                continue
            if key not in a or key not in b:
                out.append(f"{where}.{key}: only in {'after' if key not in a else 'before'}")
                continue
            _diff(a[key], b[key], f"{where}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _diff(x, y, f"{where}[{i}]", out)
    elif a != b:
        out.append(f"{where}: {a!r} != {b!r}"[:300])


def compare(before: Path, after: Path) -> int:
    differences: list[str] = []
    for path in sorted(before.glob("*.json")):
        other = after / path.name
        if not other.is_file():
            differences.append(f"{path.stem}: missing after")
            continue
        a, b = json.loads(path.read_text()), json.loads(other.read_text())
        a.pop("argv", None), b.pop("argv", None)
        if "serves_csv" in a:  # rows of the study: compare as text, minus the wall-time columns
            a_rows, b_rows = a.pop("serves_csv"), b.pop("serves_csv")
            if a_rows != b_rows:
                differences.append(f"{path.stem}.serves_csv: differs")
        _diff(a, b, path.stem, differences)
    for line in differences:
        print(line)
    print(f"{len(differences)} difference(s) outside the ignored fields: {', '.join(sorted(IGNORED))}")
    return 1 if differences else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = parser.parse_args()
    return record(args.out) if args.cmd == "record" else compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
