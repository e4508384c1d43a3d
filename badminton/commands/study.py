"""``badminton study FILE``: many serves over varied parameters, in parallel, resumable."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "study",
        help="run a shuttle-interception study (a TOML file) in parallel, resumable",
        description=(
            "Run the serves a study file describes (controllers x grid or seeded random "
            "parameters), one row per serve with every parameter and score, plus plots of the "
            "success rate and of the error distributions. An interrupted study continues with "
            "--resume without redoing finished serves."
        ),
    )
    p.add_argument("file", type=Path, help="study file (TOML; see studies/*.toml)")
    p.add_argument("--out", type=Path, help="result directory (default runs/study/<name>)")
    p.add_argument("--workers", type=int, help="parallel workers (default: all cores)")
    p.add_argument("--backend", default="local", help="local (default), dask, or ray (not available)")
    p.add_argument("--scheduler", help="address of a running dask scheduler (with --backend dask)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted study in --out")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="show the progress bar (default: yes; --no-progress for none)",
    )
    p.add_argument("--json", action="store_true", help="print a summary as one JSON object")
    return p


def run(args: argparse.Namespace) -> int:
    # an output path that cannot be written is reported by badminton.cli.main (OSError: one line, exit 2)
    from badminton_twin.study import StudyError, load_study, run_study, summarize

    spec = load_study(args.file)
    if args.backend not in ("local", "dask", "ray"):
        raise StudyError(f"--backend: {args.backend!r} is not one of local, dask, ray")
    if args.scheduler is not None and args.backend != "dask":
        raise StudyError("--scheduler needs --backend dask")
    out = args.out if args.out is not None else Path("runs") / "study" / spec.name
    from badminton_twin.outputs import gate, output

    gate(args, [output("--out", out, "study")], [("FILE", args.file)], resume=args.resume)
    res = run_study(
        spec,
        out,
        workers=args.workers,
        backend=args.backend,
        scheduler=args.scheduler,
        resume=args.resume,
        force=getattr(args, "force", False),
        progress=args.progress,
    )
    summary = summarize(spec, res)
    if args.json:
        print(json.dumps(summary))
        return 0
    rate = f"{res.serves_per_s:.0f} serves/s" if res.n_run else "nothing left to run"
    print(
        f"study {spec.name!r}: {res.n_serves} serves ({res.n_run} run now, {res.n_skipped} resumed), "
        f"{res.elapsed_s:.1f} s, {rate}"
    )
    for label, s in summary["controllers"].items():
        lo, hi = s["success_interval_95"]
        st = ", ".join(f"{k} {v}" for k, v in sorted(s["status"].items()))
        print(
            f"  {label}: success {s['success_rate']:.3f} (95 % [{lo:.3f}, {hi:.3f}]), "
            f"intercepted {s['intercepted']}/{s['serves']}; status: {st}"
        )
    print(f"rows: {res.rows_path}")
    for f in res.figures:
        print(f"figure: {f}")
    return 0
