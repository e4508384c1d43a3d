"""Every controller kind, built in one place.

``serve``, ``validate``, ``study`` and ``compare`` all build their controllers here, so a
new kind is added once (its name in :data:`KINDS`, its builder in :func:`build_controller`).

| kind       | file                                         | what                                          |
|------------|----------------------------------------------|-----------------------------------------------|
| `bangbang` | none                                         | closed-form profile of the nominal double integrator |
| `plan`     | optional plan file (`badminton plan --out`)  | the time-optimal plan of the identified model |
| `policy`   | required policy file (`badminton train`)     | a learned state-feedback policy               |
| `exported` | required export folder (`validate --export`) | a controller exported after validation        |
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from badminton_twin.twin import Controller, ServeConfig, ServeResult, ServeTask, Twin

#: Every controller kind, in the order help texts list them.
KINDS = ("bangbang", "plan", "policy", "exported")
#: The kinds `badminton serve` and `badminton validate` take with ``--controller``.
COMMAND_KINDS = ("bangbang", "plan", "policy")
#: Kinds that cannot be built without a file, and the option that gives it on the command line.
FILE_REQUIRED = {"policy": "--policy FILE (from `badminton train`)", "exported": "an export folder"}


@dataclass(frozen=True)
class ControllerSpec:
    """A controller to build: its ``kind`` (one of :data:`KINDS`), the ``file`` it is read
    from (plan, policy, exported) and the ``label`` that names its serves and rows."""

    label: str
    kind: str
    file: str | None = None


def check_kind(kind: str, allowed: tuple[str, ...] = KINDS) -> str:
    """``kind``, or a one-line error naming the kinds allowed."""
    from badminton_twin.twin import TwinError

    if kind not in allowed:
        raise TwinError(f"unknown controller {kind!r}: choose one of {', '.join(allowed)}")
    return kind


def build_controller(kind: str, twin: Twin, task: ServeTask, *, file: str | Path | None = None) -> Controller:
    """The controller of ``kind`` for ``twin`` and ``task``, read from ``file`` where it needs one."""
    from badminton_twin.twin import TwinError, nominal_bang_bang

    check_kind(kind)
    path = None if file is None else Path(file)
    if path is None and kind in FILE_REQUIRED:
        raise TwinError(f"controller {kind!r} needs {FILE_REQUIRED[kind]}")
    if path is not None and not path.exists():
        raise TwinError(f"controller {kind!r}: file not found: {path}")
    if kind == "bangbang":
        return nominal_bang_bang(twin, task)
    if kind == "plan":
        from badminton_twin.control.twin_plan import plan_controller

        return plan_controller(twin, task, plan_file=path)
    if kind == "policy":
        from badminton_twin.policy_controller import policy_controller

        assert path is not None
        return policy_controller(twin, task, policy_file=path)
    from badminton_twin.export import load_exported

    assert path is not None
    return load_exported(path, twin, task)


def build_from_spec(spec: ControllerSpec, twin: Twin, task: ServeTask) -> Controller:
    """:func:`build_controller` for a :class:`ControllerSpec`, errors prefixed with its label."""
    from badminton_twin.twin import TwinError

    try:
        return build_controller(spec.kind, twin, task, file=spec.file)
    except TwinError as exc:
        if spec.label == spec.kind:
            raise
        raise TwinError(f"controller {spec.label}: {exc}") from None


def serve_once(
    kind: str,
    config: ServeConfig,
    *,
    file: str | Path | None = None,
    scene: str | Path | None = None,
    seed: int = 0,
    allowed: tuple[str, ...] = KINDS,
) -> tuple[Twin, Controller, ServeResult]:
    """One serve of the controller of ``kind`` (one of ``allowed``) on a fresh twin of ``scene``,
    sensor noise seeded by ``seed``: the twin, the controller and the serve's result."""
    import numpy as np

    from badminton_twin.twin import ServeRunner, Twin

    twin = Twin(scene_path=scene)
    runner = ServeRunner(twin, config)
    check_kind(kind, allowed)
    controller = build_controller(kind, twin, config.task, file=file)
    return twin, controller, runner.run(controller, np.random.default_rng(seed))
