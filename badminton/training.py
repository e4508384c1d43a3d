"""A training run as a library call: :func:`run_training` learns the serve with mNAC
(Algorithm 1), eNAC or the switching learner (:mod:`badminton_twin.learn.switching`: a
switching-curve policy searched by CMA-ES on episode returns) on a gymnasium environment
and writes the run's folder. ``init_policy`` starts mNAC or eNAC from a saved policy of the
same feature grid (two-step learning: e.g. eq. (9) first, then the time-optimal task).

Writes to ``out_dir``: ``policy.json`` (the final policy, for ``badminton serve
--controller policy --policy DIR/policy.json``; with the training twin's
``twin_fingerprint`` when the environment is the twin), ``checkpoint.npz`` (every
``checkpoint_every`` episodes, atomically; ``resume`` continues from it and gives the same
result as an uninterrupted run), ``learning_curve.png`` (like Figure 6), ``hit_motion.png``
(the final policy's motion, like Figure 7) and ``summary.json``; ``rrd`` also writes the
learning curve to Rerun. Ctrl-C or SIGTERM saves the last complete episode to the
checkpoint and raises ``KeyboardInterrupt``.

``badminton train`` and ``badminton compare`` both call it.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from threadpoolctl import threadpool_limits

from badminton_twin.atomic import write_text_atomic
from badminton_twin.config_fields import split_target
from badminton_twin.learn import (
    GaussianPolicy,
    LearnError,
    build_policy,
    checkpoint_algo,
    convergence_episode,
    evaluate_deterministic,
    load_checkpoint,
    load_policy,
    load_switching_checkpoint,
    make_env,
    save_checkpoint,
    save_policy,
    save_switching_checkpoint,
    train_enac,
    train_mnac,
    train_switching,
)
from badminton_twin.learn.envs import control_period_s, episode_step_limit
from badminton_twin.learn.file_checks import check_config_dict
from badminton_twin.learn.policy_io import task_record
from badminton_twin.learn.state import initial_state
from badminton_twin.learners import ALGORITHMS, DEFAULT_ENV, DEFAULT_ENVS, LEARNERS, import_cma
from badminton_twin.outputs import Output, check_outputs, exclusive
from badminton_twin.reports.learning_log import plot_hit_motion, plot_learning_curve, write_learning_rrd
from badminton_twin.reports.rerun_sinks import RerunSinks

if TYPE_CHECKING:
    import gymnasium as gym

    from badminton_twin.learn import Episode, TrainResult, TrainState

#: Environment ids of earlier releases (before the one installed name ``badminton_twin``), still accepted.
ENV_ALIASES = {"twin:BadmintonHit-v0": DEFAULT_ENV}
#: At most this many episodes in one run (the history is kept in memory).
MAX_EPISODES = 1_000_000
CONVERGENCE_CRITERION = (
    "first episode from which the 10-episode running mean of the total reward "
    "stays within 20% of the mean of the last 20 episodes"
)

#: Notes and warnings of a run (the CLI prints them as one line each).
_log = logging.getLogger(__name__)


def canonical_env_id(env_id: str) -> str:
    """``env_id`` with the ids of earlier releases mapped to today's."""
    return ENV_ALIASES.get(env_id, env_id)


def config_class(algo: str) -> type:
    """The hyperparameter dataclass of ``algo`` (its row's: ``MNACConfig``, ``ENACConfig``, ``SwitchingConfig``)."""
    if algo not in LEARNERS:
        raise LearnError(f"unknown algorithm {algo!r}: choose one of {', '.join(ALGORITHMS)}")
    module, name = split_target(LEARNERS[algo].config)
    return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]


def hyperparameter_names(algo: str) -> set[str]:
    """The hyperparameters ``algo`` takes (the fields of its configuration)."""
    return {f.name for f in dataclasses.fields(config_class(algo))}


@dataclass(frozen=True)
class TrainingRun:
    """One training run. ``hyperparameters``: fields of the algorithm's configuration
    (``MNACConfig`` / ``ENACConfig``) that differ from the paper's defaults."""

    algo: str = "mnac"  #: "mnac", "enac" or "switching"
    #: gymnasium id, or module:EnvId (ids of earlier releases accepted); None: the algorithm's default
    env_id: str | None = None
    episodes: int = 200  #: total number of episodes (a resumed run continues up to it)
    seed: int = 0  #: seed of every random draw (a resumed run takes the checkpoint's)
    out_dir: Path = Path("runs/train")
    resume: bool = False  #: continue from ``out_dir/checkpoint.npz``
    checkpoint_every: int = 10  #: episodes between checkpoints
    rrd: Path | None = None  #: also write the learning curve to this Rerun file
    #: where the learning curve's recording goes (a file, live viewers, its id); default: ``rrd``
    rerun: RerunSinks | None = None
    hyperparameters: Mapping[str, Any] = field(default_factory=dict)
    #: start mNAC / eNAC from this policy file (same feature grid); ignored on resume
    init_policy: Path | None = None
    force: bool = False  #: replace a finished run in ``out_dir`` (otherwise refused without ``resume``)
    interrupt_hint: str = "continue with --resume"  #: what the Ctrl-C message suggests
    drawer: Any = None  #: draw the figures through this (background.Background: in a worker), else here
    hit_motion_figure: bool = True  #: also draw hit_motion.png (compare --quick leaves it out)
    calibration: Path | None = None  #: train on the calibrated twin (the environment's calibration option)

    def __post_init__(self) -> None:
        config_class(self.algo)
        if self.init_policy is not None and self.algo == "switching":
            raise LearnError("--init-policy applies to --algo mnac and enac")
        for flag, n in (("--episodes", self.episodes), ("--checkpoint-every", self.checkpoint_every)):
            if not 1 <= n <= MAX_EPISODES:
                raise LearnError(f"{flag} must be in [1, {MAX_EPISODES}], got {n}")

    @property
    def environment(self) -> str:
        """The environment id to train on (the algorithm's default when none was given)."""
        return canonical_env_id(self.env_id if self.env_id is not None else DEFAULT_ENVS[self.algo])

    @property
    def checkpoint_path(self) -> Path:
        return Path(self.out_dir) / "checkpoint.npz"


@dataclass(frozen=True)
class TrainingResult:
    """What a run wrote and learned."""

    policy_file: Path
    checkpoint_file: Path
    learning_curve_png: Path
    hit_motion_png: Path | None  #: None when the observation is not (q, qdot) or h is unknown
    rrd: Path | None
    summary: dict[str, Any]  #: the contents of summary.json
    train: TrainResult  #: the final training state and the learned policy
    final_episode: Episode  #: the deterministic episode of the final policy


def _check_paths(run: TrainingRun) -> None:
    """Every output checked before any work (:func:`badminton_twin.outputs.check_outputs`): a
    finished run in ``out_dir`` is refused unless ``resume`` or ``force``; --init-policy is an input."""
    outs = [Output("--out", Path(run.out_dir), "train-run")]
    if run.rrd is not None:
        outs.append(Output("--rrd", Path(run.rrd), "rrd"))
    check_outputs(outs, [("--init-policy", run.init_policy)], force=run.force, resume=run.resume)


def _starting_point(run: TrainingRun, env_id: str) -> tuple[Any, TrainState | None, int]:
    """The algorithm's configuration, the state to continue from (None: a fresh run) and the seed."""

    cfg_cls = config_class(run.algo)
    names = hyperparameter_names(run.algo)
    for key in run.hyperparameters:
        if key not in names:
            raise LearnError(f"{key} does not apply to --algo {run.algo}")
    given = dict(run.hyperparameters)
    check_config_dict(cfg_cls, given, "hyperparameters")
    if not run.resume:
        return cfg_cls(**given), None, run.seed
    ckpt = run.checkpoint_path
    algo = checkpoint_algo(ckpt)
    if algo is not None and algo != run.algo:
        raise LearnError(f"{ckpt} is an {algo} run, not --algo {run.algo}")
    state, meta = (load_switching_checkpoint if run.algo == "switching" else load_checkpoint)(ckpt)
    if meta.get("algo") != run.algo:
        raise LearnError(f"{ckpt} is an {meta.get('algo')} run, not --algo {run.algo}")
    if canonical_env_id(str(meta.get("env_id"))) != env_id:
        raise LearnError(f"{ckpt} was trained on {meta.get('env_id')!r}, not --env {env_id!r}")
    if not isinstance(meta.get("config"), dict):
        raise LearnError(f"{ckpt} has no training configuration")
    config = cfg_cls.from_dict(check_config_dict(cfg_cls, meta["config"], f"checkpoint {ckpt}"))
    for k, v in given.items():
        if getattr(config, k) != v:
            raise LearnError(f"{ckpt} was trained with {k}={getattr(config, k)!r}, got {v!r}")
    seed = meta.get("seed", run.seed)
    if state.episode > run.episodes:
        raise LearnError(f"{ckpt} already has {state.episode} episodes > --episodes {run.episodes}")
    return config, state, seed


def twin_record(env: gym.Env) -> dict[str, str]:
    """What the policy file records of the twin behind ``env`` (nothing when it is not the
    twin): its ``twin_fingerprint``, ``step_backend``, ``motion_backend`` (and ``calibration``)."""
    twin = getattr(env.unwrapped, "twin", None)
    if not callable(getattr(twin, "physics_fingerprint", None)):
        return {}
    from badminton_twin.twin import backends_of  # (the reason: tests/test_structure.py)

    cal = {"calibration": env.unwrapped.calibration} if getattr(env.unwrapped, "calibration", None) else {}
    return {"twin_fingerprint": str(twin.physics_fingerprint()), **backends_of(twin), **cal}


def run_training(run: TrainingRun, *, progress: bool | None = None) -> TrainingResult:
    """Train, checkpoint, and write the policy, figures and summary (see the module docstring).

    ``progress``: show the progress bar on stderr (None: when stderr is a terminal).
    Training events (refused updates, ...) and an interruption are reported on stderr.
    """

    env_id = run.environment
    _check_paths(run)
    config, state, seed = _starting_point(run, env_id)

    env = make_env(env_id, **({} if run.calibration is None else {"calibration": str(run.calibration)}))
    try:
        with exclusive(Path(run.out_dir), "--out"), threadpool_limits(1, "blas"):  # small systems: contention
            return _train_and_write(run, env, env_id, config, state, seed, progress)
    finally:
        env.close()


def _train_and_write(
    run: TrainingRun,
    env: gym.Env,
    env_id: str,
    config: Any,
    state: TrainState | None,
    seed: int,
    progress: bool | None,
) -> TrainingResult:
    import time

    meta = {"config": config.to_dict(), "env_id": env_id, "seed": seed, "control_dt_s": control_period_s(env)}
    meta.update(task_record(env))
    if run.algo != "switching":
        policy0, phi = build_policy(env, config)
        meta["features"] = policy0.features.to_dict()
        if state is None and run.init_policy is not None:
            state = _state_from_policy(run, config, policy0, phi.n_features, seed)
        if run.init_policy is not None:
            meta["init_policy"] = str(run.init_policy)
    if run.algo == "switching":  # its CMA-ES: imported here, so the timed training below holds none of it
        import_cma()
    t0 = time.perf_counter()
    result = _train_with_checkpoints(run, env, config, state, seed, meta, progress)
    wall = time.perf_counter() - t0
    _saver(run.algo)(run.checkpoint_path, result.state, **meta)
    return _write_outputs(run, env, env_id, config, seed, result, wall)


def _state_from_policy(run: TrainingRun, config: Any, policy0: Any, n_value: int, seed: int) -> TrainState:
    """The initial training state with the policy of ``run.init_policy`` (same features, checked)."""
    import numpy as np

    pf = load_policy(Path(run.init_policy))  # type: ignore[arg-type]
    init = pf.policy
    if not isinstance(init, GaussianPolicy):
        raise LearnError(
            f"--init-policy {run.init_policy}: not an RBF policy (mNAC/eNAC), cannot start from it"
        )
    theirs, ours = init.features.to_dict(), policy0.features.to_dict()
    if theirs != ours:
        grid = "x".join(map(str, theirs["n_centres"]))
        raise LearnError(
            f"--init-policy {run.init_policy}: its feature grid ({grid} over {theirs['low']}..{theirs['high']}, "
            f"width {theirs['width_factor']}) is not this run's "
            f"({'x'.join(map(str, ours['n_centres']))} over {ours['low']}..{ours['high']}, width {ours['width_factor']})"
        )
    policy0.theta = init.theta.copy()
    policy0.eta = GaussianPolicy.eta_for_sigma(init.sigma, policy0.sigma_min, policy0.sigma_max)
    n_critic = policy0.n_params + (n_value if run.algo == "mnac" else 1)
    return initial_state(run.algo, policy0, n_critic, config.delta, np.random.default_rng(seed))


def _saver(algo: str) -> Any:

    return save_switching_checkpoint if algo == "switching" else save_checkpoint


def _train_with_checkpoints(
    run: TrainingRun,
    env: gym.Env,
    config: Any,
    state: TrainState | None,
    seed: int,
    meta: dict[str, Any],
    progress: bool | None,
) -> TrainResult:
    """The training loop with a progress bar, periodic checkpoints, and the last complete
    episode saved on Ctrl-C or SIGTERM."""
    import copy
    import signal
    import threading

    from tqdm import tqdm

    train = {"mnac": train_mnac, "enac": train_enac, "switching": train_switching}[run.algo]
    save_checkpoint = _saver(run.algo)
    ckpt_path = run.checkpoint_path
    last_complete: dict[str, Any] = {"state": None}
    bar = tqdm(
        total=run.episodes,
        initial=0 if state is None else state.episode,
        desc=run.algo,
        unit="ep",
        file=sys.stderr,
        disable=(not sys.stderr.isatty()) if progress is None else not progress,
        dynamic_ncols=True,
    )
    n_events = [0 if state is None else len(state.events)]

    def on_episode(st: TrainState, row: dict[str, Any]) -> None:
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
        if st.episode % run.checkpoint_every == 0:
            save_checkpoint(ckpt_path, snap, **meta)

    def on_term(signum, frame):  # a polite kill is handled like Ctrl-C
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()  # signals: main thread only
    old = signal.signal(signal.SIGTERM, on_term) if main_thread else None
    try:
        return train(env, config, run.episodes, seed=seed, state=state, callback=on_episode)
    except KeyboardInterrupt:
        if last_complete["state"] is not None:
            save_checkpoint(ckpt_path, last_complete["state"], **meta)
            _log.warning(
                "training interrupted; episode %d saved to %s (%s)",
                last_complete["state"].episode,
                ckpt_path,
                run.interrupt_hint,
            )
        raise
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)
        bar.close()


def _write_outputs(
    run: TrainingRun,
    env: gym.Env,
    env_id: str,
    config: Any,
    seed: int,
    result: TrainResult,
    wall_s: float,
) -> TrainingResult:
    """Evaluate the final policy deterministically in the training environment; write the
    policy file, the figures, the Rerun file and the summary."""
    import json

    import numpy as np

    out = Path(run.out_dir)
    st, h = result.state, control_period_s(env)
    ev = evaluate_deterministic(env, result.policy, episode_step_limit(env, config.max_episode_steps))
    motion_time = ev.info.get("motion_time_s") if ev.terminated else None
    motion_time = None if motion_time is None else float(motion_time)
    rewards = np.asarray(st.history["total_reward"])
    conv = convergence_episode(rewards)
    policy_path = save_policy(
        out / "policy.json",
        result.policy,
        algorithm=run.algo,
        env_id=env_id,
        **twin_record(env),
        **task_record(env),
        control_dt_s=h,
        episodes=st.episode,
        seed=seed,
        motion_time_s=motion_time,
        deterministic_total_reward=ev.total_reward,
        config=config.to_dict(),
        **({} if run.init_policy is None else {"init_policy": str(run.init_policy)}),
    )
    draw = run.drawer.draw if run.drawer is not None else (lambda fn, *a, **k: fn(*a, **k))
    png, motion_png = out / "learning_curve.png", None
    draw(plot_learning_curve, png, st.history, title=run.algo, converged_episode=conv)
    if run.hit_motion_figure and ev.obs.shape[1] == 2 and h is not None:  # (q, qdot): like Figure 7
        task = getattr(getattr(env.unwrapped, "config", None), "task", None)
        motion_png, v_hit = out / "hit_motion.png", getattr(task, "hit_velocity_rad_s", None)
        draw(plot_hit_motion, motion_png, ev.obs, ev.actions, h, hit_velocity_rad_s=v_hit, title=run.algo)
    sinks = run.rerun if run.rerun is not None else RerunSinks(rrd=None if run.rrd is None else Path(run.rrd))
    if sinks.wanted:
        write_learning_rrd(sinks, st.history, title=run.algo)
    hv = ev.info.get("hit_velocity_rad_s")
    summary = {
        "algo": run.algo,
        "env": env_id,
        "seed": seed,
        "episodes": st.episode,
        "converged_episode": conv,
        "convergence_criterion": CONVERGENCE_CRITERION,
        "final_total_reward": ev.total_reward,
        "last_episode_total_reward": float(rewards[-1]),
        "mean_last10_total_reward": float(rewards[-10:].mean()),
        "motion_time_s": motion_time,
        "hit_velocity_rad_s": None if hv is None else float(hv),
        "peak_velocity_rad_s": float(ev.obs[:, 1].max()) if ev.obs.shape[1] > 1 else None,
        "target_reached": bool(ev.info.get("target_reached", False)),
        "sigma_final": getattr(result.policy, "sigma", None),
        "init_policy": None if run.init_policy is None else str(run.init_policy),
        "actor_updates": int(sum(st.history["actor_updated"])),
        "events": len(st.events),
        "wall_s": wall_s,
        "policy_file": str(policy_path),
        "checkpoint_file": str(run.checkpoint_path),
        "learning_curve_png": str(png),
        "rrd": None if run.rrd is None else str(run.rrd),
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    return TrainingResult(
        policy_file=policy_path,
        checkpoint_file=run.checkpoint_path,
        learning_curve_png=png,
        hit_motion_png=motion_png,
        rrd=None if run.rrd is None else Path(run.rrd),
        summary=summary,
        train=result,
        final_episode=ev,
    )
