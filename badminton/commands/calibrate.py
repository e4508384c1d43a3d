"""``badminton calibrate``: the twin's physical factors fitted to measured logs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "calibrate",
        help="fit the twin's inertias, frictions, flex and drive delay to measured logs",
        description=(
            "Replay each log's reference through its recorded loop on the twin's MuJoCo physics and fit "
            "the rotor and racket inertia, the Coulomb and viscous friction, the flex stiffness and "
            "damping and the drive's dead time (1 ms grid) by output error. The drive gain is held at "
            "nominal: voltage-to-angle logs cannot separate it from a common scale of the others "
            "(docs/robot_data.md). Writes the factors with 95 %% intervals, the residual per log and "
            "the prediction error on --holdout logs."
        ),
    )
    p.add_argument(
        "logs", nargs="+", type=Path, metavar="LOG", help="measurement logs (CSV, docs/log_format.md)"
    )
    p.add_argument("--out", type=Path, required=True, help="the calibration file to write (JSON)")
    p.add_argument(
        "--holdout",
        type=Path,
        action="append",
        default=[],
        metavar="LOG",
        help="a log to predict, not fit (repeatable)",
    )
    p.add_argument(
        "--hold",
        action="append",
        default=[],
        metavar="KEY",
        help="hold this factor at nominal instead of fitting it (repeatable; e.g. one the logs cannot determine)",
    )
    p.add_argument("--scene", type=Path, help="MJCF scene of the base twin instead of the default")
    p.add_argument(
        "--json", action="store_true", help="print parameters, residual_nrmse, holdout_nrmse, unidentifiable"
    )
    return p


def run(args: argparse.Namespace) -> int:
    from badminton_twin.control.calibrate import calibrate_to_file
    from badminton_twin.control.errors import ControlError
    from badminton_twin.outputs import gate, output

    if args.out.suffix.lower() != ".json":
        raise ControlError(f"--out {args.out}: expected a .json file")
    inputs = (
        [("LOG", p) for p in args.logs] + [("--holdout", p) for p in args.holdout] + [("--scene", args.scene)]
    )
    gate(args, [output("--out", args.out, "calibration")], inputs)
    doc = calibrate_to_file(
        [str(p) for p in args.logs],
        str(args.out),
        holdout=[str(p) for p in args.holdout],
        scene=None if args.scene is None else str(args.scene),
        hold=list(args.hold),
    )
    if args.json:
        keys = ("parameters", "residual_nrmse", "holdout_nrmse", "unidentifiable")
        print(json.dumps({k: doc[k] for k in keys}))
        return 0
    print(f"calibrated on {len(args.logs)} log(s) ({doc['replays']} replays, {doc['cpu_time_s']:.1f} s CPU)")
    for key, p in doc["parameters"].items():
        unit = " s" if key == "drive_delay_s" else ""
        held = "  (held)" if p["ci_low"] == p["ci_high"] == p["value"] and key != "drive_delay_s" else ""
        print(f"  {key:24s} {p['value']:.4g}{unit}  [{p['ci_low']:.4g}, {p['ci_high']:.4g}]{held}")
    for name, e in doc["residual_nrmse"].items():
        print(f"  residual NRMSE  {100 * e:.3f} %  {name}")
    if doc["holdout_nrmse"] is not None:
        print(f"  holdout NRMSE   {100 * doc['holdout_nrmse']:.3f} % (worst of {len(args.holdout)})")
    print(f"  unidentifiable  {', '.join(doc['unidentifiable']) or '-'}")
    print(f"calibration file: {args.out}")
    return 0
