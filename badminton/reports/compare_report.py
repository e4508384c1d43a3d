"""The report of ``badminton compare``: the table beside the paper's figures, and README.md.

Every number comes from the run (:mod:`badminton_twin.compare`), except the paper's, which
are labelled.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from badminton_twin.atomic import write_text_atomic
from badminton_twin.reports.score_table import format_cell, format_score_table

#: The paper's own figures (Section V), shown beside the twin's.
PAPER = {
    "plan": {"motion_time_s": 0.21, "total_reward": -800.0},
    "mnac": {"motion_time_s": 0.28, "total_reward": -300.0, "learning_episodes": 200},
}


@dataclass(frozen=True)
class Column:
    """One controller column of the table: its key (in the run's rows and scores), its
    header, and the key of the paper's figures shown in a "paper" column right after it."""

    key: str
    header: str
    paper: str | None = None


#: The table's controller columns, in order (a column whose key has no row is left out).
COLUMNS: tuple[Column, ...] = (
    Column("plan", "model-based (plan)"),
    Column("plan_paper", "plan (paper, problem 3)", paper="plan"),
    Column("mnac", "model-free (mNAC)", paper="mnac"),
    Column("mpc", "MPC, beyond the paper"),
    Column("vision", "MPC timed by the camera (vision)"),
    Column("switching", "model-free time-optimal (switching)"),
    Column("mnac_min", "mNAC on the time-optimal task"),
)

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
    ("predicted_hit_time_error_s", "hit time predicted 150 ms ahead, error", "s", ".4f"),
    ("predicted_hit_point_error_m", "hit point predicted 150 ms ahead, error", "m", ".4f"),
    ("learning_episodes", "learning episodes", "", "d"),
    ("converged_episode", "converged at episode", "", "d"),
)


def markdown_table(rows: dict[str, dict[str, Any]], columns: tuple[Column, ...] = COLUMNS) -> str:
    """The controllers side by side (each of ``columns`` with a row in ``rows``), the paper's
    figures beside the columns they belong to."""
    cols = [c for c in columns if c.key in rows]
    heads, aligns = [""], ["---"]
    for c in cols:
        heads.append(c.header)
        aligns.append("---:")
        if c.paper is not None:
            heads.append("paper")
            aligns.append("---:")
    lines = ["| | " + " | ".join(heads[1:]) + " |", "|" + "|".join(aligns) + "|"]
    for key, label, unit, fmt in ROWS:
        name = f"{label} [{unit}]" if unit else label
        cells = []
        for c in cols:
            cells.append(format_cell(rows[c.key].get(key), fmt))
            if c.paper is not None:
                cells.append(format_cell(PAPER[c.paper].get(key), fmt))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_row(score: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """The table's entries of a serve's ``score`` (and ``extra`` ones, e.g. the learning episodes)."""
    keys = {k for k, *_ in ROWS}
    row = {k: score.get(k) for k in keys if k in score}
    row.update(extra)
    return row


def model_terms(model: Any) -> str:
    """The identified model's friction block and pole correction, as the run found them."""
    fr = getattr(model, "friction", None)
    if fr is None:
        return "no friction block"
    text = f"Coulomb offset {fr.coulomb_v:.4f} V"
    if fr.viscous_v_s_rad is not None:
        text += f", viscous {fr.viscous_v_s_rad:.4f} V s/rad"
    pc = fr.details.get("pole_correction") if isinstance(fr.details, dict) else None
    if pc:
        text += (
            f", friction pole {abs(pc['fitted_pole_rad_s']):.3f} rad/s as fitted replaced by the viscous "
            f"{abs(pc['viscous_pole_rad_s']):.3f} rad/s"
        )
    return text


def _plan_on_twin(p: dict[str, Any], target_rad_s: float, model: Any) -> str:
    """What the open-loop plan did on the twin, described from its own numbers."""
    dv, dq = float(p["hit_velocity_error_rad_s"]), float(p["q_at_hit_time_rad"])
    head = (
        f"- **Planned serve on the twin** hits at {dv:+.3f} rad/s from the {target_rad_s:g} rad/s target "
        f"({100 * dv / target_rad_s:+.1f} %) and {dq:+.4f} rad from the hit angle at t_h"
    )
    if abs(dv) <= 0.05 * target_rad_s and abs(dq) <= 0.005:
        return (
            head + ": the identified model with its friction block "
            f"({model_terms(model)}) predicts the twin's serve to within "
            f"{100 * abs(dv) / target_rad_s:.1f} % of the hit velocity, open loop."
        )
    when = "early" if dq > 0 else "late"
    speed = "fast" if dv > 0 else "slow"
    return (
        head + f": open loop, it arrives {when} and {speed}, the identified model's error at serve speeds "
        f"(model: {model_terms(model)})."
    )


def differences(
    rows: dict[str, dict[str, Any]],
    plan: Any,
    train: dict[str, Any] | None,
    rigid_time_s: float,
    accel_rad_s2: float,
    model: Any = None,
) -> list[str]:
    """Where the twin's results differ from the paper's, by how much, and why (every number
    from the run: ``accel_rad_s2`` the twin's rigid, frictionless acceleration at the drive's
    limit, ``model`` the identified model)."""
    out = []
    p, m = rows["plan"], rows["mnac"]
    dp = p["motion_time_s"] - PAPER["plan"]["motion_time_s"]
    out.append(
        f"- **Planned motion time** {p['motion_time_s']:.3f} s against the paper's 0.21 s "
        f"({dp * 1e3:+.0f} ms): the twin's drive gives {accel_rad_s2:.1f} rad/s^2 at its voltage bound on the "
        "rigid, frictionless axis (gear x bound / hit-axis inertia), and the identified model adds the bearing "
        "friction and the racket's flex mode, which the planner must overcome "
        f"(the rigid, frictionless double integrator of the same drive needs {rigid_time_s:.3f} s, "
        f"{100 * (p['motion_time_s'] / rigid_time_s - 1):+.1f} %)."
    )
    if p.get("hit_velocity_error_rad_s") is not None and p.get("q_at_hit_time_rad") is not None:
        target = float(plan.spec.target_velocity_rad_s) if plan is not None else 3.0
        out.append(_plan_on_twin(p, target, model))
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
    pp = rows.get("plan_paper")
    if pp is not None and pp.get("hit_velocity_error_rad_s") is not None:
        out.append(
            f"- **The paper's problem (3)** as stated (the FRF fit as fitted, terminal q and qdot only; "
            f"`plan_paper`) takes {pp['motion_time_s']:.3f} s and serves at "
            f"{pp['hit_velocity_error_rad_s']:+.2f} rad/s from the target: without the friction block and the "
            "racket-head condition the open-loop serve lands "
            + (
                "further from"
                if abs(pp["hit_velocity_error_rad_s"]) > abs(p.get("hit_velocity_error_rad_s") or 0.0)
                else "no further from"
            )
            + f" the target than the default plan ({p.get('hit_velocity_error_rad_s') or 0.0:+.2f} rad/s)."
        )
    mp = rows.get("mpc")
    if mp is not None and mp.get("hit_velocity_error_rad_s") is not None:
        offset = mp.get("contact_offset_m")  # None: the racket missed the shuttle
        contact = (
            "no contact (the racket missed the shuttle)"
            if offset is None
            else f"contact offset {offset:.4f} m"
        )
        out.append(
            f"- **The MPC serve** (beyond the paper) re-solves the plan's problem every control period from a "
            f"Kalman estimate; T = {mp['motion_time_s']:.3f} s ({100 * (mp['motion_time_s'] / p['motion_time_s'] - 1):+.1f} % "
            f"on T*), hit velocity error {mp['hit_velocity_error_rad_s']:+.3f} rad/s, {contact} on the twin "
            "(its robustness is `badminton validate --controller mpc`'s to show: this run does not validate)."
        )
    if plan is not None and not plan.bang_bang_single_switch:
        out.append(
            f"- The plan is not a clean bang-bang: {plan.switches} switch(es), "
            f"{plan.transition_samples} unsaturated samples."
        )
    return out


def model_caption(model: Any) -> str:
    """What the solid line of Figure 4 is: the fit as fitted, or the pole-corrected model."""
    fr = getattr(model, "friction", None)
    pc = fr.details.get("pole_correction") if fr is not None and isinstance(fr.details, dict) else None
    n = getattr(model, "n_states", "?")
    if pc:
        return (
            f"the {n}-state fit with its friction pole replaced by the viscous one (the pole-corrected model the "
            f"planner uses: {abs(pc['fitted_pole_rad_s']):.3f} -> {abs(pc['viscous_pole_rad_s']):.3f} rad/s)"
        )
    return f"the {n}-state fit as fitted"


def calibration_line(file: Any) -> str:
    """The settings' line naming the twin every column ran on (``compare --calibration``)."""
    if file is None:
        return "- twin: the default twin (no calibration)"
    return (
        f"- twin: calibrated by `{file}` (its factors applied, its drive dead time in every serve; "
        "the plans lead by it); the factors are in summary.json's `calibration`"
    )


def write_readme(
    out: Path,
    config: Any,
    rows: dict[str, dict[str, Any]],
    plans: dict[str, Any],
    ident: Any,
    train: dict[str, Any] | None,
    scores: dict[str, dict[str, Any]],
    rigid_time_s: float,
    mpc: Any = None,
    accel_rad_s2: float | None = None,
    drawn: Sequence[str] | None = None,
) -> Path:
    """Write ``out/README.md``: the table, the differences from the paper, the figures, the
    settings (``config``: the :class:`~badminton_twin.compare.CompareConfig`) and every score
    (``scores``: one per column key; ``plans``: the plan results, "plan" and "plan_paper").
    ``drawn``: the figures being drawn (in a worker, badminton/background.py; default: those in ``out``)."""

    plan = plans["plan"]
    figures = [
        (
            "fig4_frf.png",
            "Figure 4: FRF from the drive voltage to the hit angle, measured on the twin (dashed) and the "
            f"identified model (solid): {model_caption(ident.model)}",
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
        ("fig_motion_mpc.png", "Beyond the paper: the hit motion of the MPC serve"),
        ("fig_motions.png", "Every controller's hit motion, aligned at t_h"),
    ]
    repeat = f"badminton compare --out {out} --seed {config.seed}"
    if getattr(config, "calibration", None) is not None:
        repeat += f" --calibration {config.calibration}"
    if config.policy_file is not None:
        repeat += f" --policy {config.policy_file}"
    elif not getattr(config, "verdicts", True):  # only --quick turns them off
        repeat += " --quick"
    elif config.episodes != 200:
        repeat += f" --episodes {config.episodes}"
    text = [
        "# Model-based versus model-free serve on the twin",
        "",
        "Section V of *Model-free and model-based time-optimal control of a badminton robot*, regenerated "
        "on the MuJoCo twin. Numbers in the controller columns come from this run; the *paper* "
        "columns are the paper's own figures. *plan* is the default plan (Coulomb friction as an input offset, "
        "racket head at rest at t_h), *plan (paper, problem 3)* the paper's problem as stated, *MPC* the "
        "closed-loop serve of issue 11 (not in the paper).",
        "",
        markdown_table(rows),
        "",
        "## Where the twin differs from the paper",
        "",
        *differences(rows, plan, train, rigid_time_s, accel_rad_s2 or float("nan"), ident.model),
        "",
        "## Figures",
        "",
    ]
    for name, caption in figures:
        if (out / name).exists() if drawn is None else name in drawn:
            text += [f"### {caption}", "", f"![{caption}]({name})", ""]
        else:
            why = (
                "(not produced: the policy was given, not trained in this run)"
                if name == "fig6_learning_curve.png"
                else "(not drawn: `--quick` leaves it out; `badminton compare` draws it)"
            )
            text += [f"### {caption}", "", why, ""]
    text += [
        "Every serve is in the Rerun recording `serves.rrd` (`rerun serves.rrd`), under "
        + ", ".join(f"`/serves/{k}`" for k in scores)
        + ".",
        "",
        "## Settings",
        "",
        f"- repeat with: `{repeat}` (the same seed gives the same table)",
        f"- seed {config.seed} (identification excitation and training)",
        calibration_line(getattr(config, "calibration", None)),
        f"- identification: closed-loop multisine, three-signal FRF, order-{ident.fit.order} fit over "
        f"{ident.fit.band_hz[0]:g}-{ident.fit.band_hz[1]:g} Hz, "
        f"relative RMS error {ident.fit.relative_rms_error:.4f}; "
        f"poles {', '.join(ident.fit.poles_hz)}",
        f"- plan: Ts = {plan.ts_s:g} s, N* = {plan.n_steps}, T* = {plan.motion_time_s:.3f} s, "
        f"{plan.switches} switch(es), bang-bang with one switch: {'yes' if plan.bang_bang_single_switch else 'no'}, "
        f"smoothing {plan.spec.smoothing}",
    ]
    pp = plans.get("plan_paper")
    if pp is not None:
        text.append(
            f"- plan (paper, problem 3): N* = {pp.n_steps}, T* = {pp.motion_time_s:.3f} s, no friction block, "
            "terminal q and qdot only"
        )
    if mpc is not None:
        text.append(
            f"- MPC: T = (1 + {mpc.config.margin:g}) T* on the sample grid = {mpc.motion_time_s:.3f} s, "
            f"re-solved every {mpc.config.replan_period_s * 1e3:g} ms from a steady-state Kalman estimate "
            f"({mpc.stats['solves']} solves, {mpc.stats['soft_solves']} of them the soft fallback)"
        )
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
        format_score_table(scores),
        "```",
        "",
    ]
    return write_text_atomic(out / "README.md", "\n".join(text))


def write_summary(
    config: Any,
    out: Path,
    policy_path: Path,
    rows: dict[str, dict[str, Any]],
    plans: dict[str, Any],
    ident: Any,
    train_summary: dict[str, Any] | None,
    scores: dict[str, dict[str, Any]],
    mpc: Any,
    figures: list[str],
) -> dict[str, Any]:
    """The numbers of the report (``config``: the CompareConfig), written to ``out/summary.json``."""

    def plan_part(p: Any) -> dict[str, Any]:
        return {k: v for k, v in p.summary().items() if k not in ("bisection", "timings_s")}

    summary = {
        "seed": config.seed,
        "episodes": None if train_summary is None else train_summary["episodes"],
        "policy_file": str(policy_path),
        "columns": list(rows),
        "table": rows,
        "paper": PAPER,
        "plan": plan_part(plans["plan"]),
        "plan_paper": plan_part(plans["plan_paper"]),
        "mpc": {
            "margin": mpc.config.margin,
            "replan_period_s": mpc.config.replan_period_s,
            "motion_time_s": mpc.motion_time_s,
            "plan_time_s": plans["plan"].motion_time_s,
            "solves": mpc.stats["solves"],
            "soft_solves": mpc.stats["soft_solves"],
        },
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
        "scores": scores,
        "files": {
            "report": "README.md",
            "rerun": "serves.rrd",
            "figures": figures,
            **({"video": "serves.mp4"} if (out / "serves.mp4").is_file() and config.video else {}),
        },
    }
    write_text_atomic(
        out / "summary.json", json.dumps(summary, indent=1, default=float, sort_keys=True) + "\n"
    )
    return summary
