"""Benchmark of the time-optimal planner: the default plan beside the plain cvxpy rebuild, in one run.

For Ts = 10 ms and 1 ms on the twin's identified model (default experiment with the
friction block, seed 0), the default problem (Coulomb offset, racket head at rest: 4
terminal rows) and the paper's problem (3) (the fit as fitted, q and qdot only):

* one feasibility decision at N = N* (feasible) and N* - 1 (infeasible):
  - plain: build the readable cvxpy problem with the states (reference_problem) and solve
    it with HiGHS; split into cvxpy compilation and solver time;
  - dpp: the states eliminated, compiled once with DPP parameters, re-solved with HiGHS;
  - fast: the exact duals (the 2-row weighted median; the m-row Newton dual);
* the whole plan (search + the smoothing solve at N* + checks) with each method, and the
  default plan's breakdown: setup, the (q, qdot) bisection, the head search, the final
  solve, the checks; and the default with the cvxpy smoothing solve (the checked reference).

Targets (issue 10): the whole default plan at Ts = 1 ms in <= 2 ms, >= 10x faster than plain.

    python scripts/bench_planner.py [--reps N] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import cvxpy as cp
import numpy as np

from badminton_twin.control import (
    IdentifyConfig,
    PlanSpec,
    discretize_zoh,
    identify_twin,
    initial_state,
    plan_time_optimal,
)
from badminton_twin.control.planner import TerminalMap, plan_paper
from badminton_twin.control.planner_fast import energy_box_solve, terminal_conditions
from badminton_twin.control.planner_reference import (
    DppFeasibility,
    eliminated_problem,
    reference_problem,
    silence_highs_banner,
)
from badminton_twin.twin import Twin


def _median_ms(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def bench_ts(model, ts: float, reps: int) -> dict:
    """The figures at one sampling time."""
    spec = PlanSpec(ts_s=ts)
    fast_plan = plan_time_optimal(model, spec)
    n_star = fast_plan.n_steps
    ad, bd = discretize_zoh(model, ts)
    x0, _ = initial_state(model, spec.y_start)
    c, d, y_t = terminal_conditions(model, spec.y_target, True)
    lim, off = spec.drive_limit_v, fast_plan.coulomb_v
    row: dict = {"ts_s": ts, "n_star": n_star, "motion_time_s": fast_plan.motion_time_s}
    row["terminal_rows"] = int(y_t.size)

    # ---- one feasibility decision (the default problem: offset and head rows)
    compile_ms, solve_ms = [], []

    def plain_once(n: int) -> None:
        prob, _ = reference_problem(ad, bd, c, d, x0, y_t, lim, n, None, off)
        silence_highs_banner()
        prob.solve(solver=cp.HIGHS)
        compile_ms.append(1e3 * prob.compilation_time)
        solve_ms.append(1e3 * prob.solver_stats.solve_time)

    tm = TerminalMap(ad, bd, c, d, x0, spec.n_max, off)
    row["feasibility_plain_ms"] = _median_ms(lambda: plain_once(n_star), reps)
    row["feasibility_plain_infeasible_ms"] = _median_ms(lambda: plain_once(n_star - 1), reps)
    row["feasibility_plain_cvxpy_compile_ms"] = statistics.median(compile_ms)
    row["feasibility_plain_highs_solve_ms"] = statistics.median(solve_ms)
    t0 = time.perf_counter()
    dpp = DppFeasibility(tm, y_t, lim, spec.n_max)
    dpp(n_star)  # first call compiles
    row["dpp_first_call_ms"] = 1e3 * (time.perf_counter() - t0)
    row["feasibility_dpp_ms"] = _median_ms(lambda: dpp(n_star), max(3, reps // 3))
    row["feasibility_fast_qqdot_ms"] = _median_ms(lambda: tm.required_peak_v(n_star, y_t), 50 * reps)
    g, r = tm.g(n_star), tm.rhs(n_star, y_t)
    g1, r1 = tm.g(n_star - 1), tm.rhs(n_star - 1, y_t)
    row["feasibility_fast_ms"] = _median_ms(lambda: energy_box_solve(g, r, lim), 20 * reps)
    row["feasibility_fast_infeasible_ms"] = _median_ms(lambda: energy_box_solve(g1, r1, lim), 20 * reps)
    row["terminal_map_setup_ms"] = _median_ms(
        lambda: TerminalMap(ad, bd, c, d, x0, spec.n_max, off), 10 * reps
    )

    # ---- the whole plan
    row["plan_plain_ms"] = _median_ms(lambda: plan_time_optimal(model, spec, method="reference"), reps)
    dpp_reps = 1 if ts < 0.005 else max(2, reps // 3)
    row["plan_dpp_ms"] = _median_ms(lambda: plan_time_optimal(model, spec, method="dpp"), dpp_reps)
    plans = []

    def fast_once() -> None:
        plans.append(plan_time_optimal(model, spec))

    row["plan_fast_ms"] = _median_ms(fast_once, 20 * reps)
    row["plan_fast_cvxpy_final_ms"] = _median_ms(
        lambda: plan_time_optimal(model, spec, final_solve="cvxpy"), 3 * reps
    )
    row["bisection_tests"] = len(fast_plan.bisection)
    row["head_tests"] = len(fast_plan.bisection) - sum(
        1 for s in fast_plan.bisection if s.required_peak_v is not None
    )
    for k in ("setup", "bisection_q_qdot", "bisection_head", "smoothing", "total"):
        row[f"plan_fast_{k}_ms"] = 1e3 * statistics.median(p.timings_s.get(k, 0.0) for p in plans)
    row["plan_fast_checks_ms"] = row["plan_fast_total_ms"] - sum(
        row[f"plan_fast_{k}_ms"] for k in ("setup", "bisection_q_qdot", "bisection_head", "smoothing")
    )
    row["plan_paper_ms"] = _median_ms(lambda: plan_paper(model, spec), 20 * reps)
    row["paper_n_star"] = plan_paper(model, spec).n_steps
    # the smoothing solve in cvxpy: compilation vs Clarabel
    prob, _ = eliminated_problem(g, r, lim, "energy")
    prob.solve(solver=cp.CLARABEL)
    row["smoothing_cvxpy_compile_ms"] = 1e3 * prob.compilation_time
    row["smoothing_clarabel_solve_ms"] = 1e3 * prob.solver_stats.solve_time
    row["speedup_plan"] = row["plan_plain_ms"] / row["plan_fast_ms"]
    row["speedup_feasibility"] = row["feasibility_plain_ms"] / row["feasibility_fast_ms"]
    return row


def bench(reps: int) -> dict:
    model = identify_twin(Twin(), IdentifyConfig(), np.random.default_rng(0)).model
    silence_highs_banner()
    plan_time_optimal(model, PlanSpec(ts_s=0.01))  # warm-up: imports, first solver calls
    plan_time_optimal(model, PlanSpec(ts_s=0.01), method="reference")
    out: dict = {f"{ts:g}": bench_ts(model, ts, reps) for ts in (0.01, 0.001)}
    r1 = out["0.001"]
    out["targets"] = {
        "plan_at_1ms_le_2ms": r1["plan_fast_ms"] <= 2.0,
        "speedup_at_1ms_ge_10x": r1["speedup_plan"] >= 10.0,
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7, help="repetitions per timing (median)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    res = bench(args.reps)
    if args.json:
        print(json.dumps(res, indent=1))
        return
    rows = [
        (
            "N* (T*), default: Coulomb offset + head at rest",
            lambda r: f"{r['n_star']} ({r['motion_time_s']:.3f} s)",
        ),
        ("  terminal rows", lambda r: f"{r['terminal_rows']}"),
        ("N*, the paper's problem (3)", lambda r: f"{r['paper_n_star']}"),
        ("one feasibility solve, plain (feasible)", lambda r: f"{r['feasibility_plain_ms']:.2f} ms"),
        ("  of which cvxpy compilation", lambda r: f"{r['feasibility_plain_cvxpy_compile_ms']:.2f} ms"),
        ("  of which HiGHS solve", lambda r: f"{r['feasibility_plain_highs_solve_ms']:.2f} ms"),
        (
            "one feasibility solve, plain (infeasible)",
            lambda r: f"{r['feasibility_plain_infeasible_ms']:.2f} ms",
        ),
        ("one feasibility solve, dpp (compiled once)", lambda r: f"{r['feasibility_dpp_ms']:.2f} ms"),
        ("  dpp first call (compile + solve)", lambda r: f"{r['dpp_first_call_ms']:.1f} ms"),
        (
            "one feasibility solve, fast (m-row Newton dual)",
            lambda r: f"{1e3 * r['feasibility_fast_ms']:.0f} us",
        ),
        (
            "  infeasible (weak-duality certificate)",
            lambda r: f"{1e3 * r['feasibility_fast_infeasible_ms']:.0f} us",
        ),
        (
            "  (q, qdot) rows only (weighted median)",
            lambda r: f"{1e3 * r['feasibility_fast_qqdot_ms']:.0f} us",
        ),
        ("  speed-up (plain / Newton)", lambda r: f"{r['speedup_feasibility']:.0f}x"),
        ("whole plan, plain (cvxpy rebuilt per N)", lambda r: f"{r['plan_plain_ms']:.1f} ms"),
        ("whole plan, dpp", lambda r: f"{r['plan_dpp_ms']:.1f} ms"),
        ("whole plan, the default (fast, exact final solve)", lambda r: f"{r['plan_fast_ms']:.2f} ms"),
        ("  setup (ZOH, rest state, modal rows, G_N)", lambda r: f"{r['plan_fast_setup_ms']:.2f} ms"),
        (
            "  (q, qdot) bisection from the guess",
            lambda r: (
                f"{r['plan_fast_bisection_q_qdot_ms']:.2f} ms ({r['bisection_tests'] - r['head_tests']})"
            ),
        ),
        (
            "  head search from that N",
            lambda r: f"{r['plan_fast_bisection_head_ms']:.2f} ms ({r['head_tests']})",
        ),
        ("  final solve (the profile found at N*)", lambda r: f"{r['plan_fast_smoothing_ms']:.3f} ms"),
        ("  checks (simulate the plan)", lambda r: f"{r['plan_fast_checks_ms']:.2f} ms"),
        ("  speed-up (plain / default)", lambda r: f"{r['speedup_plan']:.0f}x"),
        (
            "whole plan, default with cvxpy smoothing (reference)",
            lambda r: f"{r['plan_fast_cvxpy_final_ms']:.2f} ms",
        ),
        ("  cvxpy compilation of the smoothing QP", lambda r: f"{r['smoothing_cvxpy_compile_ms']:.2f} ms"),
        ("  Clarabel solve of the smoothing QP", lambda r: f"{r['smoothing_clarabel_solve_ms']:.2f} ms"),
        ("whole plan, paper (fast, exact final solve)", lambda r: f"{r['plan_paper_ms']:.2f} ms"),
    ]
    cols = [res["0.01"], res["0.001"]]
    w = max(len(r[0]) for r in rows)
    print(f"{'planner benchmark':<{w}}  {'Ts = 10 ms':>20}  {'Ts = 1 ms':>20}")
    print("-" * (w + 44))
    for label, fmt in rows:
        print(f"{label:<{w}}  {fmt(cols[0]):>20}  {fmt(cols[1]):>20}")
    t = res["targets"]
    print()
    verdict = {True: "PASS", False: "FAIL"}
    print(f"target: default plan at Ts = 1 ms <= 2 ms ....... {verdict[t['plan_at_1ms_le_2ms']]}")
    print(f"target: >= 10x faster than plain at Ts = 1 ms .... {verdict[t['speedup_at_1ms_ge_10x']]}")


if __name__ == "__main__":
    main()
