"""Shared fixtures: one twin and one serve runner per test session (T_drop measured once)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from badminton_twin.twin import ServeRunner, Twin, nominal_bang_bang


@pytest.fixture(scope="session", autouse=True)
def _private_model_cache(tmp_path_factory):
    """Identified models are cached per test session, never in the user's cache."""
    os.environ["BADMINTON_TWIN_CACHE_DIR"] = str(tmp_path_factory.mktemp("model-cache"))
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def twin() -> Twin:
    return Twin()


@pytest.fixture(scope="session")
def runner(twin: Twin) -> ServeRunner:
    return ServeRunner(twin)


@pytest.fixture(scope="session")
def baseline(twin: Twin, runner: ServeRunner):
    return nominal_bang_bang(twin, runner.config.task)


@pytest.fixture(scope="session")
def baseline_serve(runner: ServeRunner, baseline):
    return runner.run(baseline, np.random.default_rng(0))
