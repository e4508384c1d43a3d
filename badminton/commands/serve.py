"""``badminton serve``: one complete serve on the twin, scored, optionally recorded to Rerun."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from badminton_twin.cli_types import seed
from badminton_twin.controllers.flags import add_controller_arguments, controller_from_args, file_flags
from badminton_twin.reports.rerun_sinks import add_live_arguments, sinks_from_args
from badminton_twin.variation_args import add_variation_argument


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "serve",
        help="run one serve on the twin and score it",
        description=(
            "Drop a shuttle, start the controller at t_h - T, and score the serve from MuJoCo "
            "contacts: interception, timing and hit errors, the reward of eq. (9)."
        ),
    )
    add_controller_arguments(p)
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the sensor noise (--angle-noise, --velocity-noise; default 0)",
    )
    p.add_argument("--rrd", type=Path, help="write a Rerun recording of the serve to this file")
    add_live_arguments(p)
    p.add_argument(
        "--video",
        type=Path,
        metavar="FILE.mp4",
        help="write an MP4 of the serve, rendered offscreen (MUJOCO_GL=egl without a display), slowed "
        "down around the hit, with time, q, qdot and u drawn on it (needs the [video] extra)",
    )
    p.add_argument(
        "--camera", default=None, help="scene camera of --video: side or shuttle_fall (default side)"
    )
    p.add_argument("--fps", type=int, default=None, help="frames per second of --video (default 30, 1..240)")
    p.add_argument("--json", action="store_true", help="print the score as one JSON object")
    add_variation_argument(p)
    p.add_argument(
        "--calibration",
        type=Path,
        help="serve on the calibrated twin (`badminton calibrate --out`): its factors and dead time",
    )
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
    p.add_argument(
        "--scenario",
        default="paper",
        help="paper (default: 3 rad/s, 1 m drop) or serve (the best attempt at a legal singles serve: "
        "9 rad/s, 1.5 m drop, the robot 10 cm lower); the options below and --hit-velocity, "
        "--hit-angle override it",
    )
    p.add_argument("--drop-height", type=float, default=None, help="drop of the cork centre to the hit, m")
    p.add_argument("--robot-x", type=float, default=None, help="the robot's base across the court, m")
    p.add_argument(
        "--robot-y", type=float, default=None, help="the robot's base along the court, m (net at 0)"
    )
    p.add_argument(
        "--robot-yaw", type=float, default=None, help="the serve direction from +y towards -x, deg"
    )
    p.add_argument(
        "--robot-height",
        type=float,
        default=None,
        help="the robot's base above the court, m (negative: lower)",
    )
    return p


def _scenario(args: argparse.Namespace):
    """The serve scenario of --scenario with the placement and drop options applied."""
    from dataclasses import replace

    from badminton_twin.twin import TwinError
    from badminton_twin.twin.court import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise TwinError(f"unknown scenario {args.scenario!r} (one of {', '.join(SCENARIOS)})")
    sc = SCENARIOS[args.scenario]
    moves = {
        "robot_x_m": args.robot_x,
        "robot_y_m": args.robot_y,
        "robot_yaw_deg": args.robot_yaw,
        "robot_base_height_m": args.robot_height,
    }
    placement = replace(sc.placement, **{k: v for k, v in moves.items() if v is not None})
    drop = sc.drop_height_m if args.drop_height is None else args.drop_height
    return replace(sc, placement=placement, drop_height_m=drop)


def task_from_args(args: argparse.Namespace):
    from badminton_twin.twin import ServeTask

    defaults = ServeTask()
    sc = _scenario(args) if hasattr(args, "scenario") else None
    hit_angle = defaults.hit_angle_rad if sc is None else sc.hit_angle_rad
    hit_velocity = defaults.hit_velocity_rad_s if sc is None else sc.hit_velocity_rad_s
    return ServeTask(
        start_angle_rad=defaults.start_angle_rad if args.start_angle is None else args.start_angle,
        hit_angle_rad=hit_angle if args.hit_angle is None else args.hit_angle,
        hit_velocity_rad_s=hit_velocity if args.hit_velocity is None else args.hit_velocity,
    )


def _check_ranges(args: argparse.Namespace) -> None:
    """Every option a study also varies takes the parameter registry's range; the video's
    options apply only with --video."""
    from badminton_twin.study.parameters import PARAMETERS
    from badminton_twin.twin import TwinError

    for flag, key, value in (  # every option a study also varies: the registry's range
        ("--robot-x", "robot_x_m", args.robot_x),
        ("--robot-y", "robot_y_m", args.robot_y),
        ("--robot-yaw", "robot_yaw_deg", args.robot_yaw),
        ("--robot-height", "robot_base_height_m", args.robot_height),
        ("--drop-height", "drop_height_m", args.drop_height),
        ("--hit-velocity", "target_hit_velocity_rad_s", args.hit_velocity),
        ("--hit-angle", "target_hit_angle_rad", args.hit_angle),
    ):
        if value is not None:
            PARAMETERS[key].check(flag, value)
    if args.video is None:  # options of the video: without it they do not apply
        for flag, value in (("--fps", args.fps), ("--camera", args.camera)):
            if value is not None:
                raise TwinError(f"{flag} applies only with --video FILE.mp4")


def _latency(value: float) -> float:
    """``--latency``: the true drop-sensor latency, in the registry's range of its error
    (``sensor_latency_error_s``) about the nominal latency the scheduler compensates."""
    import math

    from badminton_twin.study.parameters import NOMINAL_SENSOR_LATENCY_S, PARAMETERS
    from badminton_twin.twin import TwinError

    err = PARAMETERS["sensor_latency_error_s"]
    lo, hi = (
        NOMINAL_SENSOR_LATENCY_S + float(err.minimum or 0.0),
        NOMINAL_SENSOR_LATENCY_S + float(err.maximum or 0.0),
    )
    if not (math.isfinite(value) and lo <= value <= hi):
        raise TwinError(
            f"--latency must be in [{lo:g}, {hi:g}] s (the nominal {NOMINAL_SENSOR_LATENCY_S:g} s plus the "
            f"registry's sensor_latency_error_s range), got {value:g}"
        )
    return float(value)


def run(args: argparse.Namespace) -> int:
    from badminton_twin.controllers import serve_once
    from badminton_twin.study.parameters import PARAMETERS
    from badminton_twin.twin import EncoderConfig, ServeConfig

    _check_ranges(args)
    task = task_from_args(args)
    kwargs = {}
    if args.latency is not None:
        kwargs["release_sensor_latency_s"] = _latency(args.latency)
    encoder = EncoderConfig(
        counts_per_rev=args.counts_per_rev,
        angle_noise_std_rad=args.angle_noise,
        velocity_noise_std_rad_s=args.velocity_noise,
    )
    for flag, key, value in (  # the ranges of the study/validate parameter registry
        ("--counts-per-rev", "encoder_counts_per_rev", args.counts_per_rev),
        ("--angle-noise", "angle_noise_std_rad", args.angle_noise),
        ("--velocity-noise", "velocity_noise_std_rad_s", args.velocity_noise),
    ):
        if value is not None:
            PARAMETERS[key].check(flag, value)
    sc = _scenario(args)
    from badminton_twin.variation_args import parse_variation

    variation, robot_delay = parse_variation(args.variation)
    calibration = None
    if args.calibration is not None:
        from badminton_twin.control.calibration_file import load_calibration

        calibration = load_calibration(args.calibration)
    # the drive's dead time: the robot's (--variation), else the calibrated twin's
    delay = robot_delay if args.variation or calibration is None else calibration.drive_delay_s
    config = ServeConfig(
        task=task,
        encoder=encoder,
        drop_height_m=sc.drop_height_m,
        placement=sc.placement,
        drive_delay_s=delay,
        **kwargs,
    )
    from badminton_twin.outputs import gate, output

    gate(
        args,
        [output("--rrd", args.rrd, "rrd"), output("--video", getattr(args, "video", None), "video")],
        [*file_flags(args), ("--scene", args.scene), ("--calibration", args.calibration)],
    )
    sinks = sinks_from_args(args, args.rrd)
    kind, file, options = controller_from_args(args)
    video_config = None
    if args.video is not None:
        from badminton_twin.reports.video import VideoConfig

        video_config = VideoConfig(
            camera="side" if args.camera is None else args.camera, fps=30 if args.fps is None else args.fps
        )
    twin, controller, result = serve_once(
        kind,
        config,
        file=file,
        scene=args.scene,
        seed=args.seed,
        options=options,
        variation=variation if args.variation else None,
        calibration=calibration,
    )
    video = None
    if video_config is not None:
        from badminton_twin.reports.video import render_serve_video

        video = render_serve_video(args.video, twin, result.trace, video_config)
    if sinks.wanted:
        from badminton_twin.reports.recording import record_serves

        log = getattr(controller, "vision_log", None)
        vision = {controller.name: log()} if callable(log) else None
        record_serves(sinks, twin, [(controller.name, result)], task=task, vision=vision)
    score = result.score.to_dict()
    if args.json:  # the backends that ran beside the score (twin.step.backend)
        print(
            json.dumps(
                {
                    **score,
                    "step_backend": result.step_backend,
                    "motion_backend": result.motion_backend,
                    "calibration": None if calibration is None else calibration.record(),
                    "variation": {k.strip(): float(v) for k, v in (i.split("=", 1) for i in args.variation)}
                    or None,
                }
            )
        )
    else:
        from badminton_twin.reports.score_table import format_score_table

        print(format_score_table({controller.name: score}))
        if sinks.wanted:
            print(f"\nRerun recording: {sinks.describe()}")
        if video is not None:
            print(
                f"\nVideo: {video.path}  ({video.frames} frames, {video.duration_s:.1f} s, camera {video.camera})"
            )
    return 0
