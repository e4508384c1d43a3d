"""A digest of many serves, to show that two installs serve alike to the last bit.

Serves drawn with one seed from the study's parameter space (as ``tests/test_step_drift.py``
draws them: every variation scale, the shuttle's tilt, the court placement, the drop height,
the hit velocity, half with a delayed drive and a noisy encoder; bang-bang and feedback
controllers), each served twice (the second from the cached fall), and written as JSON: every
score (``ServeScore.to_dict``), a SHA-256 of every trace array and of the flight to the
floor, and the generator's state after the serve. Run it with each install's interpreter and
compare the files (``cmp``):

    python scripts/serve_digest.py runs/digest-new.json [--step c|python] [--scenarios 40]
    ../old/.venv/bin/python scripts/serve_digest.py runs/digest-old.json
    cmp runs/digest-old.json runs/digest-new.json
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
from pathlib import Path

import numpy as np

from badminton_twin.study.parameters import PARAMETERS, nominal_parameters
from badminton_twin.study.worker import serve_config
from badminton_twin.twin import (
    ModelVariation,
    ServeRunner,
    ServeTask,
    StateFeedback,
    Twin,
    VariationApplier,
    nominal_bang_bang,
)
from badminton_twin.twin.model import load_model

SEED = 20260421


def _draw(rng: np.random.Generator) -> tuple[dict, str]:
    p = dict(nominal_parameters())
    for k in (k for k in PARAMETERS if k.endswith("_scale")):
        p[k] = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    p["release_tilt_deg"] = float(rng.uniform(-40.0, 40.0))
    p["drop_height_m"] = float(rng.uniform(0.7, 1.6))
    p["target_hit_velocity_rad_s"] = float(rng.uniform(1.5, 8.0))
    p["robot_x_m"], p["robot_y_m"] = float(rng.uniform(-2.5, 2.5)), float(rng.uniform(-6.0, -1.0))
    p["robot_yaw_deg"] = float(rng.uniform(-60.0, 60.0))
    for axis in "xyz":
        p[f"release_offset_{axis}_m"] = float(rng.uniform(-0.01, 0.01))
    p["start_delay_s"] = float(rng.uniform(-0.01, 0.01))
    if rng.random() < 0.5:  # delayed drive, noisy encoder
        p["drive_delay_s"] = float(rng.integers(1, 6)) * 0.001
        p["angle_noise_std_rad"] = float(rng.uniform(0.0, 2e-3))
        p["velocity_noise_std_rad_s"] = float(rng.uniform(0.0, 0.05))
        p["encoder_counts_per_rev"] = int(rng.choice([0, 4096, 65536]))
    for key, value in p.items():
        if value is not None:
            PARAMETERS[key].check(key, value)
    return p, str(rng.choice(["bang-bang", "bang-bang", "feedback"]))


def _digest(result, rng: np.random.Generator) -> dict:
    tr, h = result.trace, hashlib.sha256()
    arrays = [tr.time_s, tr.qpos, tr.q, tr.qdot, tr.flex, tr.u_cmd, tr.u_applied, tr.phase]
    arrays += [tr.reward_time_s, tr.reward]
    if tr.flight is not None:
        arrays += [tr.flight.time_s, tr.flight.position_m, tr.flight.axis]
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return {"score": result.score.to_dict(), "trace": h.hexdigest(), "rng": str(rng.bit_generator.state)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--step", choices=("c", "python"), default=None, help="the twin's step backend")
    ap.add_argument("--scenarios", type=int, default=40)
    args = ap.parse_args()
    base = load_model()
    nominal, tw = Twin(copy.deepcopy(base), step=args.step), Twin(copy.deepcopy(base), step=args.step)
    applier = VariationApplier(tw.model)
    draw = np.random.default_rng(SEED)
    out = []
    for _ in range(args.scenarios):
        params, kind = _draw(draw)
        applier.apply(ModelVariation.from_mapping(params))
        config = serve_config(ServeTask(), params)
        runner = ServeRunner(tw, config)
        for _ in range(2):  # the second from the cached fall
            profile = nominal_bang_bang(nominal, config.task)
            controller = profile
            if kind == "feedback":  # the same voltages through the Python motion loop
                it = iter(profile.voltages_v.tolist())
                controller = StateFeedback(
                    lambda q, qd, it=it: next(it, 0.0), profile.control_dt_s, profile.motion_time_s
                )
            rng = np.random.default_rng(7)
            out.append(_digest(runner.run(controller, rng), rng))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, sort_keys=True), encoding="utf-8")
    print(f"{len(out)} serves ({tw.stepper.backend} step) -> {args.out}")


if __name__ == "__main__":
    main()
