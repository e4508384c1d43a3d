"""The paper's comparison (Section V), regenerated on the twin: model-based vs model-free.

:func:`run_compare` runs the whole chain on the default twin from nothing: identify the
LTI model (Section III), plan the time-optimal serve by bisection, train mNAC
(Section IV, or reuse a policy file), serve the shuttle with both controllers, and write
one report folder:

* ``README.md`` — the table beside the paper's figures, the figures, the settings and
  seeds, and where the twin's results differ from the paper's;
* ``summary.json`` — the same numbers for scripts;
* ``fig4_frf.png`` ... ``fig10_policy_mnac.png`` — the paper's figures; ``fig_motion_mpc.png``
  the MPC's motion and ``fig_motions.png`` every motion in one figure;
* ``serves.rrd`` — every serve in one Rerun recording (``/serves/plan``, ``/serves/plan_paper``,
  ``/serves/mnac``, ``/serves/mpc``, ``/serves/vision`` with the camera's view);
* ``model.json``, ``plan.json``, ``plan_paper.json``, ``train/`` — the identified model, the
  plans, the training run.

The columns are the default plan (Coulomb offset, racket head at rest), the paper's
problem (3) as stated (:func:`plan_paper`), mNAC, the MPC serve (beyond the paper) and the
MPC aimed and timed by the stereo camera ("vision", ``sensing = "vision"``: docs/vision.md).

Every number in the report comes from the run, except the paper's, which are labelled. The
training is a :func:`badminton_twin.training.run_training` call; both controllers come from
the registry (:func:`badminton_twin.controllers.build_controller`), the plan's from the
``plan.json`` just written; the report's text is :mod:`badminton_twin.reports.compare_report`'s.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.background import Background
from badminton_twin.control.calibration_file import load_calibration
from badminton_twin.control.identify import IdentifyConfig, identify_twin
from badminton_twin.control.lti import save_model_file
from badminton_twin.control.plan_file import save_profile
from badminton_twin.control.planner import plan_paper, plan_time_optimal
from badminton_twin.control.twin_plan import spec_for_task
from badminton_twin.controllers import build_controller
from badminton_twin.learn import load_policy
from badminton_twin.open_question import (
    add_to_report,
    serve_policy_column,
    switching_curve,
)
from badminton_twin.reports import compare_figures as figs
from badminton_twin.reports.compare_report import (
    COLUMNS,
    PAPER,
    markdown_table,
    table_row,
    write_readme,
    write_summary,
)
from badminton_twin.reports.video import check_video_possible, render_side_by_side_video
from badminton_twin.training import TrainingRun, run_training
from badminton_twin.twin import (
    ServeConfig,
    ServeRunner,
    Twin,
    TwinError,
    backends_of,
    bang_bang_double_integrator,
)

__all__ = ["COLUMNS", "PAPER", "CompareConfig", "markdown_table", "run_compare"]


@dataclass(frozen=True)
class CompareConfig:
    """Settings of a comparison run."""

    out_dir: Path = Path("runs/compare")
    seed: int = 0  #: seeds the identification excitation and the training
    episodes: int = 200  #: mNAC training episodes [paper: about 200]
    policy_file: Path | None = None  #: reuse this policy instead of training
    plan_ts_s: float = 0.001  #: planner sampling time
    video: bool = False  #: also film every serve side by side (serves.mp4; needs GL and the [video] extra)
    switching_episodes: int = 200  #: the switching learner's episodes (open_question.SWITCHING_EPISODES)
    #: mNAC's episodes on the time-optimal task (the open question); None: ``switching_episodes``
    mnac_min_episodes: int | None = None
    verdicts: bool = True  #: give every column a shortened validation verdict (open_question.verdict)
    parallel_figures: bool = True  #: the side jobs in two worker processes (badminton/background.py)
    #: the training runs' own hit_motion.png (train/, switching/); the report's Figure 7 is the served motion
    hit_motion_figures: bool = True
    #: the optimum of eq. (9) in the open question's section (open_question.reward_optimum_summary)
    reward_optimum: bool = True
    #: every figure; False (``--quick``): not those of ``compare_figures.QUICK_LEFT_OUT``
    all_figures: bool = True
    #: run the whole chain on the calibrated twin of this file (``badminton calibrate --out``)
    calibration: Path | None = None


#: The steps :func:`run_compare` shows progress for (each takes about a second or more). The
#: model-free learners of the open question train in the background workers from the start
#: (their steps here wait for them); mNAC trains here, with its own bar.
STEPS = (
    "identify",
    "plan",
    "serve model-based",
    "train mNAC",
    "train switching (worker)",
    "train mNAC time-optimal (worker)",
    "serve model-free",
    "verdicts",
    "figures, recording",
)
#: Jobs of the report's worker processes (badminton/background.py), named so that this process
#: never imports matplotlib, rerun or cvxpy for them.
_FIGURES = "badminton_twin.reports.compare_figures"
_RECORD = "badminton_twin.reports.recording:record_serves"
_OPTIMUM = "badminton_twin.open_question:reward_optimum_summary"
_SWITCHING = "badminton_twin.open_question:train_switching_column"
_MNAC_MIN = "badminton_twin.open_question:mnac_min_column"


class _Steps:
    """One bar over :data:`STEPS` on stderr (tqdm): :meth:`step` ends the step before and names
    the next; :meth:`wait` shows the seconds spent waiting for a worker's job."""

    def __init__(self, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=len(STEPS), desc="compare", unit="step", file=sys.stderr, disable=not enabled)
        self.started = False
        self.name = ""

    def step(self, name: str) -> None:
        if self.started:
            self.bar.update(1)
        self.started = True
        self.name = name
        self.bar.set_postfix_str(name)

    def wait(self, fut: Any) -> Any:
        """``fut.result()``, the bar's postfix counting the seconds meanwhile."""
        import time

        t0 = time.monotonic()
        while True:
            try:
                return fut.result(timeout=0.5)
            except TimeoutError:
                self.bar.set_postfix_str(f"{self.name}: {time.monotonic() - t0:.0f} s")

    def close(self) -> None:
        self.bar.update(self.bar.total - self.bar.n)
        self.bar.close()


def run_compare(config: CompareConfig, *, progress: bool = False) -> dict[str, Any]:
    """Run the chain and write the report folder; returns the summary (also in summary.json).

    The columns (:data:`badminton_twin.reports.compare_report.COLUMNS`): the default plan, the
    paper's problem (3) (:func:`plan_paper`), mNAC, and the MPC serve (beyond the paper),
    each built by the registry and served once on the nominal twin. ``progress``: a bar
    over :data:`STEPS` on stderr. The model-free learners of the open question, the figures,
    the recording and the eq. (9) optimum run in two worker processes while the chain goes
    on (``config.parallel_figures``); the report is complete when this returns."""
    from threadpoolctl import threadpool_limits

    steps = _Steps(progress)
    try:  # one BLAS thread: the learners' systems are small, and the cores are taken
        with threadpool_limits(1, "blas"), Background(parallel=config.parallel_figures) as drawer:
            summary, copies = _chain(config, steps, drawer, progress)
        for src, dst in copies:  # figures the worker drew elsewhere (the training's own)
            shutil.copyfile(src, dst)
        return summary
    finally:
        steps.close()


def _chain(
    config: CompareConfig, steps: _Steps, drawer: Any, progress: bool
) -> tuple[dict[str, Any], list[tuple[Path, Path]]]:

    if config.episodes < 1:
        raise TwinError(f"--episodes must be >= 1, got {config.episodes}")
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cal = None if config.calibration is None else load_calibration(config.calibration)
    twin = Twin() if cal is None else cal.twin()  # (warns when fitted on other physics)
    if config.video:  # refused now, not after the whole chain: no GL, no video extra
        check_video_possible(twin)
    runner = ServeRunner(twin, ServeConfig(drive_delay_s=0.0 if cal is None else cal.drive_delay_s))
    task = runner.config.task
    rng = np.random.default_rng(config.seed)
    # the paper's mNAC on the time-optimal task (the open question): it needs nothing of what
    # follows, so the first worker trains it from the start
    mm_episodes = config.switching_episodes if config.mnac_min_episodes is None else config.mnac_min_episodes
    mnac_min = drawer.submit_on(0, _MNAC_MIN, out / "mnac_min", config.seed, mm_episodes, config.calibration)
    drawer.submit_on(0, f"{_FIGURES}:warm_up")  # while identification goes on here (--quick)
    # the model-free time-optimal learner (open_question.py) in the second worker, from the
    # start too: it needs nothing of the chain either (and the chain imports no scipy.signal
    # or scipy.stats any more for a later fork to share)
    switching = drawer.submit_on(
        1,
        _SWITCHING,
        out / "switching",
        config.seed,
        config.switching_episodes,
        calibration=config.calibration,
        hit_motion_figure=config.hit_motion_figures,
    )

    # 1. identification (Section III, Figure 4)
    steps.step("identify")
    ident = identify_twin(twin, IdentifyConfig(), rng)
    save_model_file(ident.model, out / "model.json")
    # then the eq. (9) optimum in the second worker (it imports scipy.signal and cvxpy there)
    optimum = drawer.submit_on(1, _OPTIMUM, ident.model, task) if config.reward_optimum else None
    drawer.submit_on(  # Figure 4 in the second worker: its learner ends first (matplotlib came with cma);
        1,  # the first imports matplotlib after its own learner (warm_up)
        "badminton_twin.reports.model_figures:frf_figure",
        ident.frf.frequency_hz,
        ident.frf.g,
        ident.frf.coherence_rq,
        ident.model,
        out / "fig4_frf.png",
        band_hz=ident.fit.band_hz,
        title="FRF from u to q (Figure 4): measured dashed, identified model solid"
        + ("\n(friction pole corrected)" if ident.model.friction is not None else ""),
    )

    # 2. the time-optimal plans: the default one and the paper's problem (3), from their files
    steps.step("plan")
    spec = spec_for_task(task, twin, ts_s=config.plan_ts_s)
    plans = {"plan": plan_time_optimal(ident.model, spec), "plan_paper": plan_paper(ident.model, spec)}
    ctrls: dict[str, Any] = {}
    for key, plan_result in plans.items():
        save_profile(
            plan_result,
            out / f"{key}.json",
            model_source=str(out / "model.json"),
            twin_fingerprint=twin.physics_fingerprint(),
            backends=backends_of(twin),
            calibration=None if cal is None else cal.record(),  # the plan leads by the dead time
        )
        ctrls[key] = build_controller("plan", twin, task, file=out / f"{key}.json")
    plan = plans["plan"]
    # the MPC serve on the model just identified (beyond the paper), and the same MPC aimed
    # and timed by the stereo camera instead of the drop sensor's clock (docs/vision.md)
    ctrls["mpc"] = build_controller("mpc", twin, task, file=out / "model.json")
    ctrls["vision"] = build_controller(
        "mpc", twin, task, file=out / "model.json", options={"sensing": "vision"}
    )
    steps.step("serve model-based")
    serves = {key: runner.run(c, np.random.default_rng(config.seed)) for key, c in ctrls.items()}
    left_out = () if config.all_figures else figs.QUICK_LEFT_OUT
    figures = figs.draw_model_based(drawer, out, twin, task, plan, serves, ctrls["mpc"], left_out)

    # 3. mNAC (Algorithm 1; Figure 6) or a given policy
    steps.step("train mNAC")
    train_summary = None if config.policy_file is not None else _train(config, out, progress, drawer)
    copies = (
        []
        if train_summary is None
        else [(out / "train" / "learning_curve.png", out / "fig6_learning_curve.png")]
    )
    policy_path = out / "train" / "policy.json" if train_summary is not None else Path(config.policy_file)
    ctrls["mnac"] = build_controller("policy", twin, task, file=policy_path)
    ctrls["mnac"].name = "mnac"

    # 4. the model-free time-optimal learner and mNAC on the same task (the open question)
    steps.step("train switching (worker)")
    sw_summary = steps.wait(switching)
    ctrls["switching"] = build_controller("policy", twin, task, file=Path(sw_summary["policy_file"]))
    ctrls["switching"].name = "switching"
    steps.step("train mNAC time-optimal (worker)")
    mm_summary = steps.wait(mnac_min)
    steps.step("serve model-free")
    for key in ("mnac", "switching"):
        serves[key] = runner.run(ctrls[key], np.random.default_rng(config.seed))
    order = [c.key for c in COLUMNS if c.key in ctrls]  # the table's
    ctrls, serves = {k: ctrls[k] for k in order}, {k: serves[k] for k in order}
    _mm_ctrl, mm_score = serve_policy_column(
        twin, task, Path(mm_summary["policy_file"]), config.seed, runner.config
    )

    # 5. figures 7, 8, 10 and every motion in one figure (drawn by the workers)
    mnac_policy = load_policy(policy_path).policy
    figures += figs.draw_model_free(
        drawer, out, task, twin.drive_limit_v, serves, ctrls["mnac"], mnac_policy, left_out
    )

    # 6. one Rerun recording with every serve: here, at the end (this process is idle then,
    # while the workers draw the figures)
    record = (out / "serves.rrd", twin, list(serves.items()))
    vision_log = {"vision": ctrls["vision"].vision_log()}
    video_note = _video(out, twin, serves) if config.video else None

    # 7. the table and the report
    scores = {key: r.score.to_dict() for key, r in serves.items()}
    rows = {key: table_row(sc) for key, sc in scores.items()}
    if train_summary is not None:
        rows["mnac"].update(
            learning_episodes=train_summary["episodes"], converged_episode=train_summary["converged_episode"]
        )
    else:
        rows["mnac"].update(learning_episodes=None, converged_episode=None)
    rows["switching"].update(
        learning_episodes=sw_summary["episodes"], converged_episode=sw_summary["converged_episode"]
    )
    figures += ["fig4_frf.png"] + [dst.name for _, dst in copies]
    summary = write_summary(
        config, out, policy_path, rows, plans, ident, train_summary, scores, ctrls["mpc"], sorted(figures)
    )
    if video_note is not None:
        summary["video"] = video_note
    summary["calibration"] = None if cal is None else cal.record()  # the twin every column ran on
    rigid = bang_bang_double_integrator(
        twin.nominal_acceleration_rad_s2(),
        task.start_angle_rad,
        task.start_velocity_rad_s,
        task.hit_angle_rad,
        task.hit_velocity_rad_s,
    )
    write_readme(
        out,
        config,
        rows,
        plans,
        ident,
        train_summary,
        scores,
        rigid.motion_time_s,
        ctrls["mpc"],
        accel_rad_s2=twin.nominal_acceleration_rad_s2(),
        drawn=figures,
    )
    # 8. the paper's open question: every column's verdict, the eq. (9) optimum (open_question.py)

    files = {
        "plan": ("plan", out / "plan.json"),
        "mnac": ("policy", policy_path),
        "mpc": ("mpc", out / "model.json"),
    }
    files["switching"] = ("policy", Path(sw_summary["policy_file"]))
    columns = {k: (*files[k], scores[k], rows[k].get("learning_episodes")) for k in files}
    columns["mnac_min"] = ("policy", Path(mm_summary["policy_file"]), mm_score, mm_summary["episodes"])
    curves = {
        "switching": switching_curve(out / "switching", task.hit_velocity_rad_s),
        "mnac_min": mm_summary["curve"],
    }
    if config.verdicts:
        steps.step("verdicts")
    summary = add_to_report(
        out,
        summary,
        optimum=optimum,
        task=task,
        columns=columns,
        verdicts=config.verdicts,
        curves=curves,
        calibration=cal,
    )
    steps.step("figures, recording")
    drawer.run_here(_RECORD, *record, task=task, vision=vision_log)
    return summary, copies


def _train(config: CompareConfig, out: Path, progress: bool, drawer: Any) -> dict[str, Any]:
    """Train mNAC with the paper's settings into ``out/train`` (from scratch); its summary."""

    train_dir = out / "train"
    if train_dir.exists():
        shutil.rmtree(train_dir)
    run = TrainingRun(
        algo="mnac",
        episodes=config.episodes,
        seed=config.seed,
        out_dir=train_dir,
        interrupt_hint="badminton compare trains afresh when run again",
        drawer=drawer,
        calibration=config.calibration,
        hit_motion_figure=config.hit_motion_figures,
    )
    return run_training(run, progress=progress).summary


def _video(out: Path, twin: Any, serves: dict[str, Any]) -> str:
    """``serves.mp4``: every serve side by side, aligned at t_h. A failed video (the writer's
    failure, a full disk) fails the run: the report folder is not made (it is built under a
    temporary name, badminton_twin.atomic.atomic_folder), the command exits 2 in one line."""

    res = render_side_by_side_video(out / "serves.mp4", twin, {k: r.trace for k, r in serves.items()})
    return f"{res.path.name}: every serve side by side, aligned at t_h ({res.frames} frames)"
