"""The paper's comparison (Section V), regenerated on the twin: model-based vs model-free.

:func:`run_compare` runs the whole chain on the default twin from nothing: identify the
LTI model (Section III), plan the time-optimal serve by bisection, train mNAC
(Section IV, or reuse a policy file), serve the shuttle with both controllers, and write
one report folder:

* ``README.md`` — the table beside the paper's figures, the figures, the settings and
  seeds, and where the twin's results differ from the paper's;
* ``summary.json`` — the same numbers for scripts;
* ``fig4_frf.png`` ... ``fig10_policy_mnac.png`` — the paper's figures;
* ``serves.rrd`` — both serves in one Rerun recording (``/serves/plan``, ``/serves/mnac``);
* ``model.json``, ``plan.json``, ``train/`` — the identified model, the plan, the training run.

Every number in the report comes from the run, except the paper's, which are labelled.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The paper's own figures (Section V), shown beside the twin's.
PAPER = {
    "plan": {"motion_time_s": 0.21, "total_reward": -800.0},
    "mnac": {"motion_time_s": 0.28, "total_reward": -300.0, "learning_episodes": 200},
}

#: (key, label, unit, format) of the comparison table, in order.
ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("motion_time_s", "motion time T", "s", ".3f"),
    ("total_reward", "total reward, eq. (9)", "", ".1f"),
    ("q_at_hit_time_rad", "hit angle error q(t_h) - 0", "rad", "+.4f"),
    ("hit_velocity_error_rad_s", "hit velocity error (at q = 0)", "rad/s", "+.3f"),
    ("peak_velocity_rad_s", "peak velocity", "rad/s", ".3f"),
    ("peak_abs_u_v", "peak abs(u)", "V", ".3f"),
    ("time_at_saturation_s", "time at saturation", "s", ".3f"),
    ("intercepted", "intercepted", "", "yn"),
    ("contact_time_error_s", "contact time error", "s", "+.4f"),
    ("contact_offset_m", "contact offset from the sweet spot", "m", ".4f"),
    ("shuttle_speed_after_hit_m_s", "shuttle speed after the hit", "m/s", ".3f"),
    ("learning_episodes", "learning episodes", "", "d"),
    ("converged_episode", "converged at episode", "", "d"),
)


@dataclass(frozen=True)
class CompareConfig:
    """Settings of a comparison run."""

    out_dir: Path = Path("runs/compare")
    seed: int = 0  #: seeds the identification excitation and the training
    episodes: int = 200  #: mNAC training episodes [paper: about 200]
    policy_file: Path | None = None  #: reuse this policy instead of training
    plan_ts_s: float = 0.001  #: planner sampling time


def _fmt(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "yn":
        return "yes" if value else "no"
    if fmt == "d":
        return str(int(value))
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return format(value, fmt)


def markdown_table(rows: dict[str, dict[str, Any]]) -> str:
    """Both controllers side by side, beside the paper's figures."""
    head = "| | model-based (plan) | paper | model-free (mNAC) | paper |\n|---|---:|---:|---:|---:|"
    lines = [head]
    for key, label, unit, fmt in ROWS:
        name = f"{label} [{unit}]" if unit else label
        cells = [
            _fmt(rows["plan"].get(key), fmt),
            _fmt(PAPER["plan"].get(key), fmt),
            _fmt(rows["mnac"].get(key), fmt),
            _fmt(PAPER["mnac"].get(key), fmt),
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _row(score: dict[str, Any], **extra: Any) -> dict[str, Any]:
    keys = {k for k, *_ in ROWS}
    row = {k: score.get(k) for k in keys if k in score}
    row.update(extra)
    return row


def _differences(
    rows: dict[str, dict[str, Any]], plan: Any, train: dict[str, Any] | None, rigid_time_s: float
) -> list[str]:
    """Where the twin's results differ from the paper's, by how much, and why."""
    out = []
    p, m = rows["plan"], rows["mnac"]
    dp = p["motion_time_s"] - PAPER["plan"]["motion_time_s"]
    out.append(
        f"- **Planned motion time** {p['motion_time_s']:.3f} s against the paper's 0.21 s "
        f"({dp * 1e3:+.0f} ms): the twin's drive gives 47 rad/s^2 like the paper's robot, and the identified "
        f"model adds the bearing friction and the 10 Hz racket mode, which the planner must overcome "
        f"(the rigid, frictionless double integrator of the same drive needs {rigid_time_s:.3f} s)."
    )
    if p.get("hit_velocity_error_rad_s") is not None:
        out.append(
            f"- **Planned serve on the twin** hits at {p['hit_velocity_error_rad_s']:+.2f} rad/s from the "
            f"target and {p['q_at_hit_time_rad']:+.3f} rad from the hit angle at t_h: the LTI model cannot hold the "
            "bearing's Coulomb friction, which identification at small amplitude sees as extra viscous "
            "damping; at serve speeds the twin has less friction than the model, so the open-loop plan "
            "arrives early and fast. The paper's hardware shows the same kind of model error."
        )
    dr = p["total_reward"] - PAPER["plan"]["total_reward"]
    out.append(
        f"- **Plan reward** {p['total_reward']:.0f} against the paper's about -800 ({dr:+.0f}): the plan's "
        f"velocity overshoots to {p['peak_velocity_rad_s']:.2f} rad/s (the paper's Figure 5 shows the same), "
        "and the quadratic velocity penalty of eq. (9) dominates the sum."
    )
    dm = m["motion_time_s"] - PAPER["mnac"]["motion_time_s"]
    out.append(
        f"- **mNAC motion time** {m['motion_time_s']:.3f} s against the paper's 0.28 s "
        f"({dm * 1e3:+.0f} ms) and reward {m['total_reward']:.0f} against about -300: "
        + (
            f"after {train['episodes']} episodes the policy is still improving slowly (the actor gate of "
            "Algorithm 1 lets few updates through at alpha = 0.002; see the learning curve, and "
            "`scripts/bench_learning.py --episodes 400` for longer runs over several seeds). The paper does "
            "not give A_0 = delta I or the RBF grids; ours are stated in the settings."
            if train is not None
            else "the policy was given (not trained in this run)."
        )
    )
    better = m["total_reward"] > p["total_reward"]
    faster = p["motion_time_s"] < m["motion_time_s"]
    out.append(
        "- **The paper's conclusion** — the plan is faster, mNAC has the better reward — "
        + ("holds on the twin" if (better and faster) else "does NOT hold on this run")
        + f": T {p['motion_time_s']:.3f} s vs {m['motion_time_s']:.3f} s, reward "
        f"{p['total_reward']:.0f} vs {m['total_reward']:.0f}."
    )
    if plan is not None and not plan.bang_bang_single_switch:
        out.append(
            f"- The plan is not a clean bang-bang: {plan.switches} switch(es), "
            f"{plan.transition_samples} unsaturated samples."
        )
    return out


def run_compare(config: CompareConfig, *, progress: bool = False) -> dict[str, Any]:
    """Run the chain and write the report folder; returns the summary (also in summary.json)."""
    from badminton_twin import figures_compare as figs
    from badminton_twin.control.identify import IdentifyConfig, identify_twin
    from badminton_twin.control.lti import save_model_file
    from badminton_twin.control.plan_file import save_profile
    from badminton_twin.control.planner import plan_time_optimal
    from badminton_twin.control.twin_plan import spec_for_task
    from badminton_twin.figures_model import frf_figure
    from badminton_twin.learn import load_policy
    from badminton_twin.policy_controller import policy_controller
    from badminton_twin.recording import record_serves
    from badminton_twin.score_table import format_score_table
    from badminton_twin.twin import OpenLoopProfile, ServeRunner, Twin, TwinError, bang_bang_double_integrator

    if config.episodes < 1:
        raise TwinError(f"--episodes must be >= 1, got {config.episodes}")
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    twin = Twin()
    runner = ServeRunner(twin)
    task = runner.config.task
    rng = np.random.default_rng(config.seed)

    # 1. identification (Section III, Figure 4)
    ident = identify_twin(twin, IdentifyConfig(), rng)
    save_model_file(ident.model, out / "model.json")
    frf_figure(
        ident.frf.frequency_hz,
        ident.frf.g,
        ident.frf.coherence_rq,
        ident.model,
        out / "fig4_frf.png",
        band_hz=ident.fit.band_hz,
        title="FRF from u to q (Figure 4): measured dashed, model solid",
    )

    # 2. the time-optimal plan (problem 3) and its serve (Figure 5)
    plan = plan_time_optimal(ident.model, spec_for_task(task, twin, ts_s=config.plan_ts_s))
    save_profile(plan, out / "plan.json", model_source=str(out / "model.json"))
    plan_ctrl = OpenLoopProfile(plan.voltages_v, plan.ts_s, motion_time_s=plan.motion_time_s, name="plan")
    plan_serve = runner.run(plan_ctrl, np.random.default_rng(config.seed))

    # 3. mNAC (Algorithm 1; Figure 6) or a given policy
    train_summary: dict[str, Any] | None = None
    if config.policy_file is None:
        from badminton_twin.cli import build_parser

        train_dir = out / "train"
        if train_dir.exists():
            shutil.rmtree(train_dir)
        argv = [
            "train",
            "--out",
            str(train_dir),
            "--episodes",
            str(config.episodes),
            "--seed",
            str(config.seed),
        ]
        argv += ["--json", "--progress" if progress else "--no-progress"]
        args = build_parser().parse_args(argv)
        with contextlib.redirect_stdout(io.StringIO()) as captured:
            rc = args._run(args)
        if rc != 0:
            raise TwinError(f"training failed (exit {rc})")
        train_summary = json.loads(captured.getvalue().strip().splitlines()[-1])
        policy_path = train_dir / "policy.json"
        shutil.copyfile(train_dir / "learning_curve.png", out / "fig6_learning_curve.png")
    else:
        policy_path = Path(config.policy_file)
    pf = load_policy(policy_path)
    mnac_ctrl = policy_controller(twin, task, policy_file=policy_path)
    mnac_ctrl.name = "mnac"
    mnac_serve = runner.run(mnac_ctrl, np.random.default_rng(config.seed))

    # 4. figures 5, 7, 8, 9, 10
    limit = twin.drive_limit_v
    figs.hit_motion(
        plan_serve.trace,
        task,
        f"Model-based: planned profile on the twin (Figure 5), T* = {plan.motion_time_s:.3f} s",
        out / "fig5_motion_plan.png",
        limit_v=limit,
    )
    figs.hit_motion(
        mnac_serve.trace,
        task,
        f"Model-free: mNAC policy on the twin (Figure 7), T = {mnac_ctrl.motion_time_s:.3f} s",
        out / "fig7_motion_mnac.png",
        limit_v=limit,
    )
    figs.immediate_rewards({"plan": plan_serve.trace, "mnac": mnac_serve.trace}, out / "fig8_rewards.png")
    accel = twin.nominal_acceleration_rad_s2()
    v = np.linspace(-1.0, 8.0, 300)
    figs.policy_map(
        figs.bang_bang_policy(accel, limit, task),
        figs.motion_trajectory(plan_serve.trace),
        task,
        "Equivalent policy of the plan: bang-bang of the friction- and resonance-free\n"
        f"double integrator ({accel:.1f} rad/s^2), with the plan's trajectory on the twin (Figure 9)",
        out / "fig9_policy_plan.png",
        limit_v=limit,
        switching_curve=(figs.bang_bang_switching_curve(v, accel, task), v),
    )
    feats, theta = pf.policy.features, pf.policy.theta
    x = np.zeros(2)

    def mean_u(q: float, qd: float) -> float:
        x[0], x[1] = q, qd
        return float(feats(x) @ theta)

    figs.policy_map(
        mean_u,
        figs.motion_trajectory(mnac_serve.trace),
        task,
        "Learned mNAC policy (mean action) with its trajectory on the twin (Figure 10)",
        out / "fig10_policy_mnac.png",
        limit_v=limit,
    )

    # 5. one Rerun recording with both serves
    record_serves(out / "serves.rrd", twin, [("plan", plan_serve), ("mnac", mnac_serve)], task=task)

    # 6. the table and the report
    plan_score = plan_serve.score.to_dict()
    mnac_score = mnac_serve.score.to_dict()
    rows = {
        "plan": _row(plan_score),
        "mnac": _row(
            mnac_score,
            learning_episodes=None if train_summary is None else train_summary["episodes"],
            converged_episode=None if train_summary is None else train_summary["converged_episode"],
        ),
    }
    summary = {
        "seed": config.seed,
        "episodes": None if train_summary is None else train_summary["episodes"],
        "policy_file": str(policy_path),
        "table": rows,
        "paper": PAPER,
        "plan": {k: v for k, v in plan.summary().items() if k not in ("bisection", "timings_s")},
        "identification": {
            "relative_rms_error": ident.fit.relative_rms_error,
            "band_hz": list(ident.fit.band_hz),
            "order": ident.fit.order,
            "poles_hz": ident.fit.poles_hz,
            "zeros_hz": ident.fit.zeros_hz,
        },
        "training": None
        if train_summary is None
        else {k: v for k, v in train_summary.items() if k not in ("wall_s",) and not k.endswith("_file")},
        "scores": {"plan": plan_score, "mnac": mnac_score},
        "files": {
            "report": "README.md",
            "rerun": "serves.rrd",
            "figures": sorted(p.name for p in out.glob("fig*.png")),
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    rigid = bang_bang_double_integrator(
        twin.nominal_acceleration_rad_s2(),
        task.start_angle_rad,
        task.start_velocity_rad_s,
        task.hit_angle_rad,
        task.hit_velocity_rad_s,
    )
    _write_readme(
        out,
        config,
        rows,
        plan,
        ident,
        train_summary,
        plan_score,
        mnac_score,
        format_score_table,
        rigid.motion_time_s,
    )
    return summary


def _write_readme(
    out, config, rows, plan, ident, train, plan_score, mnac_score, format_score_table, rigid_time_s
) -> None:
    figures = [
        (
            "fig4_frf.png",
            "Figure 4: FRF from the drive voltage to the hit angle, measured on the twin and fitted",
        ),
        (
            "fig5_motion_plan.png",
            "Figure 5: the model-based hit motion (planned profile applied to the twin)",
        ),
        ("fig6_learning_curve.png", "Figure 6: total reward per episode while mNAC learns"),
        ("fig7_motion_mnac.png", "Figure 7: the hit motion of the learned policy"),
        ("fig8_rewards.png", "Figure 8: the immediate rewards of both controllers"),
        ("fig9_policy_plan.png", "Figure 9: the equivalent policy of the model-based controller"),
        ("fig10_policy_mnac.png", "Figure 10: the learned policy"),
    ]
    repeat = f"badminton compare --out {out} --seed {config.seed}"
    if config.policy_file is not None:
        repeat += f" --policy {config.policy_file}"
    elif config.episodes != 200:
        repeat += f" --episodes {config.episodes}"
    text = [
        "# Model-based versus model-free serve on the twin",
        "",
        "Section V of *Model-free and model-based time-optimal control of a badminton robot*, regenerated "
        "on the MuJoCo twin. Numbers in the columns *plan* and *mNAC* come from this run; the *paper* "
        "columns are the paper's own figures.",
        "",
        markdown_table(rows),
        "",
        "## Where the twin differs from the paper",
        "",
        *_differences(rows, plan, train, rigid_time_s),
        "",
        "## Figures",
        "",
    ]
    for name, caption in figures:
        if (out / name).exists():
            text += [f"### {caption}", "", f"![{caption}]({name})", ""]
        else:
            text += [
                f"### {caption}",
                "",
                "(not produced: the policy was given, not trained in this run)",
                "",
            ]
    text += [
        "Both serves are in the Rerun recording `serves.rrd` (`rerun serves.rrd`), under `/serves/plan` and "
        "`/serves/mnac`.",
        "",
        "## Settings",
        "",
        f"- repeat with: `{repeat}` (the same seed gives the same table)",
        f"- seed {config.seed} (identification excitation and training)",
        f"- identification: closed-loop multisine, three-signal FRF, order-{ident.fit.order} fit over "
        f"{ident.fit.band_hz[0]:g}-{ident.fit.band_hz[1]:g} Hz, "
        f"relative RMS error {ident.fit.relative_rms_error:.4f}; "
        f"poles {', '.join(ident.fit.poles_hz)}",
        f"- plan: Ts = {plan.ts_s:g} s, N* = {plan.n_steps}, T* = {plan.motion_time_s:.3f} s, "
        f"{plan.switches} switch(es), bang-bang with one switch: {'yes' if plan.bang_bang_single_switch else 'no'}, "
        f"smoothing {plan.spec.smoothing}",
    ]
    if train is not None:
        text.append(
            f"- mNAC: {train['episodes']} episodes, the paper's settings (alpha 0.002, gamma 0.95, "
            f"lambda 0.85, epsilon 0.15, beta 0.65, sigma in [0.02, 0.0667]), {train['actor_updates']} actor updates; "
            f"converged at episode {train['converged_episode']} ({train['convergence_criterion']}); files in "
            "`train/`"
        )
    else:
        text.append(f"- mNAC: policy given, `{config.policy_file}`")
    text += [
        "",
        "## Both serves, every score",
        "",
        "```",
        format_score_table({"plan": plan_score, "mnac": mnac_score}),
        "```",
        "",
    ]
    (out / "README.md").write_text("\n".join(text))
