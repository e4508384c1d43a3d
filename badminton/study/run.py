"""Running a study: check the request, run what is not done yet, checkpoint, combine, plot."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from badminton_twin.atomic import JsonFileError
from badminton_twin.control.errors import ControlError
from badminton_twin.controllers import build_from_spec
from badminton_twin.learn.errors import LearnError
from badminton_twin.outputs import exclusive
from badminton_twin.study.backends import BACKENDS, DASK_MISSING, DaskSettings, execute
from badminton_twin.study.errors import StudyError
from badminton_twin.study.figures import plot_study
from badminton_twin.study.limits import max_workers
from badminton_twin.study.scenarios import chunks, make_jobs
from badminton_twin.study.schema import StudySpec
from badminton_twin.study.store import finished_parts, manifest, start_folder, write_part, write_rows
from badminton_twin.study.worker import ControllerFactory, RunContext, preflight
from badminton_twin.twin import ModelVariation, ServeConfig, ServeRunner, Twin, TwinError

#: What building or serving a controller raises on bad input: a file that does not load, a
#: motion longer than the drop (the layers' errors; the CLI's whole list is badminton_twin.errors').
CONTROLLER_ERRORS = (TwinError, ControlError, LearnError, JsonFileError, StudyError)


@dataclass
class StudyRun:
    out_dir: Path
    rows_path: Path
    n_serves: int  #: serves in the study
    n_run: int  #: serves run by this invocation
    n_skipped: int  #: serves already done (resume)
    elapsed_s: float
    figures: list[Path]

    @property
    def serves_per_s(self) -> float:
        return self.n_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")


def check_backend(workers: int | None, backend: str) -> int:
    """The worker count (default: every core), or StudyError for a bad --workers or --backend."""
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if not 1 <= workers <= max_workers():
        raise StudyError(f"--workers: must be in [1, {max_workers()}], got {workers}")
    if backend not in BACKENDS:
        raise StudyError(f"--backend: {backend!r} is not one of {', '.join(BACKENDS)}")
    if backend == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise StudyError(DASK_MISSING) from None
    return workers


def check_controllers_serve(spec: StudySpec, factories: dict[str, Any]) -> None:
    """Each controller of the study serves once on the nominal twin before anything runs.

    A controller that can never serve (a file that does not load, a motion time longer than
    the drop) is refused up front instead of filling the study with error rows.
    """
    cal = spec.calibrated
    twin = Twin(scene_path=spec.scene) if cal is None else cal.twin(spec.scene)  # (warns: other physics)
    task = spec.task.build()
    delay = 0.0 if cal is None else cal.drive_delay_s
    runner = ServeRunner(twin, ServeConfig(task=task, drive_delay_s=delay))
    for c in spec.controllers:
        if c.label in factories:
            continue
        try:
            runner.run(build_from_spec(c, twin, task))
        except CONTROLLER_ERRORS as exc:
            raise StudyError(f"controllers.{c.label}: cannot serve on the nominal twin: {exc}") from None


def calibration_factors(spec: StudySpec) -> tuple[tuple[str, float], ...]:
    """The calibrated twin's factors of ``spec`` (RunContext.calibration; empty: the base twin)."""
    if spec.calibrated is None:
        return ()
    return tuple(zip(ModelVariation.KEYS, spec.calibrated.variation.as_tuple(), strict=True))


def run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    scheduler: str | None = None,
    dask: DaskSettings | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    factories: dict[str, ControllerFactory] | None = None,
    max_chunks: int | None = None,
    in_process: bool | None = None,
) -> StudyRun:
    """Run (or resume) a study into ``out_dir``; returns what was run and where the rows are.

    ``out_dir`` gets ``manifest.json``, ``study.toml`` (the file as read), ``parts/``
    (one JSON file per finished chunk, written atomically), the combined
    ``serves.csv`` / ``serves.parquet`` and the figures. ``max_chunks`` stops after that
    many chunks (as an interruption would; for tests and staged runs).
    """
    out = Path(out_dir)
    workers = check_backend(workers, backend)
    factories = dict(factories or {})
    unknown = sorted(set(factories) - {c.label for c in spec.controllers})
    if unknown:
        raise StudyError(f"factory for {unknown[0]!r}, which is not a controller of the study")
    check_controllers_serve(spec, factories)
    jobs = make_jobs(spec)
    all_chunks = dict(enumerate(chunks(jobs, spec.chunk_size)))
    new_manifest = manifest(spec.name, spec.digest(), len(jobs), spec.chunk_size, len(all_chunks))
    if spec.calibrated is not None:  # what the rows ran on
        new_manifest["calibration"] = spec.calibrated.record()

    with exclusive(out, "--out"):  # a second study writing into the same folder is refused
        done = finished_parts(out, new_manifest, resume, force=force)
        ctx = RunContext(
            spec.controllers,
            spec.task,
            spec.tolerances,
            spec.scene,
            tuple(factories.items()),
            calibration_factors(spec),
            0.0 if spec.calibrated is None else spec.calibrated.drive_delay_s,
        )
        preflight(ctx)
        start_folder(out, new_manifest, spec.source_text)

        todo = {cid: j for cid, j in all_chunks.items() if cid not in done}
        if max_chunks is not None:
            todo = dict(list(todo.items())[:max_chunks])
        n_skipped = sum(len(all_chunks[c]) for c in done)

        def on_chunk(cid: int, rows: list[dict[str, Any]]) -> None:
            write_part(out, cid, rows)
            done[cid] = rows

        t0 = time.perf_counter()
        n_before = len(done)
        execute(
            ctx,
            todo,
            workers=workers,
            backend=backend,
            scheduler=scheduler,
            dask=dask,
            on_chunk=on_chunk,
            progress=progress,
            desc=spec.name,
            in_process=in_process,
        )
        elapsed = time.perf_counter() - t0
        n_run = sum(len(all_chunks[c]) for c in done) - n_skipped
        assert len(done) - n_before == len(todo)
        rows_path = out / f"serves.{spec.output_format}"
        figs: list[Path] = []
        if len(done) == len(all_chunks):
            rows = [r for cid in sorted(done) for r in done[cid]]
            write_rows(rows_path, rows)
            if figures:
                figs = plot_study(rows, out, spec)
        return StudyRun(out, rows_path, len(jobs), n_run, n_skipped, elapsed, figs)
