"""Policy and checkpoint files: JSON and npz only, never pickle; written atomically.

Policy file (JSON, ``policy.json``)::

    {"format": "badminton-twin/gaussian-rbf-policy", "version": 1,
     "algorithm": "mnac", "env_id": "badminton_twin.twin:BadmintonHit-v0",
     "twin_fingerprint": "0123456789abcdef", "control_dt_s": 0.01,
     "features": {"low": [...], "high": [...], "n_centres": [9, 17], "width_factor": 1.0},
     "theta": [...], "eta": ..., "sigma_min": 0.02, "sigma_max": 0.0667, "learn_sigma": true,
     "sigma": ..., "episodes": 200, "motion_time_s": 0.30, "config": {...}, "seed": 0}

``theta`` has prod(n_centres) entries; u(x) = psi(x)^T theta is the deterministic action.
``motion_time_s`` is the motion time of the deterministic policy measured in the
training environment (null if it never reached the target).

``twin_fingerprint`` (written by ``badminton train`` when the environment is the twin) is
the training twin's ``physics_fingerprint()``.

Checkpoint (npz, ``checkpoint.npz``): arrays ``theta``, ``eta``, ``A``, ``b``, ``z``,
``w_prev`` (empty if none), ``history_<key>`` per :attr:`TrainState.HISTORY_KEYS`, and
``meta``, a JSON string with the format tag, algorithm, episode count, the numpy
generator state, events, configuration, environment id, seed and feature description.
Loaded with ``np.load(allow_pickle=False)``: an object array (pickled content) is refused.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from badminton_twin.atomic import write_bytes_atomic
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF
from badminton_twin.learn.state import TrainState

POLICY_FORMAT = "badminton-twin/gaussian-rbf-policy"
CHECKPOINT_FORMAT = "badminton-twin/checkpoint"
VERSION = 1
MAX_FILE_BYTES = 200 * 1024 * 1024
#: Bounds of a feature grid read from a file (the default grid has 9 x 17 = 153 centres).
MAX_FEATURES = 100_000
MAX_DIMS = 8
#: The numpy bit generators a checkpoint's random state may name.
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")


def _write_atomic(path: Path, data: bytes) -> None:
    """Through :mod:`badminton_twin.atomic` (the umask's mode), creating the folder if needed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, data)


def _read_bytes(path: Path, what: str) -> bytes:
    path = Path(path)
    if not path.is_file():
        raise LearnError(f"{what} file not found: {path}")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise LearnError(f"{what} file {path} is larger than {MAX_FILE_BYTES} bytes")
    return path.read_bytes()


def _finite_float(d: dict[str, Any], key: str, where: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise LearnError(f"{where}: {key!r} must be a finite number, got {v!r}")
    return float(v)


def _is_number(v: Any) -> bool:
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
    if not all(_is_number(x) for x in d["low"] + d["high"]):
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
    if not (_is_number(wf) and wf > 0):
        raise LearnError(
            f"{where}: bad RBF feature description: 'width_factor' must be a number > 0, got {wf!r:.80}"
        )
    return d


_FIELD_CHECKS = {
    "float": lambda v: _is_number(v),
    "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "str": lambda v: isinstance(v, str),
    "bool": lambda v: isinstance(v, bool),
    "tuple[int, ...]": lambda v: (
        isinstance(v, list | tuple) and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
    ),
    "tuple[float, ...] | None": lambda v: (
        v is None or (isinstance(v, list | tuple) and all(map(_is_number, v)))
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
    if ti is not None and _is_number(mx) and abs(ti) > mx:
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


# ---------------------------------------------------------------------- policies
@dataclass
class PolicyFile:
    policy: GaussianPolicy
    meta: dict[str, Any]  #: everything else of the file (algorithm, env_id, motion_time_s, ...)

    @property
    def control_dt_s(self) -> float | None:
        return self.meta.get("control_dt_s")

    @property
    def motion_time_s(self) -> float | None:
        return self.meta.get("motion_time_s")


def policy_to_dict(policy: GaussianPolicy, **meta: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"format": POLICY_FORMAT, "version": VERSION}
    d.update(meta)
    d.update(
        {
            "features": policy.features.to_dict(),
            "theta": policy.theta.tolist(),
            "eta": policy.eta,
            "sigma_min": policy.sigma_min,
            "sigma_max": policy.sigma_max,
            "learn_sigma": policy.learn_sigma,
            "sigma": policy.sigma,
        }
    )
    return d


def save_policy(path: Path, policy: GaussianPolicy, **meta: Any) -> Path:
    """Write the policy as JSON (atomically). ``meta``: JSON-able extras (algorithm, motion_time_s, ...)."""
    text = json.dumps(policy_to_dict(policy, **meta), indent=1, allow_nan=False)
    _write_atomic(Path(path), (text + "\n").encode("utf-8"))
    return Path(path)


def policy_from_dict(d: Any, where: str = "policy") -> PolicyFile:
    if not isinstance(d, dict):
        raise LearnError(f"{where}: expected a JSON object")
    if d.get("format") != POLICY_FORMAT:
        raise LearnError(
            f"{where}: not a policy file (format {d.get('format')!r}, expected {POLICY_FORMAT!r})"
        )
    if d.get("version") != VERSION:
        raise LearnError(f"{where}: unsupported policy file version {d.get('version')!r}")
    for key in ("features", "theta", "eta", "sigma_min", "sigma_max"):
        if key not in d:
            raise LearnError(f"{where}: missing key {key!r}")
    feats = NormalizedRBF.from_dict(check_feature_dict(d["features"], where))
    theta = d["theta"]
    if not isinstance(theta, list) or not all(
        isinstance(t, int | float) and not isinstance(t, bool) for t in theta
    ):
        raise LearnError(f"{where}: 'theta' must be a list of numbers")
    theta = np.array(theta, dtype=np.float64)
    if theta.shape != (feats.n_features,):
        raise LearnError(
            f"{where}: 'theta' has {theta.size} entries, the features {list(feats.n_centres)} need "
            f"{feats.n_features}"
        )
    if not np.all(np.isfinite(theta)):
        raise LearnError(f"{where}: 'theta' holds non-finite values")
    learn_sigma = d.get("learn_sigma", True)
    if not isinstance(learn_sigma, bool):
        raise LearnError(f"{where}: 'learn_sigma' must be true or false, got {learn_sigma!r:.80}")
    lo, hi = _finite_float(d, "sigma_min", where), _finite_float(d, "sigma_max", where)
    if not 0.0 < lo <= hi:
        raise LearnError(f"{where}: need 0 < sigma_min <= sigma_max, got {lo}, {hi}")
    if "config" in d and not isinstance(d["config"], dict):
        raise LearnError(f"{where}: 'config' must be an object")
    policy = GaussianPolicy(feats, theta, _finite_float(d, "eta", where), lo, hi, learn_sigma)
    mt = d.get("motion_time_s")
    if mt is not None and not (_is_number(mt) and 0 < mt <= 60):
        raise LearnError(f"{where}: 'motion_time_s' must be a number in (0, 60] s or null, got {mt!r:.80}")
    dt = d.get("control_dt_s")
    if dt is not None and not (_is_number(dt) and 0 < dt <= 1):
        raise LearnError(f"{where}: 'control_dt_s' must be a number in (0, 1] s or null, got {dt!r:.80}")
    skip = {"features", "theta", "eta", "sigma_min", "sigma_max", "learn_sigma", "format", "version"}
    return PolicyFile(policy, {k: v for k, v in d.items() if k not in skip})


def load_policy(path: Path) -> PolicyFile:
    """Read a policy file (JSON), or the policy inside a checkpoint (npz). Never unpickles."""
    data = _read_bytes(Path(path), "policy")
    if data[:4] == b"PK\x03\x04":
        state, meta = _load_checkpoint_bytes(data, str(path))
        feats = NormalizedRBF.from_dict(meta["features"])
        cfg = meta.get("config", {})
        if not isinstance(cfg, dict):
            raise LearnError(f"checkpoint {path}: the training configuration must be an object")
        pol = GaussianPolicy(
            feats,
            state.theta,
            state.eta,
            float(cfg.get("sigma_min", 0.02)),
            float(cfg.get("sigma_max", 0.0667)),
            cfg.get("sigma_rule", "natural-gradient") == "natural-gradient",
        )
        return PolicyFile(pol, {k: meta.get(k) for k in ("algo", "env_id", "control_dt_s", "seed")})
    if data[:1] == b"\x80":
        raise LearnError(f"policy file {path} looks like a Python pickle; refused (use JSON or npz files)")
    try:
        d = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise LearnError(f"policy file {path} is not valid JSON: {exc}") from None
    except RecursionError:
        raise LearnError(f"policy file {path} is nested too deeply") from None
    return policy_from_dict(d, where=f"policy file {path}")


def _no_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


# ---------------------------------------------------------------------- checkpoints
def save_checkpoint(path: Path, state: TrainState, **meta: Any) -> Path:
    """Write the training state as npz (atomically). ``meta``: JSON-able (config, env_id, features, ...)."""
    m = {
        "format": CHECKPOINT_FORMAT,
        "version": VERSION,
        "algo": state.algo,
        "episode": state.episode,
        "rng_state": state.rng_state,
        "events": state.events,
    }
    m.update(meta)
    arrays: dict[str, np.ndarray] = {
        "theta": np.asarray(state.theta, dtype=np.float64),
        "eta": np.asarray(state.eta, dtype=np.float64),
        "A": np.asarray(state.A, dtype=np.float64),
        "b": np.asarray(state.b, dtype=np.float64),
        "z": np.asarray(state.z, dtype=np.float64),
        "w_prev": np.zeros(0) if state.w_prev is None else np.asarray(state.w_prev, dtype=np.float64),
        "meta": np.array(json.dumps(m, allow_nan=False)),
    }
    for key in TrainState.HISTORY_KEYS:
        arrays[f"history_{key}"] = np.asarray(state.history[key], dtype=np.float64)
    buf = io.BytesIO()
    np.savez(buf, **cast("dict[str, Any]", arrays))
    _write_atomic(Path(path), buf.getvalue())
    return Path(path)


def _read_npz(data: bytes, where: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays and the meta object of a checkpoint, its format checked."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except ValueError as exc:  # object arrays need pickle
        raise LearnError(f"checkpoint {where} holds pickled (object) data; refused: {exc}") from None
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise LearnError(f"checkpoint {where} is not a readable npz file: {exc}") from None
    need = {"theta", "eta", "A", "b", "z", "w_prev", "meta"} | {
        f"history_{k}" for k in TrainState.HISTORY_KEYS
    }
    missing = sorted(need - set(arrays))
    if missing:
        raise LearnError(f"checkpoint {where} lacks {', '.join(missing)}")
    try:
        meta = json.loads(str(arrays["meta"]), parse_constant=_no_constant)
    except ValueError as exc:
        raise LearnError(f"checkpoint {where}: bad meta JSON: {exc}") from None
    except RecursionError:
        raise LearnError(f"checkpoint {where}: meta JSON nested too deeply") from None
    if (
        not isinstance(meta, dict)
        or meta.get("format") != CHECKPOINT_FORMAT
        or meta.get("version") != VERSION
    ):
        raise LearnError(f"checkpoint {where}: not a {CHECKPOINT_FORMAT} v{VERSION} file")
    return arrays, meta


def _check_arrays(arrays: dict[str, np.ndarray], where: str) -> None:
    """Every array float64 and (but the history) finite; theta, A, b, z and eta consistent."""
    for arr_name, arr in arrays.items():
        if arr_name == "meta":
            continue
        if arr.dtype != np.float64:
            raise LearnError(f"checkpoint {where}: {arr_name!r} must be float64, got {arr.dtype}")
        if not arr_name.startswith("history_") and not np.all(np.isfinite(arr)):
            raise LearnError(f"checkpoint {where}: {arr_name!r} holds non-finite values")
    theta, A, b, z = arrays["theta"], arrays["A"], arrays["b"], arrays["z"]
    m = b.shape[0] if b.ndim == 1 else -1
    if theta.ndim != 1 or A.shape != (m, m) or z.shape != (m,) or arrays["eta"].shape != ():
        raise LearnError(
            f"checkpoint {where}: inconsistent shapes theta {theta.shape}, A {A.shape}, "
            f"b {b.shape}, z {z.shape}"
        )


def _load_checkpoint_bytes(data: bytes, where: str) -> tuple[TrainState, dict[str, Any]]:
    arrays, meta = _read_npz(data, where)
    _check_arrays(arrays, where)
    theta = arrays["theta"]
    feats = meta.get("features")
    if not isinstance(feats, dict):
        raise LearnError(f"checkpoint {where}: missing feature description")
    n = NormalizedRBF.from_dict(check_feature_dict(feats, f"checkpoint {where}")).n_features
    if theta.shape != (n,):
        raise LearnError(f"checkpoint {where}: theta has {theta.size} entries, the features need {n}")
    episode = meta.get("episode")
    if isinstance(episode, bool) or not isinstance(episode, int) or episode < 0:
        raise LearnError(f"checkpoint {where}: bad episode count {episode!r}")
    history = {k: arrays[f"history_{k}"].tolist() for k in TrainState.HISTORY_KEYS}
    if any(len(v) != episode for v in history.values()):
        raise LearnError(f"checkpoint {where}: history length differs from the episode count {episode}")
    w_prev = arrays["w_prev"]
    if w_prev.size not in (0, theta.size, theta.size + 1):
        raise LearnError(f"checkpoint {where}: w_prev has a bad size {w_prev.size}")
    rng_state = check_rng_state(meta.get("rng_state"), f"checkpoint {where}")
    events = meta.get("events", [])
    if not isinstance(events, list) or not all(isinstance(e, dict) for e in events):
        raise LearnError(f"checkpoint {where}: 'events' must be a list of objects")
    for key, ok in (("algo", isinstance(meta.get("algo"), str)), ("seed", _seed_ok(meta.get("seed", 0)))):
        if not ok:
            raise LearnError(f"checkpoint {where}: bad {key} {meta.get(key)!r:.80}")
    state = TrainState(
        algo=str(meta.get("algo")),
        episode=episode,
        theta=theta,
        eta=float(arrays["eta"]),
        A=arrays["A"],
        b=arrays["b"],
        z=arrays["z"],
        w_prev=None if w_prev.size == 0 else w_prev,
        rng_state=rng_state,
        history=history,
        events=list(events),
    )
    return state, meta


def _seed_ok(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def load_checkpoint(path: Path) -> tuple[TrainState, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint` (validated; never unpickles)."""
    data = _read_bytes(Path(path), "checkpoint")
    return _load_checkpoint_bytes(data, str(path))
