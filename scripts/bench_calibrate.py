"""Calibration benchmark (issue 22): recovery, interval coverage and CPU time on fresh variations.

Each run draws a variation the calibration is not told (every factor of ModelVariation but
the common bearing factor uniform in +-20 %, a dead time from {0, 1, 2} ms), plays the three
excitations of ``badminton excite`` (frf with a 5 s period x 2, friction, steps: about 10-14 s
each) and a held-out steps log on that twin with a 4096-count encoder and 0.02 rad/s velocity
noise, calibrates on the three and predicts the fourth. Each log starts a random fraction of
a count away from the excitation's start angle: where a robot's axis sits between two encoder
counts is not known, and the calibration's intervals must not rely on it.

The drive gain is held at nominal (control/calibrate.py), so the truth the fitted factors are
compared with is the variation divided by its gain, the rotor absorbing the unscaled hub:
``rotor_eq = (s_r R + hub (1 - g)) / (g R)``. That equivalence is exact in MuJoCo (to about
1e-16 rad, tests/test_variation_constants.py) because a variation recomputes the constants
MuJoCo derives from the inertias (``dof_invweight0``, which sets the friction constraint's
softness, and the rest: twin/variation.py); before it did, the gain-1 twin of the same q(t) had
Coulomb and viscous factors about 0.01 % off ``equivalent``. The coverage is also printed
against the gain-1 factors fitted to the robot's noise-free angle under the very commands it
logged (the plain-replay refinement from ``equivalent``, with an ideal sensor): the factors a
calibration could recover with a perfect encoder. Printed per run and summarised: the recovery
error of every fitted factor, the ratios the logs determine (acceleration per volt, friction
per inertia, flex per racket inertia), whether each 95 % interval holds the truth, the dead
time, the held-out NRMSE and the CPU time of the calibration (time.process_time).

    python scripts/bench_calibrate.py [--runs 20] [--seed N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np

from badminton_twin.control.calibrate import FREE_KEYS, Replayer, calibrate
from badminton_twin.control.calibrate_refine import Refinement
from badminton_twin.control.excite import design_frf, design_friction, design_steps, run_on_twin
from badminton_twin.control.friction import FrictionConfig
from badminton_twin.control.identify import ExcitationConfig
from badminton_twin.control.measurement_log import MeasurementLog
from badminton_twin.twin import EncoderConfig, ModelVariation, Twin

DRAWN = (*FREE_KEYS, "drive_gain_scale")


def as_log(cols: dict, meta: dict, exc) -> MeasurementLog:  # type: ignore[no-untyped-def]
    return MeasurementLog(
        cols["t_s"], cols["u_V"], cols["q_rad"], cols["qdot_rad_s"], cols["ref"], exc.sample_time_s,
        exc.experiment, exc.loop, meta, exc.experiment,
    )  # fmt: skip


def equivalent(truth: ModelVariation, nominal: Twin) -> dict[str, float]:
    """The factors with the gain held at 1 that give the same q(t) (module doc)."""
    g = truth.drive_gain_scale
    m = nominal.model
    rotor = float(m.dof_armature[m.joint("hit").dofadr[0]])
    hub = float(m.body_inertia[m.body("racket_hub").id][2])
    out = {k: getattr(truth, k) / g for k in FREE_KEYS}
    out["rotor_inertia_scale"] = (truth.rotor_inertia_scale * rotor + hub * (1.0 - g)) / (g * rotor)
    return out


def robot_logs(
    rng: np.random.Generator, nominal: Twin, truth: ModelVariation, delay: int
) -> tuple[list[MeasurementLog], list[MeasurementLog]]:
    """The three fitted logs and the held-out one, played on the robot ``truth``, and the same
    with the robot's true angle (an ideal sensor, the same commands)."""
    robot = Twin(variation=truth)
    enc = EncoderConfig(counts_per_rev=4096, velocity_noise_std_rad_s=0.02)
    designs = [
        design_frf(nominal, ExcitationConfig(period_s=5.0, periods=2), rng),
        design_friction(nominal, FrictionConfig()),
        design_steps(nominal, ExcitationConfig()),
        design_steps(nominal, ExcitationConfig(), peak_v=0.1),  # the held-out log
    ]
    logs, clean = [], []
    count = 2 * math.pi / 4096
    for exc in designs:  # the robot's angle relative to the encoder's counts is unknown
        exc = dataclasses.replace(exc, start_rad=exc.start_rad + float(rng.uniform(-0.5, 0.5)) * count)
        cols, meta, run = run_on_twin(exc, robot, enc, rng, delay)
        logs.append(as_log(cols, meta, exc))
        ideal = {**meta, "counts_per_rev": None, "velocity_noise_std_rad_s": 0.0}
        clean.append(as_log({**cols, "q_rad": run.q_true_rad, "qdot_rad_s": None}, ideal, exc))
    return logs, clean


def fitted_truth(clean: list[MeasurementLog], eq: dict[str, float], delay: int) -> dict[str, float]:
    """The gain-1 factors that replay the robot's true angle best (module doc)."""
    fixed = {k: 1.0 for k in ModelVariation.KEYS if k not in FREE_KEYS}
    scale = [1.0 / (float(np.ptp(lg.q_rad)) * math.sqrt(lg.q_rad.size)) for lg in clean]
    ref = Refinement(Replayer(), clean, FREE_KEYS, fixed, scale, float(delay))
    fit = ref.fit(np.log([eq[k] for k in FREE_KEYS]), 4)
    return {k: math.exp(float(x)) for k, x in zip(FREE_KEYS, fit.x, strict=False)}


def one_run(rng: np.random.Generator, nominal: Twin) -> dict[str, object]:
    truth = ModelVariation(**{k: float(rng.uniform(0.8, 1.2)) for k in DRAWN})
    delay = int(rng.integers(0, 3))
    logs, clean = robot_logs(rng, nominal, truth, delay)
    t0 = time.process_time()
    res = calibrate(logs[:3], holdout=logs[3:])
    cpu = time.process_time() - t0
    out = evaluate(truth, delay, res, nominal, cpu)
    fitted = fitted_truth(clean[:3], equivalent(truth, nominal), delay)
    params = res.parameters()
    out["fitted_truth"] = fitted
    out["covered_fitted"] = {k: params[k]["ci_low"] <= fitted[k] <= params[k]["ci_high"] for k in FREE_KEYS}
    out["z_fitted"] = z_scores(res, fitted)
    return out


def z_scores(res, truth: dict[str, float]) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Each fitted log-factor's error over its standard deviation."""
    sd = np.sqrt(np.diag(res.covariance))
    return {k: math.log(getattr(res.variation, k) / truth[k]) / sd[i] for i, k in enumerate(res.free_keys)}


def evaluate(truth: ModelVariation, delay: int, res, nominal: Twin, cpu: float) -> dict[str, object]:  # type: ignore[no-untyped-def]
    """The recovery errors, interval coverage, delay and held-out error of ``res``."""
    eq = equivalent(truth, nominal)
    params = res.parameters()
    errors = {k: params[k]["value"] / eq[k] - 1.0 for k in FREE_KEYS}
    covered = {k: params[k]["ci_low"] <= eq[k] <= params[k]["ci_high"] for k in FREE_KEYS}
    j_true = Twin(variation=truth).hit_inertia_kg_m2()
    j_fit = Twin(variation=res.variation).hit_inertia_kg_m2()
    f = res.variation
    ratios = {
        "accel_per_volt": (1.0 / j_fit) / (truth.drive_gain_scale / j_true) - 1.0,
        "coulomb_per_inertia": (f.coulomb_friction_scale / j_fit) / (truth.coulomb_friction_scale / j_true)
        - 1.0,
        "viscous_per_inertia": (f.viscous_friction_scale / j_fit) / (truth.viscous_friction_scale / j_true)
        - 1.0,
        "flex_stiffness_per_racket": (f.flex_stiffness_scale / f.racket_inertia_scale)
        / (truth.flex_stiffness_scale / truth.racket_inertia_scale)
        - 1.0,
        "flex_damping_per_racket": (f.flex_damping_scale / f.racket_inertia_scale)
        / (truth.flex_damping_scale / truth.racket_inertia_scale)
        - 1.0,
    }
    return {
        "truth": dataclasses.asdict(truth),
        "delay_steps": delay,
        "delay_ok": abs(res.drive_delay_s - delay * 1e-3) < 1e-9,
        "holdout": max(res.holdout_nrmse.values()),
        "errors": errors,
        "covered": covered,
        "z": z_scores(res, eq),
        "ratios": ratios,
        "cpu_s": cpu,
        "unidentifiable": res.unidentifiable,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=None, help="default: fresh (printed)")
    args = ap.parse_args()
    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % 2**32)
    print(
        f"seed {seed}  ({args.runs} variations; python scripts/bench_calibrate.py --seed {seed} repeats them)"
    )
    rng = np.random.default_rng(seed)
    nominal = Twin()
    runs = []
    for i in range(args.runs):
        r = one_run(rng, nominal)
        runs.append(r)
        errs = " ".join(f"{k.split('_')[0]}{100 * v:+.2f}%" for k, v in r["errors"].items())  # type: ignore[attr-defined]
        print(
            f"run {i:2d}: delay {'ok' if r['delay_ok'] else 'WRONG'}  holdout NRMSE {100 * r['holdout']:.3f} %  "
            f"cpu {r['cpu_s']:.1f} s  {errs}",
            flush=True,
        )
        print("RUN " + json.dumps(r, default=bool), flush=True)  # for aggregating several processes
    print("\nrecovery error |fitted / truth - 1| (truth: the variation over its gain), median and max:")
    for k in FREE_KEYS:
        e = np.abs([r["errors"][k] for r in runs])  # type: ignore[index]
        cov = np.mean([r["covered"][k] for r in runs])  # type: ignore[index]
        cov_fit = np.mean([r["covered_fitted"][k] for r in runs])  # type: ignore[index]
        print(
            f"  {k:24s} median {100 * np.median(e):.2f} %  max {100 * e.max():.2f} %  "
            f"95 % CI coverage {100 * cov:.0f} % (of the fitted truth {100 * cov_fit:.0f} %)"
        )
    print("ratios the logs determine, |error| median and max:")
    for k in runs[0]["ratios"]:  # type: ignore[attr-defined]
        e = np.abs([r["ratios"][k] for r in runs])  # type: ignore[index]
        print(f"  {k:26s} median {100 * np.median(e):.2f} %  max {100 * e.max():.2f} %")
    coverage = np.mean([c for r in runs for c in r["covered"].values()])  # type: ignore[attr-defined]
    fitted = np.mean([c for r in runs for c in r["covered_fitted"].values()])  # type: ignore[attr-defined]
    print(
        f"coverage of the 95 % intervals over all factors (target >= 90 %): {100 * fitted:.1f} % of the "
        f"gain-1 twin fitted to the true angle, {100 * coverage:.1f} % of the variation over its gain"
    )
    z = np.array([[r["z_fitted"][k] for k in FREE_KEYS] for r in runs])  # type: ignore[index]
    print(
        "  error / interval sd (of the fitted truth), rms per factor: "
        + " ".join(f"{v:.2f}" for v in np.sqrt(np.mean(z**2, axis=0)))
    )
    print(f"dead time exact: {sum(bool(r['delay_ok']) for r in runs)} / {len(runs)}")
    hold = [float(r["holdout"]) for r in runs]  # type: ignore[arg-type]
    print(
        f"held-out NRMSE: median {100 * np.median(hold):.3f} %, worst {100 * max(hold):.3f} % (target <= 2 %)"
    )
    cpu = [float(r["cpu_s"]) for r in runs]  # type: ignore[arg-type]
    print(
        f"calibrate CPU time on 3 logs (~10-14 s each): median {np.median(cpu):.1f} s, max {max(cpu):.1f} s (target <= 30 s)"
    )
    return 0 if math.isfinite(coverage) else 1


if __name__ == "__main__":
    sys.exit(main())
