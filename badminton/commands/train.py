"""``badminton train``: learn the serve with mNAC (Algorithm 1) or eNAC on a gymnasium environment.

Writes to ``--out DIR``: ``policy.json`` (the final policy, for ``badminton serve
--controller policy --policy DIR/policy.json``), ``checkpoint.npz`` (every
``--checkpoint-every`` episodes, atomically; ``--resume`` continues from it and gives the
same result as an uninterrupted run), ``learning_curve.png`` (like Figure 6),
``hit_motion.png`` (the final policy's motion, like Figure 7) and ``summary.json``;
``--rrd PATH`` also writes the learning curve to Rerun.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from badminton_twin.cli_types import seed

DEFAULT_ENV = "badminton_twin.twin:BadmintonHit-v0"
#: Environment ids of earlier releases (before the one installed name ``badminton_twin``), still accepted.
ENV_ALIASES = {"twin:BadmintonHit-v0": DEFAULT_ENV}


def canonical_env_id(env_id: str) -> str:
    """``env_id`` with the ids of earlier releases mapped to today's."""
    return ENV_ALIASES.get(env_id, env_id)


#: (flag, config field, type, help) of the hyperparameter options; None default = the config's.
HYPER = (
    ("--alpha", "alpha", float, "learning rate alpha (paper: 0.002)"),
    ("--gamma", "gamma", float, "discount factor gamma (paper: 0.95)"),
    ("--lambda", "lambda_", float, "eligibility discount lambda, mNAC only (paper: 0.85)"),
    ("--epsilon", "epsilon_rad", float, "update gate: max angle between consecutive w, rad (paper: 0.15)"),
    ("--beta", "beta", float, "forgetting factor beta (paper: 0.65)"),
    ("--delta", "delta", float, "A_0 = delta I (not in the paper; default 0.1)"),
    ("--sigma-min", "sigma_min", float, "lower bound of the exploration sigma, V (paper: 0.02)"),
    ("--sigma-max", "sigma_max", float, "upper bound of the exploration sigma, V (paper: 0.0667)"),
    ("--sigma-init", "sigma_init", float, "exploration sigma of the first episode, V (default 0.0667)"),
    ("--sigma-rule", "sigma_rule", str, "natural-gradient (sigma learned, as in [9]; default) or fixed"),
    ("--policy-centres", "policy_centres", "grid", "RBF grid of the policy, e.g. 9x17 (q x qdot; default)"),
    ("--value-centres", "value_centres", "grid", "RBF grid of the value function, mNAC only (default 9x17)"),
    ("--width-factor", "width_factor", float, "RBF width in grid spacings (default 1)"),
    ("--theta-init", "theta_init", float, "initial theta, every entry, V (default 0)"),
    ("--obs-low", "obs_low", "floats", "feature box low corner, comma separated (default: the env's)"),
    ("--obs-high", "obs_high", "floats", "feature box high corner, comma separated (default: the env's)"),
    ("--min-rcond", "min_rcond", float, "refuse A^-1 b below this reciprocal condition (default 1e-14)"),
    ("--max-abs-theta", "max_abs_theta", float, "refuse updates beyond this |theta|, V (default 10)"),
)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "train",
        help="learn a serve policy with mNAC (or eNAC)",
        description=(
            "Learn the hit motion by interaction with the modified Natural Actor-Critic of Algorithm 1 "
            "(or the episodic NAC baseline). Defaults are the paper's settings."
        ),
    )
    p.add_argument("--algo", default="mnac", choices=("mnac", "enac"), help="algorithm (default mnac)")
    p.add_argument("--episodes", type=int, default=200, help="total number of episodes (default 200)")
    p.add_argument("--seed", type=seed, default=0, help="seed of every random draw (default 0)")
    p.add_argument(
        "--out", type=Path, default=Path("runs/train"), help="output directory (default runs/train)"
    )
    p.add_argument(
        "--env",
        default=DEFAULT_ENV,
        help=f"gymnasium environment id, or module:EnvId to import module first (default {DEFAULT_ENV})",
    )
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    p.add_argument(
        "--checkpoint-every", type=int, default=10, help="episodes between checkpoints (default 10)"
    )
    p.add_argument("--rrd", type=Path, help="write the learning curve to this Rerun file")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show the progress bar (default: when stderr is a terminal)",
    )
    g = p.add_argument_group("hyperparameters (defaults: the paper's, Section IV-B)")
    for flag, dest, _typ, help_ in HYPER:
        g.add_argument(
            flag, dest=f"hp_{dest}", default=None, help=help_, metavar=flag[2:].upper().replace("-", "_")
        )
    return p


def _parse_value(flag: str, typ: Any, raw: str) -> Any:
    from badminton_twin.learn.errors import LearnError

    try:
        if typ == "grid":
            parts = tuple(int(s) for s in raw.lower().replace(",", "x").split("x"))
            if not parts or any(n < 2 for n in parts):
                raise ValueError
            return parts
        if typ == "floats":
            vals = tuple(float(s) for s in raw.split(","))
            if not all(math.isfinite(v) for v in vals):
                raise ValueError
            return vals
        if typ is float:
            v = float(raw)
            if not math.isfinite(v):
                raise ValueError
            return v
        return typ(raw)
    except ValueError:
        raise LearnError(f"{flag}: bad value {raw!r}") from None


def given_hyperparameters(args: argparse.Namespace, algo_fields: set[str]) -> dict[str, Any]:
    """The hyperparameters given on the command line, as config fields."""
    from badminton_twin.learn.errors import LearnError

    out = {}
    for flag, dest, typ, _ in HYPER:
        raw = getattr(args, f"hp_{dest}")
        if raw is None:
            continue
        if dest not in algo_fields:
            raise LearnError(f"{flag} does not apply to --algo {args.algo}")
        out[dest] = _parse_value(flag, typ, raw)
    return out


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from badminton_twin.learn import (
        ENACConfig,
        LearnError,
        MNACConfig,
        load_checkpoint,
        make_env,
        train_enac,
        train_mnac,
    )

    args.env = canonical_env_id(args.env)
    if args.episodes < 1:
        raise LearnError(f"--episodes must be >= 1, got {args.episodes}")
    if args.rrd is not None and args.rrd.is_dir():
        raise LearnError(f"--rrd {args.rrd} is a folder; give the file to write")
    if args.out.exists() and not args.out.is_dir():
        raise LearnError(f"--out {args.out} is a file; give a folder")
    if args.checkpoint_every < 1:
        raise LearnError(f"--checkpoint-every must be >= 1, got {args.checkpoint_every}")
    cfg_cls = MNACConfig if args.algo == "mnac" else ENACConfig
    train = train_mnac if args.algo == "mnac" else train_enac
    fields = {f.name for f in dataclasses.fields(cfg_cls)}
    given = given_hyperparameters(args, fields)
    out: Path = args.out
    ckpt_path = out / "checkpoint.npz"

    state = None
    seed = args.seed
    if args.resume:
        state, meta = load_checkpoint(ckpt_path)
        if meta.get("algo") != args.algo:
            raise LearnError(f"{ckpt_path} is an {meta.get('algo')} run, not --algo {args.algo}")
        if canonical_env_id(str(meta.get("env_id"))) != args.env:
            raise LearnError(f"{ckpt_path} was trained on {meta.get('env_id')!r}, not --env {args.env!r}")
        if not isinstance(meta.get("config"), dict):
            raise LearnError(f"{ckpt_path} has no training configuration")
        config = cfg_cls.from_dict(meta["config"])
        for k, v in given.items():
            if getattr(config, k) != v:
                raise LearnError(f"{ckpt_path} was trained with {k}={getattr(config, k)!r}, got {v!r}")
        seed = int(meta.get("seed", seed))
        if state.episode > args.episodes:
            raise LearnError(f"{ckpt_path} already has {state.episode} episodes > --episodes {args.episodes}")
    else:
        config = cfg_cls(**given)

    from badminton_twin.learn.blas import single_threaded_blas

    env = make_env(args.env)
    try:
        with single_threaded_blas():  # small systems: threads only contend
            return _train(args, env, config, train, state, seed, ckpt_path, out)
    finally:
        env.close()


def _train(args, env, config, train, state, seed, ckpt_path: Path, out: Path) -> int:
    import copy

    import numpy as np
    from tqdm import tqdm

    from badminton_twin.learn import (
        build_policy,
        convergence_episode,
        evaluate_policy,
        save_checkpoint,
        save_policy,
    )
    from badminton_twin.learn.common import control_period_s, episode_step_limit
    from badminton_twin.learning_log import plot_hit_motion, plot_learning_curve, write_learning_rrd

    policy0, _ = build_policy(env, config)
    h = control_period_s(env)
    meta = {
        "config": config.to_dict(),
        "env_id": args.env,
        "seed": seed,
        "features": policy0.features.to_dict(),
        "control_dt_s": h,
    }
    last_complete: dict[str, Any] = {"state": None}
    bar = tqdm(
        total=args.episodes,
        initial=0 if state is None else state.episode,
        desc=args.algo,
        unit="ep",
        file=sys.stderr,
        disable=(not sys.stderr.isatty()) if args.progress is None else not args.progress,
        dynamic_ncols=True,
    )
    n_events = [0 if state is None else len(state.events)]

    def on_episode(st, row: dict[str, Any]) -> None:
        snap = copy.deepcopy(st)
        last_complete["state"] = snap
        for ev in st.events[n_events[0] :]:
            tqdm.write(
                f"badminton train: episode {ev['episode']}: {ev['kind']}: {ev['detail']}", file=sys.stderr
            )
        n_events[0] = len(st.events)
        t = row["motion_time_s"]
        bar.set_postfix(
            R=f"{row['total_reward']:.0f}",
            T="-" if math.isnan(t) else f"{t:.3f}",
            sigma=f"{row['sigma']:.4f}",
        )
        bar.update(1)
        if st.episode % args.checkpoint_every == 0:
            save_checkpoint(ckpt_path, snap, **meta)

    def on_term(signum, frame):  # a polite kill is handled like Ctrl-C
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    t0 = time.perf_counter()
    try:
        result = train(env, config, args.episodes, seed=seed, state=state, callback=on_episode)
    except KeyboardInterrupt:
        if last_complete["state"] is not None:
            save_checkpoint(ckpt_path, last_complete["state"], **meta)
            print(
                f"badminton train: interrupted; episode {last_complete['state'].episode} saved to "
                f"{ckpt_path} (continue with --resume)",
                file=sys.stderr,
            )
        raise
    finally:
        signal.signal(signal.SIGTERM, old)
        bar.close()
    wall = time.perf_counter() - t0
    st = result.state
    save_checkpoint(ckpt_path, st, **meta)

    # The final policy, evaluated deterministically (mean action) in the training environment.
    ev = evaluate_policy(env, result.policy, episode_step_limit(env, config.max_episode_steps))
    motion_time = ev.info.get("motion_time_s") if ev.terminated else None
    rewards = np.asarray(st.history["total_reward"])
    conv = convergence_episode(rewards)
    policy_path = save_policy(
        out / "policy.json",
        result.policy,
        algorithm=args.algo,
        env_id=args.env,
        control_dt_s=h,
        episodes=st.episode,
        seed=seed,
        motion_time_s=None if motion_time is None else float(motion_time),
        deterministic_total_reward=ev.total_reward,
        config=config.to_dict(),
    )
    png = plot_learning_curve(out / "learning_curve.png", st.history, title=args.algo, converged_episode=conv)
    if ev.obs.shape[1] == 2 and h is not None:  # (q, qdot): the hit motion like Figure 7
        target = getattr(
            getattr(getattr(env.unwrapped, "config", None), "task", None), "hit_velocity_rad_s", None
        )
        plot_hit_motion(
            out / "hit_motion.png", ev.obs, ev.actions, h, hit_velocity_rad_s=target, title=args.algo
        )
    if args.rrd is not None:
        write_learning_rrd(args.rrd, st.history, title=args.algo)
    hv = ev.info.get("hit_velocity_rad_s")
    summary = {
        "algo": args.algo,
        "env": args.env,
        "seed": seed,
        "episodes": st.episode,
        "converged_episode": conv,
        "convergence_criterion": "first episode from which the 10-episode running mean of the total reward "
        "stays within 20% of the mean of the last 20 episodes",
        "final_total_reward": ev.total_reward,
        "last_episode_total_reward": float(rewards[-1]),
        "mean_last10_total_reward": float(rewards[-10:].mean()),
        "motion_time_s": None if motion_time is None else float(motion_time),
        "hit_velocity_rad_s": None if hv is None else float(hv),
        "peak_velocity_rad_s": float(ev.obs[:, 1].max()) if ev.obs.shape[1] > 1 else None,
        "target_reached": bool(ev.info.get("target_reached", False)),
        "sigma_final": result.policy.sigma,
        "actor_updates": int(sum(st.history["actor_updated"])),
        "events": len(st.events),
        "wall_s": wall,
        "policy_file": str(policy_path),
        "checkpoint_file": str(ckpt_path),
        "learning_curve_png": str(png),
        "rrd": None if args.rrd is None else str(args.rrd),
    }
    from badminton_twin.learn.policy_io import atomic_write_text

    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        mt = "-" if motion_time is None else f"{motion_time:.3f} s"
        hvs = "-" if hv is None else f"{hv:.3f} rad/s"
        convs = "not converged" if conv is None else f"converged at episode {conv}"
        serve = f"  (badminton serve --controller policy --policy {policy_path})" if motion_time else ""
        print(
            f"{args.algo}: {st.episode} episodes in {wall:.1f} s, {convs}; final policy: "
            f"total reward {ev.total_reward:.1f}, motion time {mt}, hit velocity {hvs}\n"
            f"policy: {policy_path}{serve}\n"
            f"learning curve: {png}" + (f", {args.rrd}" if args.rrd else "")
        )
    return 0
