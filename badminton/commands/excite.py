"""``badminton excite``: the excitations to play on the robot, or on the twin as a stand-in robot."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from badminton_twin.cli_types import seed
from badminton_twin.variation_args import add_variation_argument


def add_sensing_arguments(p: argparse.ArgumentParser) -> None:
    """The realistic-sensing options (as `serve`'s) and the seed of their noise."""
    p.add_argument(
        "--counts-per-rev", type=int, default=None, help="encoder counts per revolution (default: ideal)"
    )
    p.add_argument(
        "--angle-noise", type=float, default=0.0, help="encoder angle noise, std in rad (default 0)"
    )
    p.add_argument(
        "--velocity-noise", type=float, default=0.0, help="velocity noise, std in rad/s (default 0)"
    )
    p.add_argument("--noise-seed", type=seed, default=0, help="seed of the sensor noise (default 0)")


def encoder_from_args(args: argparse.Namespace):
    from badminton_twin.study.parameters import PARAMETERS
    from badminton_twin.twin import EncoderConfig

    for flag, key, value in (
        ("--counts-per-rev", "encoder_counts_per_rev", args.counts_per_rev),
        ("--angle-noise", "angle_noise_std_rad", args.angle_noise),
        ("--velocity-noise", "velocity_noise_std_rad_s", args.velocity_noise),
    ):
        if value is not None:
            PARAMETERS[key].check(flag, value)
    return EncoderConfig(
        counts_per_rev=args.counts_per_rev,
        angle_noise_std_rad=args.angle_noise,
        velocity_noise_std_rad_s=args.velocity_noise,
    )


def add_multisine_arguments(p: argparse.ArgumentParser) -> None:
    """identify's multisine options (the same design)."""
    p.add_argument("--seed", type=seed, default=0, help="seed of the multisine phases (default 0)")
    p.add_argument("--period", type=float, default=10.0, help="multisine period in s (default 10)")
    p.add_argument("--periods", type=int, default=4, help="periods, the first is the transient (default 4)")
    p.add_argument("--amplitude", type=float, default=0.15, help="peak reference voltage in V (default 0.15)")
    p.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=(0.5, 50.0),
        metavar=("LO", "HI"),
        help="fit band in Hz (default 0.5 50)",
    )


#: (flag, attribute, default) of the sensing options and of the multisine's design.
SENSING_FLAGS = (
    ("--counts-per-rev", "counts_per_rev", None),
    ("--angle-noise", "angle_noise", 0.0),
    ("--velocity-noise", "velocity_noise", 0.0),
    ("--noise-seed", "noise_seed", 0),
)
MULTISINE_FLAGS = (
    ("--seed", "seed", 0),
    ("--period", "period", 10.0),
    ("--periods", "periods", 4),
    ("--band", "band", (0.5, 50.0)),
)


def refuse_unused(args: argparse.Namespace, flags, why: str) -> None:  # type: ignore[no-untyped-def]
    """ControlError naming the first of ``flags`` given a value other than its default: an
    option that does nothing here is refused, never silently ignored (``why``: where it applies)."""
    from badminton_twin.control.errors import ControlError

    for flag, attr, default in flags:
        value = getattr(args, attr, default)
        if (tuple(value) if isinstance(value, list) else value) != default:
            raise ControlError(f"{flag} {why}")


def refuse_idle_noise_seed(args: argparse.Namespace) -> None:
    """``--noise-seed`` seeds only the sensor noise: without --angle-noise or --velocity-noise it
    would change nothing (quantization draws nothing)."""
    from badminton_twin.control.errors import ControlError

    if args.noise_seed != 0 and not (args.angle_noise or args.velocity_noise):
        raise ControlError(
            "--noise-seed applies only with --angle-noise or --velocity-noise (the noise it seeds)"
        )


#: The highest frequency a 1 ms sample grid carries.
NYQUIST_HZ = 500.0


def excitation_from_args(args: argparse.Namespace):
    import math

    from badminton_twin.control.errors import ControlError
    from badminton_twin.control.identify import ExcitationConfig

    lo, hi = args.band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi <= NYQUIST_HZ):
        raise ControlError(
            f"--band LO HI: need 0 < LO < HI <= {NYQUIST_HZ:g} Hz (1 ms samples), got {lo:g} {hi:g}"
        )
    return ExcitationConfig(
        period_s=args.period,
        periods=args.periods,
        excited_band_hz=(min(0.3, 0.6 * lo), max(60.0, 1.2 * hi)),
        reference_peak_v=args.amplitude,
    )


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "excite",
        help="write the excitation signals to play on the robot (or play them on the twin: --run-on-twin)",
        description=(
            "Write an identification experiment as a CSV file (docs/log_format.md): frf, identify's "
            "multisine under its weak PD loop; friction, velocity references for a PI velocity loop; "
            "steps, voltage doublets and a chirp under the PD loop. The file records its sample time, "
            "its loop and the envelope it keeps on the nominal twin. With --run-on-twin --log the "
            "experiment is played on the twin (--variation: as another robot; realistic sensing) and "
            "the measurement log written in the same format."
        ),
    )
    p.add_argument("--experiment", required=True, choices=("frf", "friction", "steps"))
    p.add_argument("--out", type=Path, help="the excitation file to write (CSV)")
    p.add_argument("--run-on-twin", action="store_true", help="play the excitation on the twin")
    p.add_argument("--log", type=Path, help="with --run-on-twin: the measurement log to write (CSV)")
    add_multisine_arguments(p)
    add_sensing_arguments(p)
    add_variation_argument(p)
    p.add_argument("--scene", type=Path, help="MJCF scene instead of the default twin")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    return p


def run(args: argparse.Namespace) -> int:
    from badminton_twin.control.errors import ControlError
    from badminton_twin.control.excite import excite
    from badminton_twin.outputs import gate, output
    from badminton_twin.variation_args import parse_variation

    if args.out is None and args.log is None:
        raise ControlError("give --out FILE.csv (the excitation) and/or --run-on-twin --log OUT.csv")
    if (args.log is not None) != bool(args.run_on_twin):
        raise ControlError("--log and --run-on-twin go together (the log is of the twin's run)")
    if args.variation and not args.run_on_twin:
        raise ControlError("--variation needs --run-on-twin (it varies the twin the excitation is played on)")
    if not args.run_on_twin:
        refuse_unused(args, SENSING_FLAGS, "applies only with --run-on-twin (the sensor of the twin's run)")
    refuse_idle_noise_seed(args)
    if args.experiment != "frf":
        refuse_unused(args, MULTISINE_FLAGS, "applies only with --experiment frf (the multisine)")
    if args.experiment == "friction":
        refuse_unused(
            args, (("--amplitude", "amplitude", 0.15),), "applies only with --experiment frf or steps"
        )
    for flag, path in (("--out", args.out), ("--log", args.log)):
        if path is not None and path.suffix.lower() != ".csv":
            raise ControlError(f"{flag} {path}: expected a .csv file")
    if args.out is not None and args.log is not None and args.out.resolve() == args.log.resolve():
        raise ControlError("--out and --log name the same file")
    variation, delay = parse_variation(args.variation)
    gate(
        args,
        [output("--out", args.out, "excitation"), output("--log", args.log, "twin-log")],
        [("--scene", args.scene)],
    )
    summary = excite(
        args.experiment,
        excitation=excitation_from_args(args),
        seed=args.seed,
        out=None if args.out is None else str(args.out),
        log=None if args.log is None else str(args.log),
        scene=None if args.scene is None else str(args.scene),
        variation=variation,
        drive_delay_s=delay,
        encoder=encoder_from_args(args),
        noise_seed=args.noise_seed,
    )
    if args.json:
        print(json.dumps(summary))
        return 0
    env = summary["envelope_on_nominal_twin"]
    print(
        f"{args.experiment} excitation: {summary['samples']} samples at {summary['sample_time_s']:g} s "
        f"({summary['duration_s']:g} s), loop {summary['loop']['kind']}"
    )
    print(
        f"  on the nominal twin: peak |u| {env['peak_abs_u_v']:.3f} V, "
        f"q in [{env['q_range_rad'][0]:.3f}, {env['q_range_rad'][1]:.3f}] rad"
    )
    if args.out is not None:
        print(f"excitation file: {args.out}")
    if args.log is not None:
        print(f"log of the twin's run: {args.log}")
    return 0
