"""Benchmark of issue 4: mNAC with the paper's settings on the default twin, over several seeds,
with the episodic NAC (eNAC) baseline beside it. Not a test: it prints figures.

For every seed and algorithm: train ``--episodes`` episodes (one OpenBLAS thread, i.e. one
core), then run the final policy's mean action deterministically on the twin and in a
complete serve (``badminton serve --controller policy``'s controller):

* convergence episode: the first episode from which the 10-episode running mean of the
  total reward stays within 20% (also shown: 10%) of the mean of the last 20 episodes;
* final total reward (deterministic policy, eq. 9), motion time T, hit velocity (qdot at
  q = 0), peak qdot up to the hit, overshoot = peak qdot > target + 5% (Figure 7 shows none),
  brakes = the peak exceeds the hit velocity by > 5% of the target (accelerate above the
  target, then decelerate: the model-based bang-bang pattern of Figure 5);
* interception and contact-time error in a serve started at t_h - T; the serve's reward;
* wall time of the training run (target: <= 10 s per 200 episodes on one core).

Usage::

    python scripts/bench_learning.py [--seeds 0-9] [--episodes 200] [--set delta=1.0] [--json-out F]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from badminton_twin.controllers.policy import policy_controller
from badminton_twin.learn import (
    ENACConfig,
    MNACConfig,
    convergence_episode,
    evaluate_policy,
    make_env,
    save_policy,
    train_enac,
    train_mnac,
)
from badminton_twin.learn.policy_io import task_record
from badminton_twin.twin import ServeConfig, ServeRunner, Twin

OVERSHOOT_TOL = 0.05  # relative to the target hit velocity


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def parse_overrides(items: list[str], cls) -> dict:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for item in items:
        key, _, raw = item.partition("=")
        if key not in fields:
            continue  # e.g. lambda_ for eNAC
        default = getattr(cls(), key)
        if key in ("obs_low", "obs_high"):
            out[key] = tuple(float(v) for v in raw.split(":"))
        elif isinstance(default, tuple):
            out[key] = tuple(int(v) for v in raw.split("x"))
        elif isinstance(default, bool):
            out[key] = raw.lower() in ("1", "true", "yes")
        elif isinstance(default, str):
            out[key] = raw
        else:
            out[key] = float(raw)
    return out


def one_run(
    algo: str, seed: int, episodes: int, config, env, runner: ServeRunner, twin: Twin, tmp: Path
) -> dict:
    train = train_mnac if algo == "mnac" else train_enac
    t0 = time.perf_counter()
    res = train(env, config, episodes, seed=seed)
    wall = time.perf_counter() - t0
    r = np.asarray(res.state.history["total_reward"])
    ev = evaluate_policy(env, res.policy, 300)
    target = runner.config.task.hit_velocity_rad_s
    reached = bool(ev.info.get("target_reached"))
    qd = ev.obs[:, 1]
    v_hit = ev.info.get("hit_velocity_rad_s")
    # peak qdot from the start to the hit (the state after the crossing step is past q = 0)
    peak = max(float(qd[:-1].max()), float(v_hit)) if reached else float(qd.max())
    row = {
        "algo": algo,
        "seed": seed,
        "episodes": episodes,
        "wall_s": wall,
        "converged_episode": convergence_episode(r),
        "converged_episode_10pct": convergence_episode(r, tol=0.10),
        "mean_last10_total_reward": float(r[-10:].mean()),
        "final_total_reward": ev.total_reward,
        "target_reached": reached,
        "motion_time_s": ev.info.get("motion_time_s"),
        "hit_velocity_rad_s": ev.info.get("hit_velocity_rad_s"),
        "peak_velocity_rad_s": peak,
        "overshoot": bool(peak > target * (1 + OVERSHOOT_TOL)),
        # rises above the target and brakes back towards it before the hit (the bang-bang pattern)
        "overshoot_and_brake": bool(reached and peak - float(v_hit) > target * OVERSHOOT_TOL),
        "actor_updates": int(sum(res.state.history["actor_updated"])),
        "sigma_final": res.policy.sigma,
        "events": len(res.state.events),
        "intercepted": None,
        "contact_time_error_s": None,
        "serve_total_reward": None,
    }
    if reached:
        path = save_policy(
            tmp / f"{algo}_{seed}.json", res.policy, control_dt_s=0.01, algorithm=algo, **task_record(env)
        )
        ctrl = policy_controller(twin, runner.config.task, policy_file=path)
        score = runner.run(ctrl, np.random.default_rng(seed)).score.to_dict()
        row.update(
            intercepted=bool(score["intercepted"]),
            contact_time_error_s=score.get("contact_time_error_s"),
            serve_total_reward=score.get("total_reward"),
        )
    return row


def _stats(vals: list) -> str:
    v = np.array(
        [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x))], dtype=float
    )
    if v.size == 0:
        return "-"
    return f"{np.median(v):.3g} [{v.min():.3g}, {v.max():.3g}]"


def print_table(rows: list[dict]) -> None:
    cols = [
        ("seed", "seed", "d"),
        ("converged_episode", "conv@20%", "d"),
        ("converged_episode_10pct", "conv@10%", "d"),
        ("final_total_reward", "reward", ".0f"),
        ("mean_last10_total_reward", "last10", ".0f"),
        ("motion_time_s", "T [s]", ".3f"),
        ("hit_velocity_rad_s", "qdot_hit", ".2f"),
        ("peak_velocity_rad_s", "qdot_peak", ".2f"),
        ("overshoot", "oversh.", "yn"),
        ("overshoot_and_brake", "brakes", "yn"),
        ("intercepted", "intercept", "yn"),
        ("contact_time_error_s", "dt_contact", "+.4f"),
        ("actor_updates", "updates", "d"),
        ("sigma_final", "sigma", ".4f"),
        ("wall_s", "wall [s]", ".2f"),
    ]

    def fmt(v, f):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "-"
        if f == "yn":
            return "yes" if v else "no"
        return format(v, f)

    for algo in dict.fromkeys(r["algo"] for r in rows):
        sub = [r for r in rows if r["algo"] == algo]
        print(f"\n{algo}: {sub[0]['episodes']} episodes per run")
        print("  ".join(f"{h:>10}" for _, h, _ in cols))
        for r in sub:
            print("  ".join(f"{fmt(r[k], f):>10}" for k, _, f in cols))
        print("median [min, max]:")
        for k, h, f in cols[1:]:
            if f == "yn":
                n = sum(1 for r in sub if r[k])
                print(f"  {h:>10}: {n}/{len(sub)}")
            else:
                print(f"  {h:>10}: {_stats([r[k] for r in sub])}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0-9", help="e.g. 0-9 or 0,3,5 (default 0-9)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--algos", default="mnac,enac")
    ap.add_argument("--set", action="append", default=[], help="override a config field, e.g. delta=1.0")
    ap.add_argument("--json-out", type=Path)
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    env = make_env("badminton_twin.twin:BadmintonHit-v0")
    twin = Twin()
    runner = ServeRunner(twin, ServeConfig())
    rows = []
    with threadpool_limits(limits=1, user_api="blas"), tempfile.TemporaryDirectory() as tmp:
        for algo in args.algos.split(","):
            cls = MNACConfig if algo == "mnac" else ENACConfig
            config = cls(**parse_overrides(args.set, cls))
            print(f"{algo} config: {config}", file=sys.stderr)
            for seed in seeds:
                rows.append(one_run(algo, seed, args.episodes, config, env, runner, twin, Path(tmp)))
                print(f"  {algo} seed {seed}: done", file=sys.stderr)
    print_table(rows)
    walls = [r["wall_s"] * 200 / r["episodes"] for r in rows if r["algo"] == "mnac"]
    if walls:
        print(
            f"\nmNAC wall time per 200 episodes (one core): median {np.median(walls):.2f} s, "
            f"max {max(walls):.2f} s (target <= 10 s)"
        )
    if args.json_out:
        args.json_out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
