"""Throughput of a study on this machine, measured side by side in one run.

Runs the same seeded random study (``studies/hardware_mismatch.toml``, every mismatch
drawn at once, so every serve has its own twin parameters) with:

* ``serial``: in this process, no pool (the single-core reference);
* ``local x1`` and ``local x2``: the process pool with 1 and 2 workers (the scaling
  1 -> 2 workers, pool overhead included in both);
* ``dask x2``: a dask LocalCluster of 2 single-threaded worker processes (if installed).

Each configuration runs the full checkpointed study into a fresh directory (parts,
manifest, combined CSV; no figures), and is timed from the first serve to the last
part written, and its CPU time (this process and its reaped children) is reported as
serves per CPU-second, which separates the pool's own overhead from contention with
other processes on the machine. Also checks that all configurations give identical rows.

The study serve's cost against a benchmark serve (issue 26's target: at most 1.25 x), warm and
interleaved: in this process, after 20 serves of each, a benchmark serve and the next study
serve (``badminton_twin.study.worker.run_serve``: the scenario's twin, its fall, its row) take
turns, each timed alone in CPU time (``time.process_time``); medians and means over
``--serves`` pairs, their ratio and the study serve's extra CPU-ms. The same work, measured the
same way: no start-up, imports, process, checkpoint files or first serve in either.

Beside them, in CPU time and interleaved with the study configurations: a *benchmark serve*
(the study's first controller, bang-bang by default, on the nominal twin, the fall cached as
in ``scripts/bench_twin.py``), a study serve's cost against it (issue 26's target: at most
1.25 x), and two raw-physics limits of a study serve: its MuJoCo steps with its own fall (the
motion, the contact substeps and the fall to the release at the raw ``mj_step`` rate of the same
run; the fall on to the start, the shuttle alone, at the raw rate of its own model: a study
whose every serve draws its own tilt), and without it (the fall kept, ``ShuttleAlone``: an
upright release, as here, rolls the shuttle's fall once and holds the shuttle once per start).

    python scripts/bench_study.py [--serves 2000] [--study studies/hardware_mismatch.toml] [--seed N]
    python scripts/bench_study.py --interleaved-only --serves 600 --seed 2026   # the ratio alone
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from badminton_twin.study import load_study, read_rows, run_study

ROOT = Path(__file__).resolve().parents[1]


def _cpu_s() -> float:
    """CPU time (user + sys) of this process and its finished children (pool workers)."""
    import resource

    a = resource.getrusage(resource.RUSAGE_SELF)
    b = resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _bench_serves(n: int) -> tuple[float, int, int, float, int, float]:
    """(CPU s per benchmark serve, its simulated steps from the start, its fall's steps to
    the start, raw mj_step steps per CPU-s, the fall's steps before the release, raw steps
    per CPU-s of the shuttle alone) on the nominal twin (bang-bang, cached fall). A study
    serve's fall is the whole twin to the release, then the shuttle alone
    (``ServeRunner.fall_alone``)."""

    import mujoco

    from badminton_twin.twin import ServeRunner, Twin, nominal_bang_bang

    tw = Twin()
    runner = ServeRunner(tw)
    ctrl = nominal_bang_bang(tw, runner.config.task)
    res = runner.run(ctrl)  # the fall, cached from here on
    start = round(res.score.start_time_s / tw.timestep_s)
    steps = res.trace.time_s.size - 1 - start + tw.contacts.substeps_taken
    c0 = time.process_time()
    for _ in range(n):
        runner.run(ctrl)
    per_serve = (time.process_time() - c0) / n
    tw.reset()
    tw.lock_axes(True)
    c0 = time.process_time()
    for _ in range(200):
        mujoco.mj_step(tw.model, tw.data, nstep=10)
    raw = 2000 / (time.process_time() - c0)
    from badminton_twin.twin.flight import FreeFlight

    alone = FreeFlight(tw.model, tw.stepper.aero.config, tw.timestep_s)
    alone.data.qpos[2], alone.data.qpos[3] = 1e6, 1.0  # far up: a fall that never ends here
    c0 = time.process_time()
    for _ in range(200):
        mujoco.mj_step(alone.model, alone.data, nstep=10)
    raw_alone = 2000 / (time.process_time() - c0)
    release = round(runner.config.release_time_s / tw.timestep_s)
    return per_serve, steps, start, raw, release, raw_alone


def interleaved(spec: Any, n: int, warm: int = 20) -> dict[str, float]:
    """Per-serve CPU of a benchmark serve and a study serve, taking turns (module docstring)."""
    import statistics

    from badminton_twin.study.run import calibration_factors
    from badminton_twin.study.scenarios import make_jobs
    from badminton_twin.study.worker import RunContext, WorkerState, run_serve
    from badminton_twin.twin import ServeRunner, Twin, nominal_bang_bang

    ctx = RunContext(spec.controllers, spec.task, spec.tolerances, spec.scene, (), calibration_factors(spec))
    state = WorkerState(ctx)
    jobs = make_jobs(spec)
    tw = Twin()
    runner = ServeRunner(tw)
    ctrl = nominal_bang_bang(tw, runner.config.task)
    for job in jobs[:warm]:
        runner.run(ctrl)
        run_serve(state, job)
    clock = time.process_time
    bench, study = [], []
    for k in range(n):
        c0 = clock()
        runner.run(ctrl)
        c1 = clock()
        run_serve(state, jobs[(warm + k) % len(jobs)])
        c2 = clock()
        bench.append(c1 - c0)
        study.append(c2 - c1)
    b_med, s_med = statistics.median(bench), statistics.median(study)
    b_mean, s_mean = statistics.fmean(bench), statistics.fmean(study)
    return {
        "pairs": n,
        "benchmark_serve_cpu_ms_median": round(1e3 * b_med, 3),
        "study_serve_cpu_ms_median": round(1e3 * s_med, 3),
        "ratio_of_medians": round(s_med / b_med, 3),
        "extra_cpu_ms_median": round(1e3 * (s_med - b_med), 3),
        "benchmark_serve_cpu_ms_mean": round(1e3 * b_mean, 3),
        "study_serve_cpu_ms_mean": round(1e3 * s_mean, 3),
        "ratio_of_means": round(s_mean / b_mean, 3),
        "extra_cpu_ms_mean": round(1e3 * (s_mean - b_mean), 3),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=ROOT / "studies" / "hardware_mismatch.toml")
    ap.add_argument("--serves", type=int, default=2000, help="scenarios to run (default 2000)")
    ap.add_argument(
        "--seed", type=int, default=None, help="the study's seed (default: drawn from the clock, printed)"
    )
    ap.add_argument(
        "--interleaved-only",
        action="store_true",
        help="only the warm, interleaved study/benchmark serves (runs on an older install too)",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    spec = load_study(args.study)
    spec = replace(spec, serves=args.serves) if spec.sampling == "random" else spec
    seed = args.seed if args.seed is not None else time.time_ns() % 2**31  # fresh scenarios each run
    spec = replace(spec, seed=seed)
    configs = [
        ("serial", "local", 1, "serial"),
        ("local x1", "local", 1, "pool"),
        ("local x2", "local", 2, "pool"),
    ]
    try:
        import distributed  # noqa: F401

        configs.append(("dask x2", "dask", 2, "pool"))
    except ImportError:
        pass
    results = {}
    reference = None
    load_before = os.getloadavg()
    pairs = interleaved(spec, min(args.serves, 1000))
    if args.interleaved_only:
        load = (round(load_before[0], 2), round(os.getloadavg()[0], 2))
        print(json.dumps({"study": spec.name, "seed": spec.seed, "load_before_after": load, **pairs}))
        return 0
    bench: list[tuple[float, int, int, float, int, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, backend, workers, mode in configs:
            bench.append(_bench_serves(100))  # interleaved: before each configuration
            out = Path(tmp) / label.replace(" ", "_")
            cpu0 = _cpu_s()
            res = run_study(
                spec,
                out,
                workers=workers,
                backend=backend,
                progress=False,
                figures=False,
                in_process=(mode == "serial"),
            )
            cpu = _cpu_s() - cpu0
            rows = read_rows(res.rows_path)
            if reference is None:
                reference = rows
            results[label] = {
                "serves": res.n_run,
                "elapsed_s": round(res.elapsed_s, 3),
                "serves_per_s": round(res.serves_per_s, 1),
                "cpu_s": round(cpu, 2),
                "serves_per_cpu_s": round(res.n_run / cpu, 1) if cpu > 0 else None,
                "rows_identical_to_serial": rows == reference,
            }
    bench_cpu = sorted(b[0] for b in bench)[len(bench) // 2]
    steps, fall_steps, raw = bench[0][1], bench[0][2], sorted(b[3] for b in bench)[len(bench) // 2]
    release, raw_alone = bench[0][4], sorted(b[5] for b in bench)[len(bench) // 2]
    study_limit_s = (steps + release) / raw + (fall_steps - release) / raw_alone
    serial_cpu = results["serial"]["cpu_s"] / results["serial"]["serves"]
    s1 = results["local x1"]["serves_per_s"]
    s2 = results["local x2"]["serves_per_s"]
    summary = {
        "study": spec.name,
        "seed": spec.seed,
        "serves": spec.n_serves,
        "cpus": os.cpu_count(),
        "results": results,
        "scaling_1_to_2_workers": round(s2 / s1, 3),
        "parallel_efficiency_2_workers": round(s2 / s1 / 2, 3),
        "load_average_1min_before_after": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "benchmark_serve_cpu_ms": round(1e3 * bench_cpu, 3),
        "study_serve_cpu_ms": round(1e3 * serial_cpu, 3),
        "study_over_benchmark_serve": round(serial_cpu / bench_cpu, 3),
        "raw_mj_steps_per_cpu_s": round(raw),
        "benchmark_serve_raw_physics_limit_per_cpu_s": round(raw / steps, 1),
        "study_serve_raw_physics_limit_per_cpu_s": round(1.0 / study_limit_s, 1),
        "study_serve_raw_physics_limit_fall_kept_per_cpu_s": round(raw / steps, 1),
        "raw_shuttle_alone_steps_per_cpu_s": round(raw_alone),
        "interleaved": pairs,
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"study {spec.name!r}: {spec.n_serves} serves, {os.cpu_count()} CPUs, seed {spec.seed} (--seed repeats it)"
    )
    la = summary["load_average_1min_before_after"]
    print(f"1-min load average before / after: {la[0]} / {la[1]} (other processes share the CPUs)")
    print(f"{'configuration':<12} {'serves/s':>10} {'elapsed [s]':>12} {'serves/CPU-s':>13}  rows identical")
    for label, r in results.items():
        per_cpu = "-" if r["serves_per_cpu_s"] is None else f"{r['serves_per_cpu_s']:.1f}"
        print(
            f"{label:<12} {r['serves_per_s']:>10.1f} {r['elapsed_s']:>12.2f} {per_cpu:>13}  "
            f"{r['rows_identical_to_serial']}"
        )
    print(
        f"warm, interleaved ({pairs['pairs']} pairs): benchmark serve {pairs['benchmark_serve_cpu_ms_median']:.2f}"
        f" CPU-ms, study serve {pairs['study_serve_cpu_ms_median']:.2f} CPU-ms (medians) = "
        f"x{pairs['ratio_of_medians']:.3f} (target <= 1.25), extra {pairs['extra_cpu_ms_median']:.2f} CPU-ms; "
        f"means {pairs['benchmark_serve_cpu_ms_mean']:.2f} / {pairs['study_serve_cpu_ms_mean']:.2f} = "
        f"x{pairs['ratio_of_means']:.3f}, extra {pairs['extra_cpu_ms_mean']:.2f}"
    )
    print(
        f"whole study (serial, start-up and files included): benchmark serve {summary['benchmark_serve_cpu_ms']:.2f} CPU-ms (cached fall; raw-physics limit "
        f"{summary['benchmark_serve_raw_physics_limit_per_cpu_s']:.0f}/CPU-s), study serve (serial) "
        f"{summary['study_serve_cpu_ms']:.2f} CPU-ms = x{summary['study_over_benchmark_serve']:.2f} of it "
        f"(raw-physics limit with a fall of its own {summary['study_serve_raw_physics_limit_per_cpu_s']:.0f}/CPU-s, "
        f"with the fall kept {summary['study_serve_raw_physics_limit_fall_kept_per_cpu_s']:.0f}/CPU-s)"
    )
    print(
        f"scaling 1 -> 2 workers (process pool): x{summary['scaling_1_to_2_workers']:.2f} "
        f"(parallel efficiency {summary['parallel_efficiency_2_workers']:.0%})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
