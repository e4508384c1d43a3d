"""``badminton serve``: one complete serve on the twin, scored, optionally recorded to Rerun."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from badminton_twin.cli_types import seed

CONTROLLERS = ("bangbang", "plan", "policy")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "serve",
        help="run one serve on the twin and score it",
        description=(
            "Drop a shuttle, start the controller at t_h - T, and score the serve from MuJoCo "
            "contacts: interception, timing and hit errors, the reward of eq. (9)."
        ),
    )
    p.add_argument(
        "--controller",
        default="bangbang",
        help=f"one of {', '.join(CONTROLLERS)} (default: bangbang, the closed-form profile of the "
        "nominal double integrator)",
    )
    p.add_argument(
        "--plan", type=Path, help="planned profile (from `badminton plan --out`) for --controller plan"
    )
    p.add_argument("--policy", type=Path, help="policy file (from `badminton train`) for --controller policy")
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the sensor noise (--angle-noise, --velocity-noise; default 0)",
    )
    p.add_argument("--rrd", type=Path, help="write a Rerun recording of the serve to this file")
    p.add_argument("--json", action="store_true", help="print the score as one JSON object")
    p.add_argument("--scene", type=Path, help="MJCF scene to use instead of the default twin")
    p.add_argument(
        "--counts-per-rev",
        type=int,
        default=None,
        help="encoder counts per revolution (default: ideal angle)",
    )
    p.add_argument(
        "--angle-noise", type=float, default=0.0, help="encoder angle noise, std in rad (default 0)"
    )
    p.add_argument(
        "--velocity-noise", type=float, default=0.0, help="velocity estimate noise, std in rad/s (default 0)"
    )
    p.add_argument("--latency", type=float, default=None, help="drop-sensor latency in s (default 0.002)")
    p.add_argument("--start-angle", type=float, default=None, help="start angle q(0) in rad (default -pi/4)")
    p.add_argument("--hit-angle", type=float, default=None, help="hit angle q(T) in rad (default 0)")
    p.add_argument("--hit-velocity", type=float, default=None, help="hit velocity in rad/s (default 3)")
    return p


def build_controller(
    name: str, twin: Any, task: Any, *, plan: Path | None = None, policy: Path | None = None
):
    """The controller called ``name`` for ``twin`` and ``task`` (shared by serve, compare, validate)."""
    from badminton_twin.twin import TwinError, nominal_bang_bang

    if name == "bangbang":
        return nominal_bang_bang(twin, task)
    if name == "plan":
        try:
            from badminton_twin.plan_controller import plan_controller
        except ModuleNotFoundError:
            raise TwinError("controller 'plan' is not available in this build") from None
        return plan_controller(twin, task, plan_file=plan)
    if name == "policy":
        if policy is None:
            raise TwinError("--controller policy needs --policy FILE (from `badminton train`)")
        try:
            from badminton_twin.policy_controller import policy_controller
        except ModuleNotFoundError:
            raise TwinError("controller 'policy' is not available in this build") from None
        return policy_controller(twin, task, policy_file=policy)
    raise TwinError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}")


def task_from_args(args: argparse.Namespace):
    from badminton_twin.twin import ServeTask

    defaults = ServeTask()
    return ServeTask(
        start_angle_rad=defaults.start_angle_rad if args.start_angle is None else args.start_angle,
        hit_angle_rad=defaults.hit_angle_rad if args.hit_angle is None else args.hit_angle,
        hit_velocity_rad_s=defaults.hit_velocity_rad_s if args.hit_velocity is None else args.hit_velocity,
    )


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from badminton_twin.twin import EncoderConfig, ServeConfig, ServeRunner, Twin, TwinError
    from badminton_twin.twin.errors import require_non_negative

    task = task_from_args(args)
    kwargs = {}
    if args.latency is not None:
        kwargs["release_sensor_latency_s"] = require_non_negative("--latency", args.latency)
    encoder = EncoderConfig(
        counts_per_rev=args.counts_per_rev,
        angle_noise_std_rad=args.angle_noise,
        velocity_noise_std_rad_s=args.velocity_noise,
    )
    config = ServeConfig(task=task, encoder=encoder, **kwargs)
    twin = Twin(scene_path=args.scene)
    runner = ServeRunner(twin, config)
    if args.controller not in CONTROLLERS:
        raise TwinError(f"unknown controller {args.controller!r}: choose one of {', '.join(CONTROLLERS)}")
    controller = build_controller(args.controller, twin, task, plan=args.plan, policy=args.policy)
    result = runner.run(controller, np.random.default_rng(args.seed))
    if args.rrd is not None:
        from badminton_twin.recording import record_serves

        record_serves(args.rrd, twin, [(controller.name, result)], task=task)
    score = result.score.to_dict()
    if args.json:
        print(json.dumps(score))
    else:
        print(format_score_table({controller.name: score}))
        if args.rrd is not None:
            print(f"\nRerun recording: {args.rrd}  (open it with `rerun {args.rrd}`)")
    return 0


#: (key, label, unit, format) of the rows of the score table.
TABLE_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("intercepted", "intercepted", "", "yn"),
    ("motion_time_s", "motion time T", "s", ".4f"),
    ("measured_motion_time_s", "start to hit angle", "s", ".4f"),
    ("hit_velocity_rad_s", "qdot when q reaches the hit angle", "rad/s", ".3f"),
    ("hit_velocity_error_rad_s", "  its error", "rad/s", "+.3f"),
    ("hit_time_error_s", "hit angle reached - t_h", "s", "+.4f"),
    ("contact_time_error_s", "first contact - t_h", "s", "+.4f"),
    ("contact_offset_m", "contact offset from sweet spot", "m", ".4f"),
    ("contact_offset_vertical_m", "  vertical part", "m", "+.4f"),
    ("racket_speed_at_contact_m_s", "sweet-spot speed at contact", "m/s", ".3f"),
    ("shuttle_speed_after_hit_m_s", "shuttle speed after the hit", "m/s", ".3f"),
    ("total_reward", "total reward, eq. (9)", "", ".1f"),
    ("peak_abs_u_v", "peak |u|", "V", ".3f"),
    ("time_at_saturation_s", "time at saturation", "s", ".3f"),
    ("peak_velocity_rad_s", "peak qdot", "rad/s", ".3f"),
    ("max_flex_angle_rad", "peak racket flex", "rad", ".4f"),
    ("buffer_entered", "safety buffer (8) entered", "", "yn"),
    ("drop_time_s", "T_drop (simulated)", "s", ".4f"),
)


def _fmt(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "yn":
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return format(value, fmt)


def format_score_table(scores: dict[str, dict[str, Any]]) -> str:
    """A plain-text table: one row per score, one column per controller."""
    names = list(scores)
    label_w = max(len(f"{lab} [{u}]" if u else lab) for _, lab, u, _ in TABLE_ROWS)
    col_w = max(12, *(len(n) for n in names))
    lines = [f"{'serve':<{label_w}}  " + "  ".join(f"{n:>{col_w}}" for n in names)]
    lines.append("-" * len(lines[0]))
    for key, lab, unit, fmt in TABLE_ROWS:
        label = f"{lab} [{unit}]" if unit else lab
        cells = [_fmt(scores[n].get(key), fmt) for n in names]
        lines.append(f"{label:<{label_w}}  " + "  ".join(f"{c:>{col_w}}" for c in cells))
    return "\n".join(lines)
