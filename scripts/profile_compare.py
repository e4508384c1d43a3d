"""Where ``badminton compare --quick`` spends its CPU: every step and every worker job timed.

Runs the command in this process (the ``badminton`` entry point's ``main``) with the
report's worker jobs (badminton/background.py) and the chain's steps (compare._Steps)
wrapped: each job's process CPU (``time.process_time``: a forked worker starts at zero) and
wall-clock start and end since this script started, and the main process's CPU at each
step. Prints the main process's steps, every job by worker, and the totals (self and
children, ``os.times``) with the 1-min load average before and after; the report goes to a
temporary folder.

    python scripts/profile_compare.py [--full] [--seed N] [--json]

Wall times are only meaningful on an idle machine; the CPU split is the point.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

T0 = time.time()


_LOG = Path(os.devnull)
_ORIGINAL: dict[str, Any] = {}


def _timed_run(target: Any, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    """background._run, timed (module level: the pool pickles it by name; forked workers have it)."""
    c0, w0 = time.process_time(), time.time()
    try:
        return _ORIGINAL["run"](target, args, kwargs)
    finally:
        row = {
            "pid": os.getpid(),
            "job": str(target).rpartition(":")[2] if isinstance(target, str) else target.__name__,
            "start_s": w0 - T0,
            "end_s": time.time() - T0,
            "cpu_s": time.process_time() - c0,
            "process_cpu_s": time.process_time(),
        }
        with _LOG.open("a") as fh:  # one short line per job: appends do not interleave
            fh.write(json.dumps(row) + "\n")


def _timed_step(self: Any, name: str) -> None:
    with _LOG.open("a") as fh:
        fh.write(json.dumps({"step": name, "at_s": time.time() - T0, "cpu_s": time.process_time()}) + "\n")
    _ORIGINAL["step"](self, name)


def _instrument(log: Path) -> None:
    global _LOG
    import badminton_twin.background as background
    import badminton_twin.compare as compare

    _LOG = log
    _ORIGINAL.update(run=background._run, step=compare._Steps.step)
    background._run = _timed_run  # type: ignore[assignment]
    compare._Steps.step = _timed_step  # type: ignore[method-assign]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="profile `compare` without --quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "jobs.jsonl"
        log.touch()
        _instrument(log)
        from badminton_twin.cli import main as cli

        argv = ["compare", "--out", str(Path(tmp) / "report"), "--seed", str(args.seed)]
        with contextlib.redirect_stdout(io.StringIO()):  # (the command's table)
            code = cli([*argv, *([] if args.full else ["--quick"])])
        end = time.time() - T0
        rows = [json.loads(line) for line in log.read_text().splitlines()]
    t = os.times()
    steps = [r for r in rows if "step" in r]
    jobs = [r for r in rows if "job" in r]
    heavy = [
        m for m in ("scipy.signal", "scipy.stats", "scipy.optimize", "cvxpy", "matplotlib", "rerun", "cma")
    ]
    out = {
        "exit": code,
        "wall_s": end,
        "cpu_self_s": t.user + t.system,
        "cpu_children_s": t.children_user + t.children_system,
        "load_before_after": [load0, os.getloadavg()[0]],
        "main_imported": [m for m in heavy if m in sys.modules],
        "steps": steps,
        "jobs": jobs,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"main process: {out['cpu_self_s']:.2f} CPU-s, imported {', '.join(out['main_imported'])}")
    prev = 0.0
    for s in steps:
        print(
            f"  step {s['step']:34s} at {s['at_s']:6.2f} s, main CPU {s['cpu_s']:5.2f} s (+{s['cpu_s'] - prev:.2f})"
        )
        prev = s["cpu_s"]
    main_pid = os.getpid()
    for pid in dict.fromkeys(j["pid"] for j in jobs):
        who = "main" if pid == main_pid else f"worker {pid}"
        mine = [j for j in jobs if j["pid"] == pid]
        print(f"{who}: {max(j['process_cpu_s'] for j in mine):.2f} CPU-s at its last job's end")
        for j in mine:
            print(f"  {j['job']:28s} {j['start_s']:6.2f} -> {j['end_s']:6.2f} s  {j['cpu_s']:.2f} CPU-s")
    print(
        f"total {out['cpu_self_s'] + out['cpu_children_s']:.2f} CPU-s (self {out['cpu_self_s']:.2f}, "
        f"children {out['cpu_children_s']:.2f}), {end:.2f} s wall; 1-min load {load0:.2f} -> "
        f"{out['load_before_after'][1]:.2f}"
    )
    return 0 if code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
