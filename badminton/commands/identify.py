"""``badminton identify``: the closed-loop excitation experiment on the twin and the model fit."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from badminton_twin.cli_types import seed
from badminton_twin.commands.excite import add_sensing_arguments, encoder_from_args
from badminton_twin.variation_args import add_variation_argument


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "identify",
        help="identify the hit axis's LTI model on the twin (FRF + least-squares fit)",
        description=(
            "Excite the twin's hit axis with a multisine under a weak PD loop, estimate the FRF from "
            "the drive voltage to the hit angle with the three-signal (indirect) method, fit a "
            "continuous-time state-space model with outputs (q, qdot), and write it as a JSON model "
            "file (Section III, Figure 4). Then, unless --no-friction, a constant-velocity experiment "
            "(PI velocity loop) measures the Coulomb and viscous friction in volts, the fit's friction "
            "pole is replaced by the viscous one and the file gains a friction block. Without --out the "
            "model goes to the cache that `badminton plan` and `serve --controller plan` use."
        ),
    )
    p.add_argument("--out", type=Path, help="model file to write (default: the twin's cached model)")
    p.add_argument(
        "--png", type=Path, help="write a Figure-4-like PNG (measured FRF dashed, model solid, coherence)"
    )
    p.add_argument("--order", type=int, default=4, help="model order (states, >= 2; default 4)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the multisine phases (default 0)")
    p.add_argument("--json", action="store_true", help="print a JSON summary (fit error, band, poles, file)")
    p.add_argument(
        "--period",
        type=float,
        default=None,
        help="multisine period in s = Welch segment (default 10; with --log: the log's metadata period_s)",
    )
    p.add_argument(
        "--periods", type=int, default=4, help="periods simulated, the first is dropped (default 4)"
    )
    p.add_argument("--amplitude", type=float, default=0.15, help="peak reference voltage in V (default 0.15)")
    p.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=(0.5, 50.0),
        metavar=("LO", "HI"),
        help="fit band in Hz (default 0.5 50)",
    )
    p.add_argument("--scene", type=Path, help="MJCF scene to identify instead of the default twin")
    p.add_argument(
        "--log",
        type=Path,
        help="identify from this measured frf log (docs/log_format.md) instead of the twin; needs --out",
    )
    p.add_argument(
        "--friction-log",
        type=Path,
        help="with --log: the friction log (PI velocity loop) for the friction block",
    )
    add_sensing_arguments(p)
    add_variation_argument(p)
    p.add_argument(
        "--calibration",
        type=Path,
        help="identify the calibrated twin (`badminton calibrate --out`); needs --out",
    )
    p.add_argument(
        "--no-friction",
        action="store_true",
        help="skip the constant-velocity friction experiment (no friction block, the fit as fitted)",
    )
    return p


def _measured(args: argparse.Namespace, config):  # type: ignore[no-untyped-def]
    """``--log``, or the twin (varied, calibrated, noisy) measured as a robot: the result."""
    from badminton_twin.control.errors import ControlError
    from badminton_twin.control.identify_log import identify_measured_to_file
    from badminton_twin.variation_args import parse_variation

    variation, delay = parse_variation(args.variation)
    record = None
    if args.calibration is not None:
        from badminton_twin.control.calibration_file import load_calibration

        if args.variation or args.log is not None:
            raise ControlError("--calibration identifies the calibrated twin: not with --variation or --log")
        cal = load_calibration(args.calibration)
        variation, delay, record = cal.variation, cal.drive_delay_s, cal.record()
    found = identify_measured_to_file(
        config,
        args.seed,
        str(args.out),
        log=None if args.log is None else str(args.log),
        friction_log=None if args.friction_log is None or args.no_friction else str(args.friction_log),
        period_s=args.period if args.log is not None and args.period_given else None,
        scene=None if args.scene is None else str(args.scene),
        variation=variation,
        drive_delay_s=delay,
        encoder=encoder_from_args(args),
        noise_seed=args.noise_seed,
        calibration=record,
    )
    return found.result


#: Relative RMS fit error above which identify warns.
POOR_FIT = 0.1


def run(args: argparse.Namespace) -> int:
    from badminton_twin.control.errors import ControlError
    from badminton_twin.control.identify import ExcitationConfig, IdentifyConfig
    from badminton_twin.control.model_cache import identify_to_file

    args.period_given = args.period is not None
    if args.period is None:
        args.period = 10.0
    lo, hi = args.band
    excited = (min(0.3, 0.6 * lo), max(60.0, 1.2 * hi))
    config = IdentifyConfig(
        excitation=ExcitationConfig(
            period_s=args.period,
            periods=args.periods,
            excited_band_hz=excited,
            reference_peak_v=args.amplitude,
        ),
        fit_band_hz=(lo, hi),
        order=args.order,
        **({"friction": None} if args.no_friction else {}),
    )
    for flag, path, suffixes in (("--out", args.out, (".json",)), ("--png", args.png, (".png",))):
        if path is not None and path.suffix.lower() not in suffixes:
            raise ControlError(f"{flag} {path}: expected a {' or '.join(suffixes)} file")
    from badminton_twin.outputs import gate, output

    measured = args.log is not None or args.variation or args.counts_per_rev is not None
    measured = measured or args.calibration is not None
    measured = measured or bool(args.angle_noise or args.velocity_noise)
    if args.log is not None:
        from badminton_twin.commands.excite import SENSING_FLAGS, refuse_unused

        design = (("--seed", "seed", 0), ("--periods", "periods", 4), ("--amplitude", "amplitude", 0.15))
        refuse_unused(
            args,
            (*design, *SENSING_FLAGS),
            "does not apply with --log: the log was measured (its excitation and sensor are in it)",
        )
    else:
        from badminton_twin.commands.excite import refuse_idle_noise_seed

        refuse_idle_noise_seed(args)
    if args.friction_log is not None and args.log is None:
        raise ControlError("--friction-log goes with --log (the frf log)")
    if args.log is not None and (args.variation or (args.no_friction and args.friction_log is not None)):
        raise ControlError(
            "--log identifies the robot's data: --variation does not apply (and --no-friction drops --friction-log)"
        )
    if measured and args.out is None:
        raise ControlError(
            "a measured model (--log, or the twin with --variation or sensor noise) needs --out FILE.json: "
            "it never goes into the twin's own cache"
        )
    gate(
        args,
        [output("--out", args.out, "lti-model"), output("--png", args.png, "png")],
        [
            ("--scene", args.scene),
            ("--log", args.log),
            ("--friction-log", args.friction_log),
            ("--calibration", args.calibration),
        ],
    )
    if measured:
        result, out = _measured(args, config), args.out
    else:
        result, out = identify_to_file(config, args.seed, scene=args.scene, out=args.out)
    if result.fit.relative_rms_error > POOR_FIT:
        print(
            f"badminton: warning: the order-{args.order} fit misses the measured FRF by "
            f"{100 * result.fit.relative_rms_error:.0f} % RMS in {lo:g}-{hi:g} Hz (try another --order)",
            file=sys.stderr,
        )
    if args.png is not None:
        from badminton_twin.reports.model_figures import frf_figure

        frf_figure(
            result.frf.frequency_hz,
            result.frf.g,
            result.frf.coherence_rq,
            result.model,
            args.png,
            band_hz=(lo, hi),
        )
    fit = result.fit
    exp = result.model.metadata["experiment"]
    summary = {
        "model_file": str(out),
        "calibration": result.model.metadata.get("calibration"),
        "order": fit.order,
        "band_hz": list(fit.band_hz),
        "relative_rms_error": fit.relative_rms_error,
        "max_relative_error": fit.max_relative_error,
        "magnitude_rms_error_db": fit.magnitude_rms_error_db,
        "phase_rms_error_deg": fit.phase_rms_error_deg,
        "poles": fit.poles_hz,
        "zeros": fit.zeros_hz,
        "min_coherence_in_band": exp["min_coherence_rq_in_band"],
        "peak_abs_u_v": exp["peak_abs_u_v"],
        "q_range_rad": exp["q_range_rad"],
        "experiment_s": args.period * args.periods,
        "wall_time_s": result.wall_time_s,
        "png": None if args.png is None else str(args.png),
        "friction": None if result.model.friction is None else result.model.friction.to_json_dict(),
    }
    if summary["friction"] is not None:
        summary["friction"].pop("frf_model", None)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"identified a {fit.order}-state model of the hit axis "
        f"({summary['experiment_s']:g} s of closed-loop multisine)"
    )
    print(f"  fit band            {lo:g}-{hi:g} Hz, {result.frf.frequency_hz.size} lines measured")
    print(f"  relative error      rms {fit.relative_rms_error:.4f}, max {fit.max_relative_error:.4f}")
    print(
        f"  magnitude / phase   rms {fit.magnitude_rms_error_db:.3f} dB / {fit.phase_rms_error_deg:.3f} deg"
    )
    print(f"  min coherence r->q  {exp['min_coherence_rq_in_band']:.6f}")
    print(f"  poles               {'; '.join(fit.poles_hz)}")
    print(f"  zeros               {'; '.join(fit.zeros_hz) or '-'}")
    print(
        f"  peak |u|            {exp['peak_abs_u_v']:.3f} V, "
        f"q in [{exp['q_range_rad'][0]:.3f}, {exp['q_range_rad'][1]:.3f}] rad"
    )
    fr = result.model.friction
    if fr is not None:
        pole = fr.details.get("pole_correction", {})
        print(
            f"  friction            Coulomb {1e3 * fr.coulomb_v:.4f} +- {1e3 * (fr.coulomb_std_v or 0):.4f} mV, "
            f"viscous {1e3 * (fr.viscous_v_s_rad or 0):.4f} +- {1e3 * (fr.viscous_std_v_s_rad or 0):.4f} mV s/rad"
        )
        print(
            f"  friction pole       {pole.get('fitted_pole_rad_s', float('nan')):.4g} rad/s fitted -> "
            f"{pole.get('viscous_pole_rad_s', float('nan')):.4g} rad/s (viscous)"
        )
    print(f"model file: {out}")
    if args.png is not None:
        print(f"figure: {args.png}")
    return 0
