"""Complete serves per second of this checkout against another install, alternated.

The other install is given by its Python interpreter (a virtual environment of another
checkout, e.g. ``git worktree add --detach ../old be5a986`` then ``python3 -m venv .venv &&
.venv/bin/pip install -e .`` there). Each round runs the same serve loop in a fresh process of
each interpreter, one after the other, and takes the best of ``--repeats`` batches of
``--serves`` bang-bang serves in CPU time (``time.process_time``): so a burst of load on this
shared machine hits both alike, and the per-round ratios and their median are printed.

``--callgrind`` instead counts the instructions of a serve under ``valgrind --tool=callgrind``
(the same count whatever else the machine does): a run of ``--serves`` serves less a run of
none, per serve.

    python scripts/bench_against.py --other ../old/.venv/bin/python [--rounds 8] [--callgrind]
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

# The measured loop: the serve of `badminton serve` (the bang-bang baseline) on the default twin.
SNIPPET = """
import sys, time
from badminton_twin.twin import ServeRunner, Twin, nominal_bang_bang
tw = Twin(); r = ServeRunner(tw); c = nominal_bang_bang(tw, r.config.task)
r.run(c)
n, repeats = int(sys.argv[1]), int(sys.argv[2])
best = 0.0
for _ in range(repeats):
    t0 = time.process_time()
    for _ in range(n):
        r.run(c)
    best = max(best, n / max(time.process_time() - t0, 1e-9))
print(best)
"""


def _serves_per_s(python: str, serves: int, repeats: int) -> float:
    out = subprocess.run(
        [python, "-c", SNIPPET, str(serves), str(repeats)],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    return float(out.stdout.strip().splitlines()[-1])


def _instructions(python: str, serves: int) -> int:
    out = subprocess.run(
        [
            "valgrind",
            "--tool=callgrind",
            "--callgrind-out-file=/dev/null",
            python,
            "-c",
            SNIPPET,
            str(serves),
            "1",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=1800,
    )
    match = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
    if match is None:
        raise RuntimeError("valgrind printed no instruction count")
    return int(match.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", required=True, help="the other install's Python interpreter")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--serves", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--callgrind", action="store_true", help="count instructions instead of timing")
    args = ap.parse_args()
    if not Path(args.other).is_file():
        sys.exit(f"bench_against: no interpreter at {args.other}")
    if min(args.rounds, args.serves, args.repeats) < 1:
        sys.exit("bench_against: --rounds, --serves and --repeats must be at least 1")
    this = sys.executable
    if args.callgrind:
        if shutil.which("valgrind") is None:
            sys.exit("bench_against: --callgrind needs valgrind")
        per = {}
        for name, python in (("this", this), ("other", args.other)):
            per[name] = (_instructions(python, args.serves) - _instructions(python, 0)) / args.serves
            print(f"{name:6s} {per[name] / 1e6:8.2f} M instructions a serve ({python})")
        print(f"other / this: {per['other'] / per['this']:.3f}")
        return
    ratios = []
    for k in range(args.rounds):
        other = _serves_per_s(args.other, args.serves, args.repeats)
        mine = _serves_per_s(this, args.serves, args.repeats)
        ratios.append(mine / other)
        print(f"round {k + 1}: this {mine:7.1f} serves/s   other {other:7.1f}   ratio {mine / other:.3f}")
    print(f"median ratio this / other over {args.rounds} rounds: {statistics.median(ratios):.3f}")


if __name__ == "__main__":
    main()
