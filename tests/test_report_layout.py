"""The report's figures with fixed margins (reports/layout.py): nothing drawn outside the figure.

``compare`` lays its figures out with margins fixed in inches instead of ``tight_layout``
(docs/speed.md). This draws every figure ``compare`` draws, on real serves of the twin, and
checks that the bounding box of everything drawn (titles, labels, tick labels, legends,
the colorbar) lies inside the figure, as ``tight_layout`` would make it. The learning curve
gets rewards with six-character tick labels, wider than a quick run's. The figure files
are the real ones (``save_figure``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from badminton_twin.background import Background
from badminton_twin.control import ExcitationConfig, IdentifyConfig, identify_twin, save_model_file
from badminton_twin.control.plan_file import save_profile
from badminton_twin.control.planner import plan_time_optimal
from badminton_twin.control.twin_plan import spec_for_task
from badminton_twin.controllers import build_controller
from badminton_twin.learn import MNACConfig, make_env
from badminton_twin.learn.actor import build_policy
from badminton_twin.reports import compare_figures, learning_log, model_figures
from badminton_twin.twin import ServeRunner, Twin


def _check_inside(seen: list[str]):
    from badminton_twin.atomic import save_figure

    def checked(fig, path, **kw):
        fig.canvas.draw()
        box = fig.get_tightbbox()  # inches, of everything drawn
        width, height = fig.get_size_inches()
        tol = 0.02
        inside = box.x0 >= -tol and box.y0 >= -tol and box.x1 <= width + tol and box.y1 <= height + tol
        assert inside, f"{Path(path).name}: drawn over {box.bounds} in a {width} x {height} in figure"
        seen.append(Path(path).name)
        return save_figure(fig, path, **kw)

    return checked


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    out = tmp_path_factory.mktemp("layout")
    twin = Twin()
    runner = ServeRunner(twin)
    task = runner.config.task
    ident = identify_twin(twin, IdentifyConfig(excitation=ExcitationConfig(period_s=5.0, periods=3)))
    save_model_file(ident.model, out / "model.json")
    plan = plan_time_optimal(ident.model, spec_for_task(task, twin, ts_s=0.001))
    save_profile(plan, out / "plan.json", model_source=str(out / "model.json"))
    ctrls = {
        "plan": build_controller("plan", twin, task, file=out / "plan.json"),
        "mpc": build_controller("mpc", twin, task, file=out / "model.json"),
    }
    serves = {k: runner.run(c, np.random.default_rng(0)) for k, c in ctrls.items()}
    return out, twin, task, ident, plan, ctrls, serves


def test_every_compare_figure_is_drawn_inside_its_margins(served, monkeypatch):
    out, twin, task, ident, plan, ctrls, serves = served
    seen: list[str] = []
    for module in (compare_figures, model_figures, learning_log):
        monkeypatch.setattr(module, "save_figure", _check_inside(seen))
    drawer = Background(parallel=False)
    compare_figures.draw_model_based(drawer, out, twin, task, plan, serves, ctrls["mpc"])
    # the model-free figures on the same serves (the MPC's in mNAC's place, a bang-bang map)
    as_mnac = {**serves, "mnac": serves["mpc"]}
    bang_bang = compare_figures.bang_bang_policy(twin.nominal_acceleration_rad_s2(), twin.drive_limit_v, task)
    policy, _phi = build_policy(make_env("badminton_twin.twin:BadmintonHit-v0"), MNACConfig())
    policy.theta = 0.1 * np.random.default_rng(0).standard_normal(policy.theta.shape)  # a map with contrast
    compare_figures.draw_model_free(drawer, out, task, twin.drive_limit_v, as_mnac, ctrls["mpc"], policy)
    compare_figures.policy_map(
        bang_bang,
        compare_figures.motion_trajectory(serves["plan"].trace),
        task,
        "a policy map with a title of one line",
        out / "map.png",
    )
    model_figures.frf_figure(
        ident.frf.frequency_hz,
        ident.frf.g,
        ident.frf.coherence_rq,
        ident.model,
        out / "fig4_frf.png",
        band_hz=ident.fit.band_hz,
        title="FRF from u to q (Figure 4): measured dashed, identified model solid\n(friction pole corrected)",
    )
    rng = np.random.default_rng(1)
    history = {"total_reward": -rng.uniform(500, 25000, 200), "motion_time_s": rng.uniform(0.2, 2.5, 200)}
    learning_log.plot_learning_curve(out / "learning_curve.png", history, converged_episode=120)
    assert sorted(seen) == sorted(
        [
            "fig5_motion_plan.png",
            "fig_motion_mpc.png",
            "fig9_policy_plan.png",
            "fig7_motion_mnac.png",
            "fig_motions.png",
            "fig8_rewards.png",
            "fig10_policy_mnac.png",
            "map.png",
            "fig4_frf.png",
            "learning_curve.png",
        ]
    )
    assert all((out / name).stat().st_size > 10_000 for name in seen)


def test_the_check_sees_a_title_too_wide():
    """The check fails where a text leaves the figure (Figure 4's title on one line did)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from badminton_twin.reports.layout import fixed_margins

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.set_title(
        "FRF from u to q (Figure 4): measured dashed, identified model solid (friction pole corrected)"
    )
    fixed_margins(fig)
    with pytest.raises(AssertionError, match="drawn over"):
        _check_inside([])(fig, "/nonexistent/x.png")
    plt.close(fig)
