"""A study's scenarios (seeded draws or grid points) and the serves to run (:class:`ServeJob`).

Scenario ``i`` of a study with seed ``s`` draws its parameters from ``SeedSequence(s,
spawn_key=(i, 0))`` and its sensor noise from ``SeedSequence(s, spawn_key=(i, 1))``
(exactly ``SeedSequence(s).spawn(n)[i].spawn(2)``), so a row does not depend on the worker
count, the backend or the order in which serves run.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from badminton_twin.study.parameters import PARAMETERS, draw, grid_values
from badminton_twin.study.schema import StudySpec


@dataclass(frozen=True)
class ServeJob:
    """One serve to run: scenario ``index`` of the study (its parameters), one controller."""

    index: int
    controller: str
    params: tuple[tuple[str, float | int | str], ...]
    seed: int  #: the study seed; the noise comes from SeedSequence(seed, spawn_key=(index, 1))

    @property
    def serve_id(self) -> str:
        return f"{self.index}:{self.controller}"


def scenario_generator(seed: int, index: int, stream: int) -> np.random.Generator:
    """Stream 0: the scenario's parameter draws; stream 1: its sensor noise."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, stream)))


def scenarios(spec: StudySpec) -> list[dict[str, float | int | str]]:
    """Every scenario's parameter values, in order (grid: last parameter fastest)."""
    out: list[dict[str, float | int | str]] = []
    if spec.sampling == "random":
        for i in range(spec.serves):
            rng = scenario_generator(spec.seed, i, 0)
            out.append({n: draw(d, PARAMETERS[n], rng) for n, d in spec.parameters})
        return out
    names = [n for n, _ in spec.parameters]
    axes = [grid_values(d, PARAMETERS[n]) for n, d in spec.parameters]
    for combo in itertools.product(*axes):
        point = dict(zip(names, combo, strict=True))
        out.extend(dict(point) for _ in range(spec.serves))
    return out


def make_jobs(spec: StudySpec) -> list[ServeJob]:
    """Scenario-major: each scenario with every controller (a paired comparison)."""
    jobs = []
    cal = spec.calibrated
    for i, sc in enumerate(scenarios(spec)):
        if cal is not None:  # the calibrated twin's dead time under every serve (as validate does)
            sc = {**sc, "drive_delay_s": round(float(sc["drive_delay_s"]) + cal.drive_delay_s, 6)}
        items = tuple(sc.items())
        for c in spec.controllers:
            jobs.append(ServeJob(i, c.label, items, spec.seed))
    return jobs


def chunks(jobs: Sequence[ServeJob], size: int) -> list[list[ServeJob]]:
    """``jobs`` cut into consecutive chunks of ``size`` (the unit a backend schedules)."""
    return [list(jobs[i : i + size]) for i in range(0, len(jobs), size)]
