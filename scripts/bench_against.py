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
        [--controller bang-bang|plan]
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

# The measured loop: the serve of `badminton serve` (the bang-bang baseline; "plan": the default
# plan, `badminton plan`'s profile) on the default twin. Beside it, in the same process and
# interleaved with its batches, the raw mj_step rate of bench_twin.py's raw-physics limit (the
# racket moving, the shuttle held, nstep=10): the median batch's share of that limit (its motion
# steps from the start and its contact substeps at that rate) is printed too, as bench_twin.py
# counts it.
SNIPPET = """
import statistics, sys, time
import mujoco
from badminton_twin.twin import HitMotionEnv, ServeRunner, Twin, nominal_bang_bang
tw = Twin(); r = ServeRunner(tw)
if sys.argv[3] == "plan":
    from badminton_twin.control.twin_plan import plan_controller
    c = plan_controller(tw, r.config.task)
else:
    c = nominal_bang_bang(tw, r.config.task)
res = r.run(c)
steps = res.trace.time_s.size - 1 - res.score.start_time_s / tw.timestep_s + tw.contacts.substeps_taken
env = HitMotionEnv(); m, d = env.twin.model, env.twin.data
def raw():
    env.reset(seed=0); d.ctrl[env.twin.addresses.ctrl_hit] = 0.02
    t0 = time.process_time()
    for _ in range(45):
        mujoco.mj_step(m, d, nstep=10)
    return 450 / max(time.process_time() - t0, 1e-9)
n, repeats = int(sys.argv[1]), int(sys.argv[2])
rates, raws = [], []
for _ in range(repeats):
    raws += [raw() for _ in range(5)]
    t0 = time.process_time()
    for _ in range(n):
        r.run(c)
    rates.append(n / max(time.process_time() - t0, 1e-9))
print(max(rates), statistics.median(rates) * steps / statistics.median(raws))
"""


def _serves_per_s(
    python: str, serves: int, repeats: int, controller: str = "bang-bang"
) -> tuple[float, float]:
    """(the best batch's serves per CPU-s, the median batch's share of the raw-physics limit)."""
    out = subprocess.run(
        [python, "-c", SNIPPET, str(serves), str(repeats), controller],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    rate, share = out.stdout.strip().splitlines()[-1].split()
    return float(rate), float(share)


def _instructions(python: str, serves: int, controller: str) -> int:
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
            controller,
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
    ap.add_argument(
        "--controller",
        choices=("bang-bang", "plan"),
        default="bang-bang",
        help="the serve: the bang-bang baseline (default) or the default plan",
    )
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
            ins = _instructions(python, args.serves, args.controller) - _instructions(
                python, 0, args.controller
            )
            per[name] = ins / args.serves
            print(f"{name:6s} {per[name] / 1e6:8.2f} M instructions a serve ({python})")
        print(f"other / this: {per['other'] / per['this']:.3f}")
        return
    ratios, shares = [], {"this": [], "other": []}
    for k in range(args.rounds):
        other, other_share = _serves_per_s(args.other, args.serves, args.repeats, args.controller)
        mine, share = _serves_per_s(this, args.serves, args.repeats, args.controller)
        ratios.append(mine / other)
        shares["this"].append(share)
        shares["other"].append(other_share)
        print(
            f"round {k + 1}: this {mine:7.1f} serves/s ({share:.3f} of the raw-physics limit)   "
            f"other {other:7.1f} ({other_share:.3f})   ratio {mine / other:.3f}"
        )
    print(f"median ratio this / other over {args.rounds} rounds: {statistics.median(ratios):.3f}")
    for name in ("this", "other"):
        v = shares[name]
        print(
            f"{name:5s} share of the raw-physics limit: median {statistics.median(v):.3f} "
            f"(rounds {min(v):.3f}-{max(v):.3f})"
        )


if __name__ == "__main__":
    main()
