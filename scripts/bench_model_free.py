"""Benchmark of issue 13: model-free and time-optimal, over several seeds, in one run.

Three learners on the default twin, each seed:

* ``switching``: the structured learner (``badminton train --algo switching``: a
  switching-curve policy, its three parameters searched by CMA-ES on episode returns) on
  ``BadmintonHitMinTime-v0``, ``--episodes`` episodes (every rollout counted), with the
  defaults of ``SwitchingConfig`` (the robust search: perturbed, stratified exploring episodes);
* ``mnac-eq9``: mNAC with the paper's settings on eq. (9) (``BadmintonHit-v0``), measured at
  200 episodes (the paper's budget) and at ``--mnac-episodes`` (default 1000);
* ``two-step``: the paper's "two-step learning": those first 200 eq. (9) episodes, then mNAC
  (alpha = ``--two-step-alpha``) on ``BadmintonHitMinTime-v0`` started from that policy
  (``badminton train --init-policy``), ``--two-step-episodes`` more.

Per learner: the episodes until the learned serve is within 5 % of T* (T* = the motion
time of the default ``badminton plan`` on this twin) with |hit velocity error| <= 0.3 rad/s
(switching: every learned policy is measured, it is an episode of the run; mNAC: the
deterministic policy is measured every ``--check-every`` episodes, outside the count),
the motion time T at 200 episodes and at the end, the final policy's hit velocity, its
interception in a complete serve, and its verdict of ``badminton validate`` (the library,
``workers=2``) with the combined success rate; the training wall time.

    python scripts/bench_model_free.py [--seeds 0-9] [--episodes 200] [--mnac-episodes 1000]
        [--two-step-episodes 600] [--validate all|switching|none] [--json-out F]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.control.twin_plan import plan_for_twin
from badminton_twin.learn import (
    GaussianPolicy,
    MNACConfig,
    SwitchingConfig,
    evaluate_deterministic,
    make_env,
    save_policy,
    train_mnac,
    train_switching,
)
from badminton_twin.learn.actor import build_policy
from badminton_twin.learn.blas import single_threaded_blas
from badminton_twin.learn.state import initial_state
from badminton_twin.study import ControllerSpec
from badminton_twin.twin import ServeRunner, ServeTask, Twin
from badminton_twin.validation import validate_controller

EQ9 = "badminton_twin.twin:BadmintonHit-v0"
MIN_TIME = "badminton_twin.twin:BadmintonHitMinTime-v0"
TOL = 0.05  # within 5 % of T*
V_TOL = 0.3  # validation's hit velocity tolerance


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def good(T: float, v: float, t_star: float) -> bool:
    return math.isfinite(T) and (1 + TOL) * t_star >= T and abs(v - 3.0) <= V_TOL


class Checker:
    """The deterministic mNAC policy measured every ``every`` episodes (not counted as episodes)."""

    def __init__(self, env_id: str, policy0: GaussianPolicy, every: int, t_star: float, offset: int = 0):
        self.env, self.p, self.every, self.t_star, self.offset = (
            make_env(env_id),
            policy0.copy(),
            every,
            t_star,
            offset,
        )
        self.first: int | None = None

    def __call__(self, st: Any, row: dict) -> None:
        if self.first is not None or st.episode % self.every:
            return
        self.p.theta, self.p.eta = st.theta.copy(), st.eta
        ev = evaluate_deterministic(self.env, self.p, 300)
        T, v = ev.info.get("motion_time_s", math.nan), ev.info.get("hit_velocity_rad_s", math.nan)
        if ev.info.get("target_reached") and good(T, v, self.t_star):
            self.first = self.offset + st.episode


def measure(policy: Any, env_id: str) -> dict[str, Any]:
    env = make_env(env_id)
    ev = evaluate_deterministic(env, policy, 300)
    env.close()
    return {
        "T": ev.info.get("motion_time_s", math.nan) if ev.info.get("target_reached") else math.nan,
        "v_hit": ev.info.get("hit_velocity_rad_s", math.nan),
        "env_return": ev.total_reward,
    }


def serve_and_validate(policy: Any, path: Path, validate: bool) -> dict[str, Any]:
    save_policy(path, policy, control_dt_s=0.01, algorithm="bench")
    from badminton_twin.policy_controller import policy_controller

    twin = Twin()
    out: dict[str, Any] = {"intercepted": None, "passed": None, "success_rate": None, "failed_checks": None}
    try:
        ctrl = policy_controller(twin, ServeTask(), policy_file=path)
    except ValueError as exc:  # the policy cannot be scheduled (never reaches the hit angle)
        out["note"] = str(exc)
        return out
    out["intercepted"] = bool(ServeRunner(twin).run(ctrl, np.random.default_rng(0)).score.intercepted)
    if validate:
        t0 = time.perf_counter()
        rep = validate_controller(ControllerSpec("policy", "policy", str(path)), workers=2, keep_worst=False)
        out.update(
            passed=rep.passed,
            success_rate=rep.success_rate,
            failed_checks=[c.name for c in rep.checks if not c.passed],
            validate_wall_s=time.perf_counter() - t0,
        )
    return out


def run_switching(seed: int, args: argparse.Namespace, t_star: float, tmp: Path) -> dict[str, Any]:
    env = make_env(MIN_TIME)
    t0 = time.perf_counter()
    res = train_switching(env, SwitchingConfig(), args.episodes, seed=seed)
    wall = time.perf_counter() - t0
    h = res.state.history
    T, V = np.array(h["policy_motion_time_s"]), np.array(h["policy_hit_velocity_rad_s"])
    ok = [i for i in range(T.size) if good(T[i], V[i], t_star)]
    row = {"learner": "switching", "seed": seed, "episodes": res.state.episode, "wall_s": wall}
    row["episodes_to_5pct"] = ok[0] + 1 if ok else None
    row["T_200"] = float(T[min(199, T.size - 1)])
    row.update(measure(res.policy, MIN_TIME))
    row.update(serve_and_validate(res.policy, tmp / f"switching_{seed}.json", args.validate != "none"))
    return row


def run_mnac(seed: int, args: argparse.Namespace, t_star: float, tmp: Path) -> list[dict[str, Any]]:
    env = make_env(EQ9)
    cfg = MNACConfig()
    policy0, _phi = build_policy(env, cfg)
    check = Checker(EQ9, policy0, args.check_every, t_star)
    t0 = time.perf_counter()
    first = train_mnac(env, cfg, 200, seed=seed, callback=check)
    wall_200 = time.perf_counter() - t0
    p200 = first.policy.copy()
    longer = train_mnac(env, cfg, args.mnac_episodes, seed=seed, state=first.state, callback=check)
    wall = time.perf_counter() - t0
    m200 = measure(p200, EQ9)
    row = {"learner": "mnac-eq9", "seed": seed, "episodes": args.mnac_episodes, "wall_s": wall}
    row.update(episodes_to_5pct=check.first, T_200=m200["T"], eq9_return_200=m200["env_return"])
    row.update(measure(longer.policy, EQ9))
    row["eq9_return_end"] = row["env_return"]
    row.update(serve_and_validate(p200, tmp / f"mnac_{seed}.json", args.validate == "all"))
    # two-step: from the 200-episode eq. (9) policy, mNAC on the time-optimal task
    env2 = make_env(MIN_TIME)
    cfg2 = MNACConfig(alpha=args.two_step_alpha)
    pol2, phi2 = build_policy(env2, cfg2)
    pol2.theta, pol2.eta = p200.theta.copy(), p200.eta
    state = initial_state(
        "mnac", pol2, pol2.n_params + phi2.n_features, cfg2.delta, np.random.default_rng(seed)
    )
    check2 = Checker(MIN_TIME, pol2, args.check_every, t_star, offset=200)
    check2.first = check.first if check.first is not None and check.first <= 200 else None
    t1 = time.perf_counter()
    T_at_400 = math.nan
    n2 = args.two_step_episodes
    mid = train_mnac(env2, cfg2, min(200, n2), seed=seed, state=state, callback=check2)
    T_at_400 = measure(mid.policy, MIN_TIME)["T"]
    second = train_mnac(env2, cfg2, n2, seed=seed, state=mid.state, callback=check2)
    two = {
        "learner": "two-step",
        "seed": seed,
        "episodes": 200 + n2,
        "wall_s": wall_200 + time.perf_counter() - t1,
    }
    two.update(episodes_to_5pct=check2.first, T_200=m200["T"], T_400=T_at_400)
    two.update(measure(second.policy, MIN_TIME))
    two.update(serve_and_validate(second.policy, tmp / f"two_{seed}.json", args.validate == "all"))
    return [row, two]


def _stat(vals: list[Any], fmt: str) -> str:
    v = np.array(
        [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x))], dtype=float
    )
    if v.size == 0:
        return "-"
    q1, q2, q3 = np.percentile(v, [25, 50, 75])
    return f"{q2:{fmt}} [{q1:{fmt}}, {q3:{fmt}}]" + ("" if v.size == len(vals) else f" (n={v.size})")


def print_table(rows: list[dict[str, Any]], t_star: float) -> None:
    print(
        f"\nT* = {t_star:.4f} s (default `badminton plan` on this twin); 5 % band <= {1.05 * t_star:.4f} s, "
        f"2 % band [{0.98 * t_star:.4f}, {1.02 * t_star:.4f}] s; median [IQR] over seeds"
    )
    cols = [
        ("episodes_to_5pct", "episodes to 5 % of T*", ".0f"),
        ("T_200", "T after 200 episodes [s]", ".4f"),
        ("T_400", "T after 400 episodes [s]", ".4f"),
        ("T", "T final [s]", ".4f"),
        ("v_hit", "hit velocity final [rad/s]", ".3f"),
        ("eq9_return_200", "eq. (9) return at 200", ".1f"),
        ("eq9_return_end", "eq. (9) return at the end", ".1f"),
        ("success_rate", "validation combined success", ".3f"),
        ("wall_s", "training wall [s]", ".2f"),
    ]
    learners = list(dict.fromkeys(r["learner"] for r in rows))
    head = f"{'':32}" + "".join(f"{name:>34}" for name in learners)
    print(head + "\n" + "-" * len(head))
    by = {name: [r for r in rows if r["learner"] == name] for name in learners}
    print(f"{'episodes per run':32}" + "".join(f"{by[n][0]['episodes']:>34}" for n in learners))
    for key, label, fmt in cols:
        cells = [
            _stat([r.get(key) for r in by[n]], fmt) if any(key in r for r in by[n]) else "-" for n in learners
        ]
        print(f"{label:32}" + "".join(f"{c:>34}" for c in cells))
    for key, label in (("intercepted", "intercepted (serve)"), ("passed", "passes badminton validate")):
        cells = []
        for n in learners:
            vals = [r.get(key) for r in by[n] if r.get(key) is not None]
            cells.append(f"{sum(map(bool, vals))}/{len(by[n])}" if vals else "-")
        print(f"{label:32}" + "".join(f"{c:>34}" for c in cells))
    within2 = [
        f"{sum(1 for r in by[n] if abs(r['T_200'] - t_star) <= 0.02 * t_star)}/{len(by[n])}" for n in learners
    ]
    print(f"{'T after 200 within 2 % of T*':32}" + "".join(f"{c:>34}" for c in within2))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--episodes", type=int, default=200, help="switching learner episodes (default 200)")
    ap.add_argument("--mnac-episodes", type=int, default=1000, help="mNAC on eq. (9), total (default 1000)")
    ap.add_argument(
        "--two-step-episodes", type=int, default=600, help="mNAC on the min-time task after 200 eq. (9)"
    )
    ap.add_argument("--two-step-alpha", type=float, default=0.01)
    ap.add_argument(
        "--check-every", type=int, default=10, help="mNAC: measure the deterministic policy every N"
    )
    ap.add_argument("--validate", choices=("all", "switching", "none"), default="all")
    ap.add_argument("--learners", default="switching,mnac", help="switching,mnac (mnac includes two-step)")
    ap.add_argument("--json-out", type=Path)
    args = ap.parse_args(argv)
    plan, _ = plan_for_twin(Twin(), ServeTask(), quiet=True)
    t_star = float(plan.motion_time_s)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    with single_threaded_blas(), tempfile.TemporaryDirectory() as tmp:
        for seed in parse_seeds(args.seeds):
            if "switching" in args.learners:
                rows.append(run_switching(seed, args, t_star, Path(tmp)))
            if "mnac" in args.learners:
                rows.extend(run_mnac(seed, args, t_star, Path(tmp)))
            print(
                f"bench_model_free: seed {seed} done ({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    print_table(rows, t_star)
    print(f"\nwhole benchmark: {time.perf_counter() - t0:.0f} s wall")
    if args.json_out:
        args.json_out.write_text(json.dumps({"t_star_s": t_star, "rows": rows}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
