"""``badminton compare``: the paper's comparison (Section V) on the twin, one report folder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from badminton_twin.cli_types import seed

#: ``--quick``: mNAC trains 30 episodes (200 without it), the switching learner 80 and mNAC on the
#: time-optimal task 30 (200 each), no column is validated (100 combined serves and every sweep
#: each without it), no optimum of eq. (9), Figures 8, 9 and the MPC's own motion are not drawn
#: (compare_figures.QUICK_LEFT_OUT), nor the training runs' own hit_motion.png (docs/speed.md).
QUICK_EPISODES = 30
QUICK_SWITCHING_EPISODES = 80  # its check takes 21: at 60, seed 3 stopped short of 5 % of T*


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "compare",
        help="identify, plan, train mNAC and serve with both: a report like Section V",
        description=(
            "Run the whole chain on the default twin from nothing (identify the model, plan the "
            "time-optimal serve, train mNAC or reuse --policy, serve with both) and write a report "
            "folder: README.md with the table and the paper's figures, summary.json, the PNGs and one "
            "Rerun recording of both serves."
        ),
    )
    p.add_argument(
        "--out", type=Path, default=Path("runs/compare"), help="report folder (default runs/compare)"
    )
    p.add_argument("--seed", type=seed, default=0, help="seed of identification and training (default 0)")
    p.add_argument("--policy", type=Path, help="reuse this policy file instead of training")
    p.add_argument("--episodes", type=int, default=None, help="training episodes (default 200, the paper's)")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke run of a few seconds: mNAC {QUICK_EPISODES} episodes, the switching learner "
        f"{QUICK_SWITCHING_EPISODES} and mNAC on the time-optimal task {QUICK_EPISODES} (200 each without "
        "it), no validation verdicts, no optimum of eq. (9); Figures 8, 9, the MPC's own motion and the "
        "training runs' own hit-motion figures left out",
    )
    p.add_argument(
        "--calibration",
        type=Path,
        help="run the whole chain on the calibrated twin (`badminton calibrate --out`): its factors and dead time",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--video",
        action="store_true",
        help="also film every serve side by side into serves.mp4 (about 20 s; needs MUJOCO_GL=egl and the [video] extra)",
    )
    return p


def run(args: argparse.Namespace) -> int:
    from badminton_twin.compare import CompareConfig, run_compare
    from badminton_twin.reports.compare_report import markdown_table
    from badminton_twin.twin import TwinError

    if args.quick and args.episodes is not None:
        raise TwinError("--quick and --episodes are exclusive")
    episodes = QUICK_EPISODES if args.quick else (200 if args.episodes is None else args.episodes)
    from badminton_twin.training import MAX_EPISODES  # the range of train's --episodes

    if episodes > MAX_EPISODES:  # (>= 1 is compare's own check)
        raise TwinError(f"--episodes must be <= {MAX_EPISODES} (train's range), got {episodes}")
    if args.policy is not None and not args.policy.is_file():
        raise TwinError(f"policy file not found: {args.policy}")
    from dataclasses import replace

    from badminton_twin.atomic import atomic_folder
    from badminton_twin.outputs import gate, output, relocate_text_paths

    gate(
        args,
        [output("--out", args.out, "compare")],
        [("--policy", args.policy), ("--calibration", args.calibration)],
    )
    calibration = None if args.calibration is None else args.calibration.resolve()
    if calibration is not None:  # checked before anything is identified, planned or written
        from badminton_twin.control.calibration_file import load_calibration

        load_calibration(calibration)
    policy = None if args.policy is None else args.policy.resolve()
    if policy is not None:  # refused before anything is identified, planned or written
        from badminton_twin.learn import load_policy

        load_policy(policy)
    quick = (
        {
            "switching_episodes": QUICK_SWITCHING_EPISODES,
            "mnac_min_episodes": QUICK_EPISODES,
            "verdicts": False,
            "all_figures": False,
            "reward_optimum": False,
            "hit_motion_figures": False,
        }
        if args.quick
        else {}
    )
    cfg = CompareConfig(
        out_dir=args.out,
        seed=args.seed,
        episodes=episodes,
        policy_file=policy,
        video=args.video,
        calibration=calibration,
        **quick,
    )
    with atomic_folder(args.out) as tmp:  # the report appears complete, or not at all
        summary = run_compare(replace(cfg, out_dir=tmp), progress=not args.json and sys.stderr.isatty())
        relocate_text_paths(tmp, tmp, args.out, (".json", ".md"))
    summary = json.loads(
        json.dumps(summary, default=float).replace(json.dumps(str(tmp))[1:-1], str(args.out))
    )
    if args.json:
        print(json.dumps(summary, default=float, sort_keys=True))
    else:
        print(markdown_table(summary["table"]))
        print(f"\nreport: {args.out / 'README.md'}   Rerun: {args.out / 'serves.rrd'}")
        if "video" in summary:
            print(summary["video"])
    return 0
