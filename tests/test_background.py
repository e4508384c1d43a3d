"""badminton/background.py: the report's side jobs in worker processes give what they give here."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.background import Background
from badminton_twin.twin import ServeRunner, Twin, nominal_bang_bang


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_figure_drawn_in_a_worker_is_the_same_file(tmp_path: Path) -> None:
    twin = Twin()
    runner = ServeRunner(twin)
    task = runner.config.task
    trace = runner.run(nominal_bang_bang(twin, task)).trace
    target = "badminton_twin.reports.compare_figures:hit_motion"
    with Background(parallel=False) as here:
        here.draw(target, trace, task, "a serve", tmp_path / "here.png")
    with Background(parallel=True) as there:
        there.draw(target, trace, task, "a serve", tmp_path / "there.png")
        trace.q[:] = 0.0  # the job has its own copy of its arguments
    assert _digest(tmp_path / "here.png") == _digest(tmp_path / "there.png")


def test_results_and_failures_come_back() -> None:
    with Background(parallel=True) as bg:
        fut = bg.submit("numpy:add", np.arange(3), 1)
        assert fut.result().tolist() == [1, 2, 3]
    with pytest.raises(ZeroDivisionError), Background(parallel=True) as bg:
        bg.submit("operator:truediv", 1, 0)


def test_a_job_run_here_runs_in_this_process() -> None:
    """``run_here``: a named job in the caller, now (the workers run in other processes)."""
    import os

    with Background() as bg:
        there = bg.submit("os:getpid")
        here = bg.run_here("os:getpid")
        assert here == os.getpid()
        assert there.result() != os.getpid()
