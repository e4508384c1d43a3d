"""Benchmark of the MPC serve: compute per control period over whole serves, beside plain cvxpy.

The MPC (``badminton serve --controller mpc``, default options) is built on the nominal
twin and serves on twins that differ from it: nominal, drive gain x0.9 (infeasible: the
MPC runs its soft fallback for most of the serve) and x1.1, racket and rotor inertia
x0.9 / x1.1, and an encoder with 4096 counts/rev and angle / velocity noise. Every call
of ``voltage(k, q, qdot)`` (Kalman predict and update, the re-solve, the output) is timed
(wall clock and thread CPU time), the last milliseconds and the infeasible stretches
included. In the same run, for the nominal and the x0.9 serves, the same remaining
problem (same estimate, same samples to go) is solved at every period by the plain cvxpy
problem with the states as variables (``reference_step``, Clarabel; not applied).

Each serve runs once per MPC solver (``--solvers``, default ``c,python``: the compiled
solve and its numpy reference, :mod:`badminton_twin.control.mpc_solver`), interleaved serve
by serve, so their ratio comes from one run.

Targets: 99th percentile <= 0.5 ms per control period (issue 11); p99 <= 0.35 ms and max
<= 0.7 ms in thread CPU time under the load of a second process (issue 26). The machine has
2 shared cores: wall-clock percentiles include preemption by other processes; the thread
CPU time does not.

    python scripts/bench_mpc.py [--repeats N] [--solvers c,python] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from badminton_twin.control.mpc import MpcController, reference_step
from badminton_twin.control.mpc_solver import SOLVERS, native_rows
from badminton_twin.controllers import build_controller
from badminton_twin.twin import EncoderConfig, ModelVariation, ServeConfig, ServeRunner, Twin

SCENARIOS = {
    "nominal": (ModelVariation(), EncoderConfig()),
    "drive_gain_0.9": (ModelVariation(drive_gain_scale=0.9), EncoderConfig()),
    "drive_gain_1.1": (ModelVariation(drive_gain_scale=1.1), EncoderConfig()),
    "racket_inertia_0.9": (ModelVariation(racket_inertia_scale=0.9), EncoderConfig()),
    "racket_inertia_1.1": (ModelVariation(racket_inertia_scale=1.1), EncoderConfig()),
    "rotor_inertia_0.9": (ModelVariation(rotor_inertia_scale=0.9), EncoderConfig()),
    "rotor_inertia_1.1": (ModelVariation(rotor_inertia_scale=1.1), EncoderConfig()),
    "encoder_noise": (
        ModelVariation(),
        EncoderConfig(counts_per_rev=4096, angle_noise_std_rad=5e-4, velocity_noise_std_rad_s=0.05),
    ),
}
WITH_CVXPY = ("nominal", "drive_gain_0.9")


class _Timed:
    """The MPC, timed per call; optionally the cvxpy re-solve of the same problem beside it."""

    def __init__(self, mpc, cvxpy: bool) -> None:
        self.mpc, self.cvxpy = mpc, cvxpy
        self.name, self.motion_time_s, self.control_dt_s = mpc.name, mpc.motion_time_s, mpc.control_dt_s
        self.rows: list[tuple[float, float, bool, float]] = []  # wall, cpu, soft, cvxpy wall

    def reset(self) -> None:
        self.mpc.reset()

    def voltage(self, k: int, q: float, qdot: float) -> float:
        m = self.mpc
        soft0 = m.stats["soft_solves"]
        t0, c0 = time.perf_counter(), time.thread_time()
        u = m.voltage(k, q, qdot)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        ref = float("nan")
        if self.cvxpy:
            n = m.n_steps - k if k < m.n_steps else m.overrun_steps
            t0 = time.perf_counter()
            reference_step(m, m.filter.x.copy(), n)
            ref = time.perf_counter() - t0
        self.rows.append((wall, cpu, m.stats["soft_solves"] > soft0, ref))
        return u


def _raw_steps_per_cpu_s(twin: Twin) -> float:
    """Raw ``mj_step`` (nstep=10) on ``twin`` at rest, shuttle held: steps per CPU-s."""
    import mujoco

    twin.reset()
    twin.lock_axes(True)
    c0 = time.process_time()
    for _ in range(300):
        mujoco.mj_step(twin.model, twin.data, nstep=10)
    return 3000 / (time.process_time() - c0)


def _stats_ms(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x) * 1e3
    if x.size == 0:
        return {"n": 0}
    return {
        "n": int(x.size),
        "median_ms": float(np.median(x)),
        "p99_ms": float(np.percentile(x, 99)),
        "max_ms": float(np.max(x)),
    }


def _serve_steps(res, tw: Twin) -> int:
    """The serve's simulated steps from its start, and its contact substeps."""
    return (
        res.trace.time_s.size - 1 - round(res.score.start_time_s / tw.timestep_s) + tw.contacts.substeps_taken
    )


def _summary(rows: list[tuple[float, float, bool, float]]) -> dict:
    arr = np.array([r[:3] for r in rows], dtype=float)
    soft = arr[:, 2] > 0
    return {
        "all_wall": _stats_ms(arr[:, 0]),
        "all_cpu": _stats_ms(arr[:, 1]),
        "soft_wall": _stats_ms(arr[soft, 0]),
        "soft_cpu": _stats_ms(arr[soft, 1]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="serves per scenario (default 5)")
    ap.add_argument(
        "--solvers",
        default=",".join(s for s in SOLVERS if s == "python" or native_rows() > 0),
        help="the MPC's solvers to time, interleaved (default: c,python where C is installed)",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    if not solvers or any(s not in SOLVERS for s in solvers):
        raise SystemExit(f"bench_mpc: --solvers: a comma list of {', '.join(SOLVERS)}")
    nominal = Twin()
    task = ServeRunner(nominal).config.task
    base = build_controller("mpc", nominal, task)
    mpcs = {
        s: MpcController(
            base.model, base.spec, base.n_steps, base.config, plan_steps=base.plan_steps, solver=s
        )
        for s in solvers
    }
    runners = {
        name: ServeRunner(Twin(variation=v), ServeConfig(encoder=e)) for name, (v, e) in SCENARIOS.items()
    }
    timers = {(s, name): _Timed(mpcs[s], False) for s in solvers for name in SCENARIOS}
    serve_cpu: dict[tuple[str, str], list[float]] = {key: [] for key in timers}
    serve_steps: dict[str, int] = {}
    for rep in range(args.repeats):  # interleaved: a burst of load hits every scenario and solver alike
        for name, runner in runners.items():
            for s in solvers:
                c0 = time.process_time()
                res = runner.run(timers[s, name], np.random.default_rng(rep))
                serve_cpu[s, name].append(time.process_time() - c0)
                serve_steps[name] = _serve_steps(res, runner.twin)
    raw = _raw_steps_per_cpu_s(nominal)
    out: dict = {
        "mpc": {
            "margin": base.config.margin,
            "replan_period_s": base.config.replan_period_s,
            "n_steps": base.n_steps,
        },
        "solvers": {},
        "raw_mj_steps_per_cpu_s": raw,
    }
    for s in solvers:
        per: dict[str, dict] = {}
        rows: list[tuple[float, float, bool, float]] = []
        for name, runner in runners.items():
            timed = timers[s, name]
            if name in WITH_CVXPY and s == solvers[0]:
                beside = _Timed(mpcs[s], True)
                runner.run(beside, np.random.default_rng(0))
                per.setdefault("cvxpy", {})[name] = _stats_ms([r[3] for r in beside.rows])
            arr = np.array([r[:3] for r in timed.rows], dtype=float)
            per[name] = {
                "wall": _stats_ms(arr[:, 0]),
                "cpu": _stats_ms(arr[:, 1]),
                "soft_share": float(arr[:, 2].mean()),
                # the serve's CPU (first serve: its fall; later ones cached) and its raw-physics limit
                "serve_cpu_ms_median": 1e3 * float(np.median(serve_cpu[s, name][1:] or serve_cpu[s, name])),
                "raw_physics_limit_ms": 1e3 * serve_steps[name] / raw,
            }
            rows += timed.rows
        out["solvers"][s] = {**_summary(rows), "scenarios": per}
    if args.json:
        print(json.dumps(out, indent=1))
        return
    _print(out, solvers, args.repeats, raw)


def _print(out: dict, solvers: list[str], repeats: int, raw: float) -> None:
    m = out["mpc"]
    print(
        f"MPC: margin {m['margin']}, replan every {m['replan_period_s'] * 1e3:g} ms, "
        f"N = {m['n_steps']}; {repeats} serves per scenario and solver ({', '.join(solvers)}, interleaved)"
    )
    print(f"{'per control period':48s} {'calls':>7s} {'median ms':>10s} {'p99 ms':>8s} {'max ms':>8s}")

    def line(label: str, st: dict) -> None:
        if st.get("n", 0):
            print(f"{label:48s} {st['n']:7d} {st['median_ms']:10.3f} {st['p99_ms']:8.3f} {st['max_ms']:8.3f}")

    for s in solvers:
        o = out["solvers"][s]
        line(f"[{s}] MPC, all serves, wall", o["all_wall"])
        line(f"[{s}] MPC, all serves, thread CPU", o["all_cpu"])
        line(f"[{s}] MPC, soft (infeasible) solves, wall", o["soft_wall"])
        line(f"[{s}] MPC, soft (infeasible) solves, thread CPU", o["soft_cpu"])
    per0 = out["solvers"][solvers[0]]["scenarios"]
    for name in WITH_CVXPY:
        line(f"[{solvers[0]}] MPC, {name}, wall", per0[name]["wall"])
        line(f"plain cvxpy re-solve, {name}, wall", per0["cvxpy"][name])
    print(
        "\nper scenario (wall p99 ms / CPU p99 ms / share of soft solves / serve CPU ms, median of "
        f"the interleaved serves / its raw-physics limit ms at {raw:.0f} mj_steps per CPU-s):"
    )
    for name in SCENARIOS:
        for s in solvers:
            st = out["solvers"][s]["scenarios"][name]
            print(
                f"  {name:22s} [{s:6s}] {st['wall']['p99_ms']:7.3f} {st['cpu']['p99_ms']:7.3f} "
                f"{st['soft_share']:6.2f} {st['serve_cpu_ms_median']:8.2f} {st['raw_physics_limit_ms']:7.2f}"
            )


if __name__ == "__main__":
    main()
