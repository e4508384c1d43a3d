"""The paper's open question in ``badminton compare``: a model-free learner at the time optimum.

The paper ends with its model-free learner at 0.28 s against the plan's 0.21 s and proposes
a time-penalised reward, two-step learning and saturated actions. ``compare`` answers it
with one more column, the switching learner (``badminton train --algo switching`` on
``BadmintonHitMinTime-v0``: a switching-curve policy whose structure is Pontryagin's single
switch, three parameters searched by CMA-ES on episode returns, no model), and with the
optimum of eq. (9) itself on the identified model's rigid part
(:mod:`badminton_twin.control.reward_optimum`), which shows how far mNAC is from the best
any policy can do under the paper's reward.

A last column is the paper's own learner, mNAC with the paper's settings, on the same
time-optimal task (``mnac_min``, :func:`mnac_min_column`): its episodes perturbed as the
switching learner's exploring ones (:mod:`badminton_twin.learn.perturbed_env`), the same
200 episodes. Beside T and the verdict, every learner gets its episodes to within 5 % of
T* (with |hit velocity error| <= 0.3 rad/s): switching from its run's learned policies (each an
episode of the run), mNAC from its deterministic policy measured every 10 episodes.

Each column gets a validation verdict from a shortened ``badminton validate`` (every sweep,
``VERDICT_SERVES`` combined serves instead of 300, two workers) so that compare stays at
seconds; ``badminton validate`` gives the full one.
"""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from badminton_twin.atomic import write_text_atomic
from badminton_twin.controllers import build_controller
from badminton_twin.controllers import kind as controller_kind
from badminton_twin.learn import (
    MNACConfig,
    evaluate_deterministic,
    load_policy,
    load_switching_checkpoint,
    make_env,
    save_policy,
    train_mnac,
)
from badminton_twin.learn.actor import build_policy
from badminton_twin.learn.perturbed_env import with_switching_perturbations
from badminton_twin.learn.policy_io import task_record
from badminton_twin.reports.compare_report import COLUMNS
from badminton_twin.study import ControllerSpec
from badminton_twin.training import TrainingRun, run_training
from badminton_twin.twin import ServeRunner, TwinError
from badminton_twin.validation import ValidationSettings, validate_controller

#: Combined-mismatch serves of compare's verdicts (``badminton validate``: 300).
VERDICT_SERVES = 100
SWITCHING_EPISODES = 200
MNAC_MIN_EPISODES = 200
MIN_TIME_ENV = "badminton_twin.twin:BadmintonHitMinTime-v0"
BAND, V_BAND = 0.05, 0.3  #: "within 5 % of T*" with |hit velocity error| <= 0.3 rad/s


def first_in_band(episodes: list[int], T: list[float], v_err: list[float], t_star: float) -> int | None:
    """The first of ``episodes`` whose policy is within 5 % of ``t_star`` and hits within 0.3 rad/s."""
    for e, t, dv in zip(episodes, T, v_err, strict=True):
        if math.isfinite(t) and t <= (1 + BAND) * t_star and abs(dv) <= V_BAND:
            return e
    return None


def switching_curve(out: Path, hit_velocity: float) -> tuple[list[int], list[float], list[float]]:
    """(episode, T, hit velocity error) of each learned policy of the switching run in ``out``."""

    st, _meta = load_switching_checkpoint(out / "checkpoint.npz")
    h = st.history
    means = [k for k, kind in enumerate(st.kinds) if kind == 1.0]
    return (
        [k + 1 for k in means],
        [h["motion_time_s"][k] for k in means],
        [h["hit_velocity_rad_s"][k] - hit_velocity for k in means],
    )


def mnac_min_column(
    out: Path, seed: int, episodes: int = MNAC_MIN_EPISODES, calibration: Path | None = None
) -> dict[str, Any]:
    """mNAC (the paper's settings) on the time-optimal task, its episodes perturbed as the
    switching learner's; its policy file in ``out`` and its learning curve (every 10 episodes).
    ``calibration``: on the calibrated twin of that file (the environment's option)."""

    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cal = {} if calibration is None else {"calibration": str(calibration)}
    env = with_switching_perturbations(make_env(MIN_TIME_ENV, **cal))
    probe = make_env(MIN_TIME_ENV, **cal)
    curve: tuple[list[int], list[float], list[float]] = ([], [], [])

    def measure(st: Any, row: dict[str, Any]) -> None:
        if st.episode % 10 == 0:
            pol = row_policy(st)
            info = evaluate_deterministic(probe, pol, 300).info
            curve[0].append(st.episode)
            curve[1].append(info.get("motion_time_s", math.nan) if info.get("target_reached") else math.nan)
            curve[2].append(info.get("hit_velocity_error_rad_s", math.nan))

    template, _phi = build_policy(env, MNACConfig())

    def row_policy(st: Any) -> Any:
        template.theta, template.eta = st.theta.copy(), st.eta
        return template

    with threadpool_limits(1, "blas"):  # its 200 x 200 critic: an order of magnitude faster on one thread
        res = train_mnac(env, MNACConfig(), episodes, seed=seed, callback=measure)
    final = evaluate_deterministic(probe, res.policy, 300).info
    T = final.get("motion_time_s") if final.get("target_reached") else None
    path = save_policy(
        out / "policy.json",
        res.policy,
        control_dt_s=0.01,
        algorithm="mnac",
        env_id=MIN_TIME_ENV,
        **task_record(env),
        motion_time_s=T,
    )
    env.close()
    probe.close()
    return {"policy_file": str(path), "episodes": episodes, "curve": curve}


def train_switching_column(
    out: Path,
    seed: int,
    episodes: int = SWITCHING_EPISODES,
    *,
    progress: bool = False,
    drawer: Any = None,
    calibration: Path | None = None,
    hit_motion_figure: bool = True,
) -> dict[str, Any]:
    """Train the switching learner into ``out`` (from scratch) on the time-optimal task; its
    summary. ``drawer``: draws its figures (badminton/background.py), else drawn here (as in
    ``compare``, which runs this in a worker process). ``calibration``: on the calibrated twin
    of that file. ``hit_motion_figure``: also draw its hit_motion.png."""

    if out.exists():
        shutil.rmtree(out)
    run = TrainingRun(
        algo="switching",
        episodes=episodes,
        seed=seed,
        out_dir=out,
        drawer=drawer,
        calibration=calibration,
        hit_motion_figure=hit_motion_figure,
    )
    return run_training(run, progress=progress).summary


def serve_policy_column(
    twin: Any, task: Any, file: Path, seed: int, config: Any = None
) -> tuple[Any, dict[str, Any]]:
    """(controller or None, serve score) of a policy file; a policy too slow to be scheduled
    (or that never hits) cannot serve: its score says why, with the motion time it learned.
    ``config``: the ServeConfig (default: the nominal serve)."""

    try:
        ctrl = build_controller("policy", twin, task, file=file)
        score = ServeRunner(twin, config).run(ctrl, np.random.default_rng(seed)).score.to_dict()
    except (TwinError, ValueError) as exc:
        T = load_policy(file).motion_time_s
        return None, {"intercepted": False, "unservable": str(exc), "motion_time_s": T}
    return ctrl, score


def verdict(label: str, kind: str, file: Path | None, calibration: Any = None) -> dict[str, Any]:
    """A shortened validation of one controller: passed, the success rate, the failed checks.
    ``calibration`` (a loaded calibration file): validated around the calibrated twin, the
    stated mismatch (``validate --calibration FILE``)."""

    spec = ControllerSpec(label, kind, None if file is None else str(file))
    settings = ValidationSettings(random_serves=VERDICT_SERVES)
    if calibration is not None:
        from badminton_twin.validation.calibrated import CalibratedMismatch

        settings = replace(settings, calibrated=CalibratedMismatch.of(calibration, "stated"))
    rep = validate_controller(spec, settings, workers=2, keep_worst=False)
    return {
        "passed": rep.passed,
        "success_rate": rep.success_rate,
        "serves": rep.n_serves,
        "failed_checks": [c.name for c in rep.checks if not c.passed],
    }


def reward_optimum_summary(model: Any, task: Any) -> dict[str, Any]:
    """The eq. (9) optimum on ``model``'s rigid-body-plus-friction part (see control/reward_optimum)."""
    from badminton_twin.control.reward_optimum import reward_optimum  # scipy: in compare's worker process

    return reward_optimum(model, task).summary()


def _cell(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if fmt == "yn":
        return "yes" if v else "no"
    return format(v, fmt)


def section(
    columns: dict[str, dict[str, Any]],
    optimum: dict[str, Any] | None,
    t_star_s: float,
    mnac_eq9_total: float | None,
    validated: bool = True,
) -> str:
    """The README section "the paper's open question". ``columns``: label -> {score (serve
    score dict), episodes, verdict (from :func:`verdict`)}."""
    labels = list(columns)
    lines = [
        "## The paper's open question",
        "",
        "The paper's model-free learner needs 0.28 s where the model-based plan needs 0.21 s; it proposes a "
        "time-penalised reward, two-step learning and saturated actions. Here the switching learner "
        "(`badminton train --algo switching`) learns on the time-optimal task `BadmintonHitMinTime-v0` "
        "(-10 per 10 ms step, -100 (qdot_hit - 3)^2 at the hit, -500 on a buffer or time-out, -0.2 u^2). "
        "Its policy has the structure of Pontryagin's single switch (full drive to a braking curve, then "
        "along it): prior knowledge of the solution's form, though no model; its three parameters are "
        "searched by CMA-ES on episode returns alone, every rollout counted as an episode.",
        "",
        "| | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]
    rows = (
        ("motion time T [s]", lambda c: _cell(c["score"].get("motion_time_s"), ".4f")),
        ("T / T*", lambda c: _cell((c["score"].get("motion_time_s") or math.nan) / t_star_s, ".3f")),
        (
            "hit velocity error (at q = 0) [rad/s]",
            lambda c: _cell(c["score"].get("hit_velocity_error_rad_s"), "+.3f"),
        ),
        ("contact time error [s]", lambda c: _cell(c["score"].get("contact_time_error_s"), "+.4f")),
        (
            "contact offset from the sweet spot [m]",
            lambda c: _cell(c["score"].get("contact_offset_m"), ".4f"),
        ),
        ("intercepted", lambda c: _cell(c["score"].get("intercepted"), "yn")),
        ("learning episodes", lambda c: _cell(c.get("episodes"), "d")),
        ("episodes to within 5 % of T*", lambda c: _cell(c.get("to_band"), "d")),
        (
            "validation verdict",
            lambda c: "-" if c["verdict"] is None else "pass" if c["verdict"]["passed"] else "FAIL",
        ),
        (
            "combined success rate",
            lambda c: "-" if c["verdict"] is None else _cell(c["verdict"]["success_rate"], ".3f"),
        ),
    )
    for name, get in rows:
        lines.append(f"| {name} | " + " | ".join(get(columns[k]) for k in labels) + " |")
    lines += [
        "",
        f"T* = {t_star_s:.4f} s is the plan's motion time. Verdicts: every sweep of `badminton validate` "
        f"and {VERDICT_SERVES} combined-mismatch serves (the full check: `badminton validate`, 300)."
        if validated
        else f"T* = {t_star_s:.4f} s is the plan's motion time. No verdicts: a quick run (`--quick`) "
        "validates no column; `badminton compare` without it does, `badminton validate` in full.",
    ]
    for k in labels if validated else ():
        if columns[k]["verdict"] is None:
            lines.append(
                f"{k}: no verdict here (its solve every period makes it slow): `badminton validate --controller mpc`."
            )
            continue
        failed = columns[k]["verdict"]["failed_checks"]
        if failed:
            lines.append(f"{k} fails: {'; '.join(failed)}.")
    if optimum is None:  # --quick
        lines += [
            "",
            "**The optimum of eq. (9)**: not computed in a quick run (`--quick`); `badminton compare` does.",
        ]
        return "\n".join(lines) + "\n"
    gap = (
        ""
        if mnac_eq9_total is None
        else (
            f" mNAC after its episodes: {mnac_eq9_total:.1f}, {mnac_eq9_total - optimum['total_reward']:+.1f} from it "
            "(1000 episodes get within a few points: `python scripts/bench_model_free.py`)."
        )
    )
    lines += [
        "",
        "**The optimum of eq. (9)** (`control/reward_optimum.py`: the rigid-body-plus-friction part of the "
        f"identified model, h = 0.01 s, gamma = 0.95): T = {optimum['motion_time_s']:.4f} s, total reward "
        f"{optimum['total_reward']:.1f}, peak qdot {optimum['peak_velocity_rad_s']:.2f} rad/s (no overshoot): "
        "the paper's reward itself asks for the slow motion, so no learner maximizing it can be time-optimal."
        + gap,
    ]
    return "\n".join(lines) + "\n"


def add_to_report(
    out: Path,
    summary: dict[str, Any],
    *,
    optimum: Any,
    task: Any,
    columns: dict[str, tuple[str, Path | None, dict[str, Any], int | None]],
    verdicts: bool = True,
    curves: dict[str, tuple[list[int], list[float], list[float]]] | None = None,
    calibration: Any = None,
) -> dict[str, Any]:
    """Give every column a verdict, append the section to ``out/README.md`` and the numbers
    to ``out/summary.json`` (and ``summary``).

    ``columns``: key -> (controller kind, file, serve score dict, learning episodes) of the
    controllers compare served (the table's keys: plan, mnac, mpc, switching; the first is
    the plan, whose motion time is T*). ``optimum``: the future of :func:`reward_optimum_summary`
    (computed meanwhile, badminton/background.py). ``verdicts=False`` (``compare --quick``): no
    column is validated; the section says so. ``curves``: key -> (episodes, T, hit velocity
    error) of the learned policies, for the episodes to within 5 % of T*. ``calibration``: the
    verdicts validate around the calibrated twin of that (loaded) file.
    """
    import json

    headers = {c.key: c.header for c in COLUMNS}
    t_star = float(columns[next(iter(columns))][2]["motion_time_s"])
    table = {}
    for key, (kind, file, sc, n) in columns.items():
        v: dict[str, Any] | None = None
        if "unservable" in sc:  # its serve cannot run: that is its verdict
            v = {"passed": False, "success_rate": None, "failed_checks": [sc["unservable"]]}
        elif verdicts and not controller_kind(kind).slow:
            v = verdict(key, kind, file, calibration)
        curve = (curves or {}).get(key)
        to_band = None if curve is None else first_in_band(*curve, t_star)
        table[headers.get(key, key)] = {"score": sc, "episodes": n, "verdict": v, "to_band": to_band}
    optimum = None if optimum is None else optimum.result()  # reward_optimum_summary(model, task), meanwhile
    mnac = columns.get("mnac")
    mnac_total = None if mnac is None else mnac[2].get("total_reward")
    text = section(table, optimum, t_star, mnac_total, validated=verdicts)
    readme = out / "README.md"
    write_text_atomic(readme, (readme.read_text() if readme.exists() else "") + "\n" + text)
    summary["open_question"] = {
        "t_star_s": t_star,
        "columns": {
            k: {
                "motion_time_s": v["score"].get("motion_time_s"),
                "episodes": v["episodes"],
                "episodes_to_5pct": v["to_band"],
                **(v["verdict"] or {}),
            }
            for k, v in table.items()
        },
        "reward_optimum": optimum,
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    return summary
