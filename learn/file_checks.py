"""What the policy and checkpoint files share: their format tags, size limits and the checks
of what a file holds (numbers, feature grids, configurations, generator states).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import write_bytes_atomic
from badminton_twin.learn.errors import LearnError

POLICY_FORMAT = "badminton-twin/gaussian-rbf-policy"
SWITCHING_POLICY_FORMAT = "badminton-twin/switching-policy"
CHECKPOINT_FORMAT = "badminton-twin/checkpoint"
VERSION = 1
MAX_FILE_BYTES = 200 * 1024 * 1024
#: Bounds of a feature grid read from a file (the default grid has 9 x 17 = 153 centres).
MAX_FEATURES = 100_000
MAX_DIMS = 8
#: The numpy bit generators a checkpoint's random state may name.
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")


def write_atomic(path: Path, data: bytes) -> None:
    """Through :mod:`badminton_twin.atomic` (the umask's mode), creating the folder if needed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, data)


def read_bytes(path: Path, what: str) -> bytes:
    path = Path(path)
    if not path.is_file():
        raise LearnError(f"{what} file not found: {path}")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise LearnError(f"{what} file {path} is larger than {MAX_FILE_BYTES} bytes")
    return path.read_bytes()


def finite_float(d: dict[str, Any], key: str, where: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise LearnError(f"{where}: {key!r} must be a finite number, got {v!r}")
    return float(v)


def is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_feature_dict(d: Any, where: str) -> dict[str, Any]:
    """``d`` if it is a valid RBF feature description (types, lengths, and a grid of at most
    :data:`MAX_FEATURES` centres), else LearnError naming the key."""
    if not isinstance(d, dict):
        raise LearnError(f"{where}: bad RBF feature description: 'features' must be an object")
    for key in ("low", "high", "n_centres"):
        v = d.get(key)
        if not isinstance(v, list) or not 1 <= len(v) <= MAX_DIMS:
            raise LearnError(
                f"{where}: bad RBF feature description: {key!r} must be a list of 1 to {MAX_DIMS} entries, got {v!r:.80}"
            )
    if not all(is_number(x) for x in d["low"] + d["high"]):
        raise LearnError(f"{where}: bad RBF feature description: 'low' and 'high' must hold finite numbers")
    n = d["n_centres"]
    if not all(isinstance(x, int) and not isinstance(x, bool) and x >= 2 for x in n):
        raise LearnError(
            f"{where}: bad RBF feature description: 'n_centres' must be integers >= 2, got {n!r:.80}"
        )
    if math.prod(n) > MAX_FEATURES:
        raise LearnError(
            f"{where}: bad RBF feature description: a grid of {math.prod(n)} centres (at most {MAX_FEATURES})"
        )
    wf = d.get("width_factor", 1.0)
    if not (is_number(wf) and wf > 0):
        raise LearnError(
            f"{where}: bad RBF feature description: 'width_factor' must be a number > 0, got {wf!r:.80}"
        )
    return d


_FIELD_CHECKS = {
    "float": lambda v: is_number(v),
    "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "str": lambda v: isinstance(v, str),
    "bool": lambda v: isinstance(v, bool),
    "tuple[int, ...]": lambda v: (
        isinstance(v, list | tuple) and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
    ),
    "tuple[float, ...] | None": lambda v: (
        v is None or (isinstance(v, list | tuple) and all(map(is_number, v)))
    ),
}


def check_config_dict(cls: type, d: Any, where: str) -> dict[str, Any]:
    """``d`` if every entry has the type of the field of the configuration dataclass ``cls``
    (a string where a count belongs, a list where an object belongs: LearnError), and the
    RBF grids and theta_init are within bounds."""
    import dataclasses

    if not isinstance(d, dict):
        raise LearnError(f"{where}: the training configuration must be an object, got {type(d).__name__}")
    fields = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    for key, value in d.items():
        if key not in fields:
            raise LearnError(f"{where}: unknown configuration key {key!r}")
        check = _FIELD_CHECKS.get(fields[key])
        if check is not None and not check(value):
            raise LearnError(f"{where}: configuration {key} must be {fields[key]}, got {value!r:.80}")
    for key in ("policy_centres", "value_centres"):
        grid = d.get(key)
        if grid is not None and math.prod(grid) > MAX_FEATURES:
            raise LearnError(
                f"{where}: {key} is a grid of {math.prod(grid)} centres (at most {MAX_FEATURES})"
            )
    ti, mx = d.get("theta_init"), d.get("max_abs_theta", 10.0)
    if ti is not None and is_number(mx) and abs(ti) > mx:
        raise LearnError(f"{where}: |theta_init| = {abs(ti):g} exceeds max_abs_theta = {mx:g}")
    return d


def check_rng_state(state: Any, where: str) -> dict[str, Any]:
    """``state`` if numpy accepts it as the state of one of :data:`BIT_GENERATORS`."""
    if not isinstance(state, dict) or state.get("bit_generator") not in BIT_GENERATORS:
        raise LearnError(f"{where}: missing or unknown random generator state")
    try:
        getattr(np.random, state["bit_generator"])().state = state
    except (TypeError, ValueError, KeyError, OverflowError):
        raise LearnError(f"{where}: the random generator state is malformed") from None
    return state


def no_constant(name: str) -> float:
    """``json.loads(parse_constant=...)``: NaN and Infinity are refused."""
    raise ValueError(f"non-finite number {name}")


#: The task a policy file records (``"task"``): the start and target it was trained for
#: (required) and the reward weights of eq. (9) (optional): the fields of ``twin.ServeTask``.
TASK_TARGET_KEYS = ("start_angle_rad", "start_velocity_rad_s", "hit_angle_rad", "hit_velocity_rad_s")
TASK_WEIGHT_KEYS = ("q_weight", "qdot_weight", "u_weight")


def check_task_record(d: Any, where: str) -> dict[str, float] | None:
    """The ``"task"`` a policy or checkpoint records, its numbers checked (None: it records
    none, a file written before policy files recorded their task)."""
    task = d.get("task") if isinstance(d, dict) else None
    if task is None:
        return None
    if not isinstance(task, dict):
        raise LearnError(f"{where}: 'task' must be an object of the task's fields")
    unknown = sorted(set(task) - set(TASK_TARGET_KEYS) - set(TASK_WEIGHT_KEYS))
    if unknown:
        raise LearnError(f"{where}: 'task' has unknown field {unknown[0]!r:.60}")
    for key in TASK_TARGET_KEYS:
        if key not in task:
            raise LearnError(f"{where}: 'task' lacks {key!r}")
    for key, v in task.items():
        if not (is_number(v) and abs(float(v)) < 1e6):
            raise LearnError(f"{where}: task.{key} must be a finite number, got {v!r:.60}")
    return {k: float(v) for k, v in task.items()}
