"""Policy files: JSON only, never pickle; written atomically (checkpoints: :mod:`checkpoint_io`).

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

``task`` (written by ``badminton train`` and compare's trainings since issue 28) is the task
the policy was trained for: ``start_angle_rad``, ``start_velocity_rad_s``, ``hit_angle_rad``,
``hit_velocity_rad_s`` (and the eq. (9) weights); a serve refuses a policy of another start or
target (``badminton_twin.controllers.policy``). A file without it (written before) loads with
one warning. Checkpoints record the same ``task`` in their meta.

Switching policy file (JSON, ``--algo switching``): the same envelope with
``"format": "badminton-twin/switching-policy"`` and, instead of features and theta,
``"policy": {"accel_rad_s2", "velocity_rad_s", "gain_per_rad_s", "u_low", "u_high",
"target_angle", "angle_index", "velocity_index"}`` (:class:`SwitchingPolicy`).
:func:`load_policy` reads both kinds; ``PolicyFile.policy`` is then a
:class:`GaussianPolicy` or a :class:`SwitchingPolicy`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.learn.checkpoint_io import checkpoint_from_bytes
from badminton_twin.learn.errors import LearnError
from badminton_twin.learn.features import GaussianPolicy, NormalizedRBF
from badminton_twin.learn.file_checks import (
    POLICY_FORMAT,
    SWITCHING_POLICY_FORMAT,
    VERSION,
    check_feature_dict,
    check_task_record,
    finite_float,
    is_number,
    no_constant,
    read_bytes,
    write_atomic,
)
from badminton_twin.learn.switching_policy import SwitchingPolicy


# ---------------------------------------------------------------------- policies
@dataclass
class PolicyFile:
    policy: GaussianPolicy | SwitchingPolicy
    meta: dict[str, Any]  #: everything else of the file (algorithm, env_id, motion_time_s, ...)

    @property
    def control_dt_s(self) -> float | None:
        return self.meta.get("control_dt_s")

    @property
    def motion_time_s(self) -> float | None:
        return self.meta.get("motion_time_s")


def policy_to_dict(policy: GaussianPolicy | SwitchingPolicy, **meta: Any) -> dict[str, Any]:
    if isinstance(policy, SwitchingPolicy):
        return {"format": SWITCHING_POLICY_FORMAT, "version": VERSION, **meta, "policy": policy.to_dict()}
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


def save_policy(path: Path, policy: GaussianPolicy | SwitchingPolicy, **meta: Any) -> Path:
    """Write the policy as JSON (atomically). ``meta``: JSON-able extras (algorithm, motion_time_s, ...)."""
    text = json.dumps(policy_to_dict(policy, **meta), indent=1, allow_nan=False)
    write_atomic(Path(path), (text + "\n").encode("utf-8"))
    return Path(path)


def task_record(env: Any) -> dict[str, dict[str, float]]:
    """``{"task": ...}``: the task a gymnasium ``env`` trains for (its ``config.task``, every
    field of the dataclass), which the policy file records and a serve checks; empty for an
    environment without one."""
    import dataclasses

    task = getattr(getattr(getattr(env, "unwrapped", env), "config", None), "task", None)
    if task is None or not dataclasses.is_dataclass(task) or isinstance(task, type):
        return {}
    return {"task": {k: float(v) for k, v in dataclasses.asdict(task).items()}}


def _check_meta(d: dict[str, Any], where: str) -> None:
    """The motion time and control period a policy file records: numbers in range, or null."""
    mt = d.get("motion_time_s")
    if mt is not None and not (is_number(mt) and 0 < mt <= 60):
        raise LearnError(f"{where}: 'motion_time_s' must be a number in (0, 60] s or null, got {mt!r:.80}")
    dt = d.get("control_dt_s")
    if dt is not None and not (is_number(dt) and 0 < dt <= 1):
        raise LearnError(f"{where}: 'control_dt_s' must be a number in (0, 1] s or null, got {dt!r:.80}")
    check_task_record(d, where)


def switching_policy_from_dict(d: dict[str, Any], where: str) -> PolicyFile:
    if d.get("version") != VERSION:
        raise LearnError(f"{where}: unsupported policy file version {d.get('version')!r}")
    policy = SwitchingPolicy.from_dict(d.get("policy"), where)
    _check_meta(d, where)
    return PolicyFile(policy, {k: v for k, v in d.items() if k not in ("policy", "format", "version")})


def policy_from_dict(d: Any, where: str = "policy") -> PolicyFile:
    if not isinstance(d, dict):
        raise LearnError(f"{where}: expected a JSON object")
    if d.get("format") == SWITCHING_POLICY_FORMAT:
        return switching_policy_from_dict(d, where)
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
    lo, hi = finite_float(d, "sigma_min", where), finite_float(d, "sigma_max", where)
    if not 0.0 < lo <= hi:
        raise LearnError(f"{where}: need 0 < sigma_min <= sigma_max, got {lo}, {hi}")
    if "config" in d and not isinstance(d["config"], dict):
        raise LearnError(f"{where}: 'config' must be an object")
    policy = GaussianPolicy(feats, theta, finite_float(d, "eta", where), lo, hi, learn_sigma)
    _check_meta(d, where)
    skip = {"features", "theta", "eta", "sigma_min", "sigma_max", "learn_sigma", "format", "version"}
    return PolicyFile(policy, {k: v for k, v in d.items() if k not in skip})


def load_policy(path: Path) -> PolicyFile:
    """Read a policy file (JSON), or the policy inside a checkpoint (npz). Never unpickles."""
    data = read_bytes(Path(path), "policy")
    if data[:4] == b"PK\x03\x04":
        state, meta = checkpoint_from_bytes(data, str(path))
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
        kept = {k: meta.get(k) for k in ("algo", "env_id", "control_dt_s", "seed")}
        task = check_task_record(meta, f"checkpoint {path}")
        return PolicyFile(pol, kept if task is None else {**kept, "task": task})
    if data[:1] == b"\x80":
        raise LearnError(f"policy file {path} looks like a Python pickle; refused (use JSON or npz files)")
    try:
        d = json.loads(data.decode("utf-8"), parse_constant=no_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise LearnError(f"policy file {path} is not valid JSON: {exc}") from None
    except RecursionError:
        raise LearnError(f"policy file {path} is nested too deeply") from None
    return policy_from_dict(d, where=f"policy file {path}")
