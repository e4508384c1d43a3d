"""The whole loop of issue 22 through the CLI: excite -> run on a varied twin -> calibrate ->
plan --calibration -> serve --controller plan --variation <the same>, against the nominal plan.

"The robot" is the twin under a variation (every factor within +-20 %, a 2 ms dead time) that
calibrate is not told; its logs carry a 4096-count encoder and 0.02 rad/s velocity noise.
Printed: the hit velocity error and the hit time error of the calibrated plan and of the
nominal plan, both served on the robot (targets: 0.05 rad/s and 1 ms), and the calibrated
plan's own error on the calibrated twin (what is left without any mismatch: the plan's).

``--robots N`` draws N fresh robots instead (every factor but the common bearing one uniform
in +-20 %, a dead time from {0, 1, 2} ms; the seed from the clock, printed; ``--seed S``
repeats them) and counts those on which the calibrated plan lands.

    python scripts/calibrated_loop.py [--folder DIR] [--robots N] [--seed S]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROBOT = {
    "racket_inertia_scale": 1.12,
    "rotor_inertia_scale": 0.9,
    "drive_gain_scale": 1.08,
    "coulomb_friction_scale": 1.15,
    "viscous_friction_scale": 0.85,
    "flex_stiffness_scale": 0.9,
    "flex_damping_scale": 1.1,
    "drive_delay_s": 0.002,
}
SENSING = ["--counts-per-rev", "4096", "--velocity-noise", "0.02"]


def badminton(*args: str) -> str:
    out = subprocess.run([sys.executable, "-m", "badminton_twin.cli", *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"badminton {' '.join(args)}: {out.stderr.strip()}")
    return out.stdout


def run_loop(robot: dict[str, float], folder: Path) -> dict[str, tuple[float, float]]:
    """The loop on ``robot`` (ModelVariation keys and drive_delay_s): the hit velocity and
    hit time errors of each plan served, by name."""
    folder.mkdir(parents=True, exist_ok=True)
    var = [a for k, v in robot.items() for a in ("--variation", f"{k}={v:.6g}")]
    for i, (exp, extra) in enumerate(
        (("frf", ["--period", "5", "--periods", "2"]), ("friction", []), ("steps", []))
    ):
        log = folder / f"{exp}.csv"
        badminton(
            "excite", "--experiment", exp, *extra, "--run-on-twin", "--log", str(log), *var, *SENSING,
            "--noise-seed", str(i),
        )  # fmt: skip
    hold = folder / "holdout.csv"
    badminton(
        "excite", "--experiment", "steps", "--amplitude", "0.1", "--run-on-twin", "--log", str(hold), *var,
        *SENSING, "--noise-seed", "9",
    )  # fmt: skip
    cal = folder / "calibration.json"
    t0 = time.perf_counter()
    logs = (str(folder / f"{e}.csv") for e in ("frf", "friction", "steps"))
    doc = json.loads(badminton("calibrate", *logs, "--holdout", str(hold), "--out", str(cal), "--json"))
    print(
        f"  calibrate: {time.perf_counter() - t0:.0f} s wall; holdout NRMSE {100 * doc['holdout_nrmse']:.3f} %; "
        f"dead time {1e3 * doc['parameters']['drive_delay_s']['value']:.0f} ms; unidentifiable {doc['unidentifiable']}"
    )
    plans = {"calibrated": folder / "plan_cal.json", "nominal": folder / "plan_nom.json"}
    badminton("plan", "--calibration", str(cal), "--out", str(plans["calibrated"]), "--json")
    badminton("plan", "--out", str(plans["nominal"]), "--json")
    served = {
        "calibrated": ["--plan", str(plans["calibrated"]), *var, "--calibration", str(cal)],
        "nominal": ["--plan", str(plans["nominal"]), *var],
        "its own twin": ["--plan", str(plans["calibrated"]), "--calibration", str(cal)],
    }
    out = {}
    for name, extra in served.items():
        score = json.loads(badminton("serve", "--controller", "plan", *extra, "--json"))
        ev, et = score["hit_velocity_error_rad_s"], score["hit_time_error_s"]
        out[name] = (ev, et)
        where = "the calibrated twin" if name == "its own twin" else "the robot"
        print(f"  {name:12s} plan on {where:19s} {ev:+9.4f} rad/s {1e3 * et:+8.3f} ms")
    return out


def lands(errors: tuple[float, float]) -> bool:
    return abs(errors[0]) <= 0.05 and abs(errors[1]) <= 0.001


def draw_robot(rng: np.random.Generator) -> dict[str, float]:
    keys = [k for k in ROBOT if k != "drive_delay_s"]
    robot = {k: float(rng.uniform(0.8, 1.2)) for k in keys}
    robot["drive_delay_s"] = 1e-3 * int(rng.integers(0, 3))
    return robot


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, default=None)
    ap.add_argument(
        "--robots", type=int, default=0, help="draw this many fresh robots (default: the fixed one)"
    )
    ap.add_argument(
        "--seed", type=int, default=None, help="of the drawn robots (default: from the clock, printed)"
    )
    args = ap.parse_args()
    folder = args.folder or Path(tempfile.mkdtemp(prefix="calibrated_loop_"))
    if args.robots <= 0:
        print(f"the robot: {ROBOT}")
        res = run_loop(ROBOT, folder)
        ok, outside = lands(res["calibrated"]), not lands(res["nominal"])
        print(
            f"calibrated plan within 0.05 rad/s and 1 ms: {ok}; nominal plan outside: {outside}  (files in {folder})"
        )
        return 0 if ok and outside else 1
    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % 2**32)
    print(
        f"seed {seed}: {args.robots} robots (python scripts/calibrated_loop.py --robots {args.robots} --seed {seed})"
    )
    rng = np.random.default_rng(seed)
    results = []
    for i in range(args.robots):
        robot = draw_robot(rng)
        print(f"robot {i}: " + ", ".join(f"{k}={v:.4g}" for k, v in robot.items()), flush=True)
        results.append(run_loop(robot, folder / f"robot{i}"))
    n_ok = sum(lands(r["calibrated"]) for r in results)
    n_out = sum(not lands(r["nominal"]) for r in results)
    n_own = sum(lands(r["its own twin"]) for r in results)
    worst = max(abs(r["calibrated"][0]) for r in results), max(abs(r["calibrated"][1]) for r in results)
    print(
        f"calibrated plan within 0.05 rad/s and 1 ms on the robot: {n_ok}/{len(results)} (worst {worst[0]:.4f} rad/s, "
        f"{1e3 * worst[1]:.3f} ms); on its own calibrated twin: {n_own}/{len(results)}; nominal plan outside: "
        f"{n_out}/{len(results)}  (files in {folder})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
