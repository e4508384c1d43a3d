"""What runs one serve, in whichever process it lands: the per-process state and :func:`run_serve`.

Controllers are built once per worker on the *nominal* twin, then run on the twin with the
scenario's mismatch: a controller designed for the nominal robot meets hardware that differs
from it.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from badminton_twin.controllers import ControllerSpec, build_from_spec
from badminton_twin.study.columns import SCORE_SKIP, blank_row
from badminton_twin.study.criteria import ERROR_CHECKS, Tolerances, serve_checks
from badminton_twin.study.errors import StudyError
from badminton_twin.study.parameters import (
    DESIGN_PARAMETERS,
    NOMINAL_SENSOR_LATENCY_S,
    PLACEMENT_PARAMETERS,
    TASK_PARAMETERS,
)
from badminton_twin.study.scenarios import ServeJob, scenario_generator
from badminton_twin.study.task import TaskSpec
from badminton_twin.twin import (
    EncoderConfig,
    ModelVariation,
    ServeConfig,
    ServeRunner,
    Twin,
    TwinError,
    VariationApplier,
)
from badminton_twin.twin.camera import CameraConfig, pixel_noise_for_depth_noise
from badminton_twin.twin.court import DEFAULT_PLACEMENT, CourtPlacement
from badminton_twin.twin.design import SCENE_DESIGN, SCENE_FACE_ANGLE_DEG, RobotDesign
from badminton_twin.twin.model import load_model

#: Studies' and validation's falls: the shuttle alone after the release, the robot frozen
#: (``ServeRunner.fall_alone``; docs/speed.md states the tolerance and shows the same verdicts)
FALL_ALONE = True

#: A factory for a controller not nameable in a file (tests, scripts): (nominal twin, task) -> Controller.
ControllerFactory = Callable[[Any, Any], Any]


@dataclass(frozen=True)
class RunContext:
    """What a worker needs besides the jobs (picklable, shipped with every chunk)."""

    controllers: tuple[ControllerSpec, ...]
    task: TaskSpec
    tolerances: Tolerances
    scene: str | None = None
    factories: tuple[tuple[str, ControllerFactory], ...] = ()  #: label -> factory (Python API only)
    #: the calibrated twin's factors (``--calibration``), applied to the scene's model: the base
    calibration: tuple[tuple[str, float], ...] = ()
    #: its dead time (s), known to the twins the controllers are built on (an open-loop plan
    #: leads by it); every serve's own dead time comes with its parameters
    calibrated_delay_s: float = 0.0


def one_line(exc: BaseException) -> str:
    """An exception as one short line: ``Type: message``."""
    msg = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {msg}"[:300]


def scenario_task(task: Any, params: dict[str, Any]) -> Any:
    """The scenario's :class:`ServeTask`: ``task`` with the values of :data:`TASK_PARAMETERS`
    the scenario sets (None keeps the task's)."""
    given = {field: float(params[k]) for k, field in TASK_PARAMETERS.items() if params.get(k) is not None}
    return dataclasses.replace(task, **given) if given else task


def serve_config(task: Any, params: dict[str, Any]) -> Any:
    """The :class:`ServeConfig` of one scenario: its sensor, timing and release mismatch, the
    drop height and where the robot stands on the court."""

    counts = int(params["encoder_counts_per_rev"])
    drop = params.get("drop_height_m")
    return ServeConfig(
        task=scenario_task(task, params),
        drop_height_m=None if drop is None else float(drop),
        drop_height_error_m=float(params.get("drop_height_error_m", 0.0)),
        camera=camera_config(params),
        placement=CourtPlacement(
            **{k: float(params.get(k, getattr(DEFAULT_PLACEMENT, k))) for k in PLACEMENT_PARAMETERS}
        ),
        release_sensor_latency_s=NOMINAL_SENSOR_LATENCY_S + float(params["sensor_latency_error_s"]),
        assumed_sensor_latency_s=NOMINAL_SENSOR_LATENCY_S,
        start_delay_s=float(params["start_delay_s"]),
        drive_delay_s=float(params["drive_delay_s"]),
        release_offset_m=(
            float(params["release_offset_x_m"]),
            float(params["release_offset_y_m"]),
            float(params["release_offset_z_m"]),
        ),
        release_tilt_deg=float(params["release_tilt_deg"]),
        encoder=EncoderConfig(
            counts_per_rev=counts if counts > 0 else None,
            angle_noise_std_rad=float(params["angle_noise_std_rad"]),
            velocity_noise_std_rad_s=float(params["velocity_noise_std_rad_s"]),
            velocity_estimator=str(params["velocity_estimator"]),
        ),
    )


#: The camera parameters' names, each with the default camera's value
_CAMERA_KEYS = (
    ("camera_rate_hz", CameraConfig().rate_hz),
    ("camera_latency_s", CameraConfig().latency_s),
    ("camera_dropout", CameraConfig().dropout),
    ("camera_noise_m", CameraConfig().depth_noise_m),
)


def camera_config(params: dict[str, Any]) -> Any:
    """The scenario's stereo camera (``camera_*`` parameters; the default camera's for the others)."""
    return _camera(*(float(params.get(k, default)) for k, default in _CAMERA_KEYS))


@functools.lru_cache(maxsize=256)
def _camera(rate_hz: float, latency_s: float, dropout: float, noise_m: float) -> Any:
    """The camera of these values (built once: a frozen dataclass, shared by the serves)."""
    base = CameraConfig()
    return dataclasses.replace(
        base,
        rate_hz=rate_hz,
        latency_s=latency_s,
        dropout=dropout,
        pixel_noise_px=pixel_noise_for_depth_noise(base, noise_m),
    )


def design_of(params: dict[str, Any]) -> RobotDesign:
    """The scenario's :class:`~badminton_twin.twin.design.RobotDesign` (the scene's for the
    parameters it does not set)."""
    given = {k: params[k] for k in DESIGN_PARAMETERS if params.get(k) is not None}
    if not given:
        return SCENE_DESIGN
    kinds = {"drive_authority_scale": float, "face_angle_deg": float, "shuttle_presentation": str}
    return RobotDesign(**{k: kinds[k](v) for k, v in given.items()})


class WorkerState:
    """Per process (per thread for threaded dask workers): the base model, the nominal
    twin and the controllers built on it, and one twin re-scaled for each mismatch."""

    def __init__(self, ctx: RunContext, reuse: WorkerState | None = None) -> None:

        self.ctx = ctx
        self.base_model = load_model(ctx.scene)
        if ctx.calibration:
            ModelVariation(**dict(ctx.calibration)).apply(self.base_model)
        self.task = ctx.task.build()
        self.nominal = Twin(copy.deepcopy(self.base_model))
        self.nominal.calibrated_drive_delay_s = ctx.calibrated_delay_s
        self.controllers: dict[str, Any] = {}
        self.controller_errors: dict[str, str] = {}
        if reuse is not None and reuse.ctx == ctx:  # the same controllers, a fresh twin
            self.controllers = dict(reuse.controllers)
            self.controller_errors = dict(reuse.controller_errors)
        self._build_controllers()
        # One twin for every mismatch: its model's varied arrays are restored to the base
        # values and scaled again per serve (what Twin(variation=...) does to a fresh copy,
        # without reloading). T_drop is the nominal one, as the robot's scheduler knows it.
        self.twin = Twin(copy.deepcopy(self.base_model))
        self._runner: Any = None
        self._variations = VariationApplier(self.twin.model)
        self._per_task: dict[tuple[str, Any], Any] = {}
        self._design = design_of({})  #: the serve twin's design (the scene's)
        self._head = int(self.twin.model.body("racket_head").id)
        self._base_quat = self.twin.model.body_quat[self._head].copy()
        self._designed: dict[Any, Any] = {}  #: design -> a nominal twin with it (controllers' twin)
        self.design = self._design  #: the design of the last runner()

    def _build_controllers(self) -> None:
        factories = dict(self.ctx.factories)
        for c in self.ctx.controllers:
            if c.label in self.controllers or c.label in self.controller_errors:
                continue
            try:
                if c.label in factories:
                    self.controllers[c.label] = factories[c.label](self.nominal, self.task)
                else:
                    self.controllers[c.label] = build_from_spec(c, self.nominal, self.task)
            except Exception as exc:  # recorded in every row of this controller
                self.controller_errors[c.label] = one_line(exc)

    def controller(self, label: str, task: Any, design: Any = None) -> Any:
        """The controller ``label`` for ``task``: built once per task (the study's own task's
        at the start; a scenario that varies the hit velocity or angle gets its own) and per
        robot design (``design``: a :class:`~badminton_twin.twin.design.RobotDesign`, built on
        a nominal twin with that design; None or the scene's: the nominal twin)."""
        nominal = design is None or design.nominal
        if task == self.task and nominal:
            return self.controllers[label]
        key = (label, task, None if nominal else design)
        if key not in self._per_task:
            twin = self.nominal if nominal else self._design_twin(design)
            factories = dict(self.ctx.factories)
            if label in factories:
                self._per_task[key] = factories[label](twin, task)
            else:
                spec = next(c for c in self.ctx.controllers if c.label == label)
                self._per_task[key] = build_from_spec(spec, twin, task)
        return self._per_task[key]

    def _design_twin(self, design: Any) -> Any:
        """A nominal twin with ``design`` (what its controllers are designed on)."""
        if design not in self._designed:
            twin = Twin(design.apply(copy.deepcopy(self.base_model)))
            twin.calibrated_drive_delay_s = self.ctx.calibrated_delay_s
            self._designed[design] = twin
        return self._designed[design]

    def _vary(self, params: dict[str, Any]) -> None:

        self._variations.apply(ModelVariation.from_mapping(params))

    def runner(self, params: dict[str, Any]) -> Any:
        """The :class:`ServeRunner` on this worker's twin with the mismatch of ``params``."""

        design = design_of(params)
        redesign = not (design.nominal and self._design.nominal)
        if redesign:  # the design's gear over the variation's, its face over the scene's
            self._variations.restore()
            self.twin.model.body_quat[self._head] = self._base_quat
        self._vary(params)
        config = serve_config(self.task, params)
        if redesign and not design.nominal:
            model = self.twin.model
            act = model.actuator("hit_motor").id
            model.actuator_gear[act, 0] *= design.drive_authority_scale
            if design.face_angle_deg != SCENE_FACE_ANGLE_DEG:
                design.apply_face(model)
            self._variations.recompute()  # the constants of this gear and face, as compiled
            tilt, shift, drop = design.release(model, config.drop_height_m)
            offset = tuple(float(a + b) for a, b in zip(config.release_offset_m, shift, strict=True))
            config = dataclasses.replace(
                config,
                release_tilt_deg=config.release_tilt_deg + tilt,
                release_offset_m=offset,
                drop_height_m=drop,
            )
        self._design = design
        self.design = design
        if self._runner is None:
            self._runner = ServeRunner(self.twin, config)
            self._runner.fall_to_start = True  # a scenario's fall is rarely another's
            self._runner.fall_alone = FALL_ALONE  # ... so the shuttle falls alone (docs/speed.md)
        else:
            self._runner.config = config
        return self._runner


_local = threading.local()


def state_for(ctx: RunContext) -> WorkerState:
    """This thread's state for ``ctx`` (built on first use, kept for the next chunk)."""
    st = getattr(_local, "state", None)
    if st is None or st.ctx != ctx:
        st = WorkerState(ctx)
        _local.state = st
    return st


def _fill_score(row: dict[str, Any], score: dict[str, Any]) -> list[str]:
    """Copy ``score`` into ``row`` (flattened); the names of its non-finite values."""
    for k, v in score.items():
        if k not in SCORE_SKIP:
            row[k] = v
    sv = score["shuttle_velocity_after_hit_m_s"]
    if sv is not None:
        row["shuttle_vx_after_hit_m_s"], row["shuttle_vy_after_hit_m_s"], row["shuttle_vz_after_hit_m_s"] = sv
    if score["landing_point_m"] is not None:
        row["landing_x_m"], row["landing_y_m"] = score["landing_point_m"]
    row["mujoco_warnings"] = ";".join(f"{k}={v}" for k, v in sorted(score["mujoco_warnings"].items())) or None
    return [k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v)]


def _judge(row: dict[str, Any], score: dict[str, Any], tol: Tolerances) -> None:
    """The checks, the smallest margin, success and status of a serve that ran."""
    checks = serve_checks(score, tol)
    for name, (ok, _m) in checks.items():
        row[f"check_{name}"] = ok
    margins = [checks[name][1] for name, _k, _a in ERROR_CHECKS]
    row["min_margin"] = float(min(margins)) if all(math.isfinite(m) for m in margins) else None
    # the drive bound is a safety check of its own (a command beyond the limit is clipped by
    # the drive, the serve itself may still be good): validation requires it separately
    row["success"] = all(ok for name, (ok, _m) in checks.items() if name != "drive_bound")
    row["status"] = "ok"
    if score["mujoco_warnings"]:
        row["status"] = "warning"
        row["error"] = f"MuJoCo warnings: {row['mujoco_warnings']}"
        row["success"] = False


def run_serve(state: WorkerState, job: ServeJob, keep_result: bool = False) -> tuple[dict[str, Any], Any]:
    """One serve -> (row, ServeResult or None). Never raises for a failing serve: a
    TwinError (bad value, non-finite voltage) is status "error", any other exception
    "crash", a score with NaN/inf "nonfinite"; the row still has every parameter."""

    params = dict(job.params)
    row = blank_row(job)
    result = None
    try:
        if job.controller in state.controller_errors:
            raise TwinError(f"controller could not be built: {state.controller_errors[job.controller]}")
        runner = state.runner(params)
        controller = state.controller(job.controller, runner.config.task, state.design)
        result = runner.run(controller, scenario_generator(job.seed, job.index, 1))
        score = result.score.to_dict()
    except Exception as exc:
        row["status"] = "error" if isinstance(exc, TwinError) else "crash"
        row["error"] = one_line(exc)
        return row, None
    bad = _fill_score(row, score)
    if bad:
        row["status"] = "nonfinite"
        row["error"] = f"non-finite score: {', '.join(bad[:5])}"
        for k in bad:
            row[k] = None  # keep the files strict JSON / plain CSV
        return row, (result if keep_result else None)
    _judge(row, score, state.ctx.tolerances)
    return row, (result if keep_result else None)


def run_chunk(ctx: RunContext, jobs: Sequence[ServeJob]) -> list[dict[str, Any]]:
    """Run a chunk of serves in this process (the unit the backends schedule)."""
    state = state_for(ctx)
    return [run_serve(state, j)[0] for j in jobs]


def preflight(ctx: RunContext) -> WorkerState:
    """Build the twin and every controller here once, so bad input fails before anything runs.

    The state is kept for this thread: serves run in this process reuse it, and forked
    pool workers inherit it instead of building the controllers again (a plan without a
    file is planned once, not once per worker). Its ``controllers`` are the built ones."""
    state = WorkerState(ctx)
    for label, msg in state.controller_errors.items():
        raise StudyError(f"controller {label}: {msg}")
    _local.state = state
    return state


def rerun_serve(ctx: RunContext, job: ServeJob) -> tuple[dict[str, Any], Any, Any]:
    """Run one serve again here, keeping its trace: (row, ServeResult, the twin it ran on)."""
    state = WorkerState(ctx, reuse=getattr(_local, "state", None))
    row, result = run_serve(state, job, keep_result=True)
    twin = state.runner(dict(job.params)).twin
    return row, result, twin
