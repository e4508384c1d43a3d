"""``badminton study FILE``: many serves over varied parameters, in parallel, resumable."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from badminton_twin.study.backends import DaskSettings

#: A local dask cluster's dashboard (dask's own default; study.backends.DEFAULT_DASHBOARD).
DEFAULT_DASHBOARD = ":8787"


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
    p.add_argument("file", type=Path, nargs="?", help="study file (TOML; see studies/*.toml)")
    p.add_argument(
        "--schema",
        action="store_true",
        help="print the JSON Schema of study files (for editors: e.g. taplo, VS Code) and exit",
    )
    p.add_argument("--out", type=Path, help="result directory (default runs/study/<name>)")
    p.add_argument(
        "--calibration",
        type=Path,
        metavar="FILE",
        help="run on the calibrated twin of FILE (badminton calibrate --out), as the study key "
        'calibration = "FILE" does',
    )
    p.add_argument("--workers", type=int, help="parallel workers (default: all cores)")
    p.add_argument(
        "--backend",
        default="local",
        choices=("local", "dask"),
        help="local (default: this machine's processes) or dask (a dask.distributed cluster)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running dask scheduler (with --backend dask; default: dask's configuration, "
        "e.g. DASK_SCHEDULER_ADDRESS, else a local cluster)",
    )
    p.add_argument(
        "--scheduler-file",
        type=Path,
        metavar="FILE",
        help="the file a running dask scheduler wrote (dask scheduler --scheduler-file FILE)",
    )
    p.add_argument(
        "--dashboard",
        type=dashboard_address,
        metavar="PORT|off",
        help="port of a local dask cluster's dashboard, or off (default 8787; its address is printed)",
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted study in --out")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="show the progress bar (default: yes; --no-progress for none)",
    )
    p.add_argument("--json", action="store_true", help="print a summary as one JSON object")
    return p


def dashboard_address(text: str) -> str:
    """``--dashboard``: a port (0: any free one) as ":PORT", or "off"."""
    if text.strip().lower() in ("off", "none", "no"):
        return "off"
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port in [0, 65535] or off, got {text!r}")
    return f":{port}"


def _dask_settings(args: argparse.Namespace) -> DaskSettings | None:
    """The dask options, checked: each needs --backend dask, one scheduler at most."""
    from badminton_twin.study import StudyError
    from badminton_twin.study.backends import DaskSettings

    given = [
        flag
        for flag, value in (
            ("--scheduler", args.scheduler),
            ("--scheduler-file", args.scheduler_file),
            ("--dashboard", args.dashboard),
        )
        if value is not None
    ]
    if args.backend != "dask":
        if given:
            raise StudyError(f"{given[0]} needs --backend dask")
        return None
    if args.scheduler is not None and args.scheduler_file is not None:
        raise StudyError("--scheduler and --scheduler-file name the scheduler twice: give one")
    dashboard = {None: DEFAULT_DASHBOARD, "off": None}.get(args.dashboard, args.dashboard)
    return DaskSettings(args.scheduler, args.scheduler_file, dashboard)


def run(args: argparse.Namespace) -> int:
    # an output path that cannot be written is reported by badminton.cli.main (OSError: one line, exit 2)
    from badminton_twin.study import StudyError, load_study, run_study, summarize
    from badminton_twin.study.summary import format_summary

    if args.schema:
        from badminton_twin.study.file_model import json_schema

        print(json.dumps(json_schema(), indent=2))
        return 0
    if args.file is None:
        raise StudyError("give a study FILE (see studies/*.toml), or --schema for the file format")
    spec = load_study(args.file, args.calibration)
    dask = _dask_settings(args)
    out = args.out if args.out is not None else Path("runs") / "study" / spec.name
    from badminton_twin.outputs import gate, output

    gate(
        args,
        [output("--out", out, "study")],
        [("FILE", args.file), ("calibration", spec.calibration)],
        resume=args.resume,
    )
    res = run_study(
        spec,
        out,
        workers=args.workers,
        backend=args.backend,
        dask=dask,
        resume=args.resume,
        force=getattr(args, "force", False),
        progress=args.progress,
    )
    summary = summarize(spec, res)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(format_summary(summary))
    print(f"rows: {res.rows_path}")
    for f in res.figures:
        print(f"figure: {f}")
    return 0
