"""Benchmark of interception from what the camera sees (issue 24; docs/vision.md).

Three figures, each on fresh seeds (printed; ``--seed`` repeats a run):

1. **Prediction** (>= 200 serves, the default camera, the MPC with ``sensing = "vision"``):
   the absolute error of the hit time and of the cork's hit point predicted 150 ms before the
   first contact (``serve --json``'s ``predicted_hit_time_error_s`` / ``_point_error_m``),
   their 95th percentiles (the point error is the 3-D distance to the cork centre at the
   contact: its vertical part is the time error times the fall speed, ~4.3 mm per ms; the
   error in the sweep's plane, x and y, is printed beside it, and the miss's std per axis:
   x along the racket is the camera's depth). Two release sets: "nominal" (validation's jitter: +-5 mm, tilt
   +-2 deg) and "spread" (the set of 2.). Target: 2 ms and 5 mm in 95 % of serves.
2. **Interception** (>= 300 serves): releases uniform in +-5 cm in both horizontal directions,
   an untold drop-height error uniform in +-5 cm, tilts uniform in +-30 deg. A serve
   intercepts at the sweet spot when the racket touches the shuttle with the contact within
   the study's tolerance (``max_contact_offset_m``, 5 cm) of the sweet spot; the Wilson 95 %
   interval of that rate, for the vision MPC and, on the same draws, the drop-sensor MPC.
   Also the study's whole success criterion (timing and hit velocity too). Target >= 95 %.
3. **Cost**: thread CPU time of the estimator and the re-targeting (``VisionMpc.observe``:
   the frames' filter updates, the crossing and its covariance, the new target, the rail's
   profile) per control period over every serve of 2., periods with a frame included:
   p50 / p99 / max, and p99 of the periods with a frame. Target p99 <= 0.2 ms.

    python scripts/bench_vision.py [--serves-prediction 200] [--serves 300] [--seed S]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from badminton_twin.control.mpc import mpc_controller
from badminton_twin.control.vision_mpc import vision_mpc_controller
from badminton_twin.study.criteria import Tolerances, serve_checks, wilson_interval
from badminton_twin.twin import ServeConfig, ServeRunner, ServeTask, Twin
from badminton_twin.twin.serve_vision import PREDICTION_LEAD_S, cork_position


def _spread(rng: np.random.Generator) -> dict[str, object]:
    return {
        "release_offset_m": (float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.05, 0.05)), 0.0),
        "drop_height_error_m": float(rng.uniform(-0.05, 0.05)),
        "release_tilt_deg": float(rng.uniform(-30.0, 30.0)),
    }


def _nominal(rng: np.random.Generator) -> dict[str, object]:
    return {
        "release_offset_m": tuple(float(v) for v in rng.uniform(-0.005, 0.005, 3)),
        "release_tilt_deg": float(rng.uniform(-2.0, 2.0)),
    }


def _prediction(twin: Twin, vision, n: int, seed: int) -> None:
    for label, draw in (("nominal", _nominal), ("spread", _spread)):
        rng = np.random.default_rng([seed, 1, len(label)])
        dt, dp, dh, missing = [], [], [], 0
        for _ in range(n):
            runner = ServeRunner(twin, ServeConfig(**draw(rng)))  # type: ignore[arg-type]
            res = runner.run(vision, rng)
            s = res.score
            if s.predicted_hit_time_error_s is None or s.predicted_hit_point_error_m is None:
                missing += 1
                continue
            dt.append(s.predicted_hit_time_error_s)
            dp.append(s.predicted_hit_point_error_m)
            dh.append(_miss(twin, vision, res))
        a, b, m = np.array(dt), np.array(dp), np.array(dh).reshape(-1, 3)
        h = np.hypot(m[:, 0], m[:, 1])
        print(
            f"prediction 150 ms ahead, {label} releases, {n} serves ({missing} without one): "
            f"|dt| p95 {1e3 * np.percentile(a, 95):.2f} ms (max {1e3 * a.max():.2f}), "
            f"|dp| p95 {1e3 * np.percentile(b, 95):.2f} mm (max {1e3 * b.max():.2f}); "
            f"within 2 ms: {np.mean(a <= 0.002):.3f}, within 5 mm: {np.mean(b <= 0.005):.3f}, "
            f"both: {np.mean((a <= 0.002) & (b <= 0.005)):.3f}; in the sweep's plane (x, y) "
            f"p95 {1e3 * np.percentile(h, 95):.2f} mm, within 5 mm: {np.mean(h <= 0.005):.3f}; "
            f"the miss's std along x (the racket, the camera's depth) {1e3 * m[:, 0].std():.2f} mm, "
            f"y {1e3 * m[:, 1].std():.2f} mm, z (the cork's height at the contact) {1e3 * m[:, 2].std():.2f} mm"
        )


def _miss(twin: Twin, vision, res) -> np.ndarray:
    """The cork's position at the first contact minus the predicted hit point (world x, y, z)."""
    tc = res.score.contact_time_s
    pred = vision.prediction_before(tc - PREDICTION_LEAD_S)
    t = res.trace.time_s
    i = int(np.searchsorted(t, tc))
    f = (tc - t[i - 1]) / (t[i] - t[i - 1])
    p0, p1 = cork_position(twin, res.trace.qpos[i - 1]), cork_position(twin, res.trace.qpos[i])
    actual = p0 + f * (p1 - p0)
    return np.asarray(actual - pred[1], dtype=float)


def _interception(twin: Twin, vision, blind, n: int, seed: int) -> None:
    tol = Tolerances()
    rng = np.random.default_rng([seed, 2])
    hits = {"vision": 0, "drop-sensor": 0}
    success = {"vision": 0, "drop-sensor": 0}
    vision.record_timings = True
    cpu: list[float] = []
    framed: list[bool] = []
    for _ in range(n):
        cfg = ServeConfig(**_spread(rng))  # type: ignore[arg-type]
        runner = ServeRunner(twin, cfg)
        noise = int(rng.integers(2**31))
        for label, ctrl in (("vision", vision), ("drop-sensor", blind)):
            score = runner.run(ctrl, np.random.default_rng(noise)).score
            d = score.to_dict()
            off = score.contact_offset_m
            hits[label] += bool(score.intercepted and off is not None and off <= tol.max_contact_offset_m)
            checks = serve_checks(d, tol)
            success[label] += all(ok for name, (ok, _m) in checks.items() if name != "drive_bound")
            if label == "vision":
                cpu.extend(vision.cpu_timings_s)
                framed.extend(vision.frame_periods)
    for label in ("vision", "drop-sensor"):
        lo, hi = wilson_interval(hits[label], n)
        slo, shi = wilson_interval(success[label], n)
        print(
            f"intercepted at the sweet spot, {label}: {hits[label]}/{n} = {hits[label] / n:.3f} "
            f"(Wilson 95 % [{lo:.3f}, {hi:.3f}]); the study's success: {success[label] / n:.3f} "
            f"[{slo:.3f}, {shi:.3f}]"
        )
    c = 1e3 * np.array(cpu)
    f = np.array(framed)
    print(
        f"estimator + re-targeting, thread CPU per control period over {c.size} periods "
        f"({int(f.sum())} with a frame): p50 {np.percentile(c, 50):.3f} ms, p99 {np.percentile(c, 99):.3f} ms, "
        f"max {c.max():.3f} ms; periods with a frame: p50 {np.percentile(c[f], 50):.3f} ms, "
        f"p99 {np.percentile(c[f], 99):.3f} ms"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--serves-prediction", type=int, default=200)
    ap.add_argument("--serves", type=int, default=300)
    ap.add_argument("--seed", type=int, default=None, help="default: a fresh one (printed)")
    args = ap.parse_args()
    seed = args.seed if args.seed is not None else int(time.time_ns() % 2**31)
    print(f"seed {seed} (python scripts/bench_vision.py --seed {seed} repeats this run)")
    twin = Twin()
    task = ServeTask()
    vision = vision_mpc_controller(twin, task)
    blind = mpc_controller(twin, task)
    _prediction(twin, vision, args.serves_prediction, seed)
    _interception(twin, vision, blind, args.serves, seed)


if __name__ == "__main__":
    main()
