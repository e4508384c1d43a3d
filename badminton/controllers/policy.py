"""``--controller policy``: a learned policy (from ``badminton train``) as a serve controller.

The controller outputs the policy's mean action u = psi(q, qdot)^T theta every h (the
policy's sampling time, 0.01 s), and its motion time T, needed to start it at t_h - T, is
measured by running that deterministic policy once in the hit-motion environment on the
nominal twin (the default scene, no model variation) for the serve's task.

A policy file that records the ``twin_fingerprint`` of the twin it was trained on gets a
one-line warning on stderr when the twin it serves on has other physics; files without it
load silently.

A policy file records the ``task`` it was trained for (since issue 28): one of another start
or target (q, qdot) than the serve's is refused in one line, by the check of every file that
drives the robot (:func:`badminton_twin.control.robot_file.check_for_twin`), as plan files
are. A file without it (written before) is served after one warning naming the file.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from badminton_twin.atomic import read_json, write_text_atomic
from badminton_twin.control.robot_file import check_for_twin
from badminton_twin.learn import (
    GaussianPolicy,
    LearnError,
    SwitchingPolicy,
    evaluate_deterministic,
    load_policy,
)
from badminton_twin.twin import HitEnvConfig, StateFeedback, Twin, TwinError, TwinWarning, make_env

EXPORT_KIND = "state_feedback_policy"


def measure_motion_time(
    policy: GaussianPolicy | SwitchingPolicy, task, control_dt_s: float
) -> tuple[float, dict]:
    """Motion time of the deterministic policy on the nominal twin, and the last step's info."""
    env = make_env(HitEnvConfig(task=task, control_dt_s=control_dt_s), Twin())
    ep = evaluate_deterministic(env, policy, env.spec.max_episode_steps if env.spec else 300)
    if not ep.info.get("target_reached"):
        why = (
            "entered a safety buffer"
            if ep.info.get("buffer_entered")
            else "did not reach the hit angle in 3 s"
        )
        raise LearnError(f"the policy {why} on the nominal twin; it cannot be scheduled for a serve")
    return float(ep.info["motion_time_s"]), ep.info


_WARNED_NO_TASK: set[str] = set()


def check_policy_task(policy_file: str | Path, recorded: dict[str, float] | None, task: Any) -> None:
    """Refuse a policy trained for another start or target than ``task``'s (one line naming
    the file and both); a file that records no task warns once (TwinWarning) and is served."""
    if recorded is None:
        if str(policy_file) not in _WARNED_NO_TASK:
            _WARNED_NO_TASK.add(str(policy_file))
            warnings.warn(
                f"policy file {policy_file} records no task (written before policy files recorded "
                "theirs): its start and target are not checked against the serve's",
                TwinWarning,
                stacklevel=2,
            )
        return
    check_for_twin(
        f"policy file {policy_file}",
        None,
        task,
        start=(recorded["start_angle_rad"], recorded["start_velocity_rad_s"]),
        target=(recorded["hit_angle_rad"], recorded["hit_velocity_rad_s"]),
    )


def policy_controller(twin, task, *, policy_file: Path):
    """A :class:`twin.StateFeedback` running the policy in ``policy_file`` (JSON or checkpoint npz):
    a Gaussian RBF policy (mNAC, eNAC) or a switching-curve policy (``--algo switching``).

    The command is the policy's mean action clipped to the drive's range: the drive would
    saturate anything beyond it anyway (as it did while the policy learned, Section IV-B:
    the bound is part of the environment), so the motion is the same, and what is sent to
    the drive respects its bound.
    """
    pf = load_policy(Path(policy_file))
    check_policy_task(policy_file, pf.meta.get("task"), task)
    twin.warn_if_other_physics(policy_file, pf.meta.get("twin_fingerprint"), made="trained")
    policy = pf.policy
    h = pf.control_dt_s if pf.control_dt_s is not None else 0.01
    limit = float(twin.drive_limit_v)
    x = np.zeros(2)
    if isinstance(policy, SwitchingPolicy):
        if {policy.angle_index, policy.velocity_index} != {0, 1}:
            raise LearnError(f"policy file {policy_file} reads other observations than (q, qdot)")
        T, _ = measure_motion_time(policy, task, h)
        act = policy.action

        def u_switching(q: float, qdot: float) -> float:
            x[0], x[1] = q, qdot
            return min(limit, max(-limit, act(x)))

        return StateFeedback(u_switching, h, T, name="policy")
    if policy.features.dim != 2:
        raise LearnError(
            f"policy file {policy_file} expects {policy.features.dim} observations; a serve gives 2 (q, qdot)"
        )
    T, _ = measure_motion_time(policy, task, h)
    feats, theta = policy.features, policy.theta

    def u(q: float, qdot: float) -> float:
        x[0], x[1] = q, qdot
        return min(limit, max(-limit, float(feats(x) @ theta)))

    return StateFeedback(u, h, T, name="policy")


def build(twin: Twin, task: Any, file: Path | None, config: None) -> StateFeedback:
    """The ``policy`` kind: the policy of ``file`` (the registry requires one)."""
    assert file is not None
    return policy_controller(twin, task, policy_file=file)


def export(out: Path, controller: Any, spec: Any) -> tuple[dict[str, Any], list[Path]]:
    """``policy.json`` (the policy file's parameters) in ``out``, and the keys ``controller.json``
    records about it."""
    if not isinstance(controller, StateFeedback):
        raise TwinError(f"export: cannot export a controller of type {type(controller).__name__}")
    if spec.file is None or Path(spec.file).suffix.lower() != ".json":
        raise TwinError("export: a policy is exported from its JSON policy file; this policy has none")
    data = read_json(spec.file, "policy file")
    p = write_text_atomic(out / "policy.json", json.dumps(data, indent=1))
    meta = {
        "kind": EXPORT_KIND,
        "policy_json": p.name,
        "evaluation": "u = policy(q, qdot) every sample_time_s from the encoder reading",
    }
    return meta, [p]


def load(meta_path: Path, meta: dict[str, Any], twin: Any, task: Any) -> StateFeedback:
    """The policy of an export folder, run on ``twin`` for ``task``."""
    if twin is None or task is None:
        raise TwinError("loading an exported policy needs the twin and task it runs on")
    name = meta.get("policy_json")
    if not isinstance(name, str) or Path(name).name != name:
        raise TwinError(f"{meta_path}: policy_json must name a file of the export folder")
    return policy_controller(twin, task, policy_file=meta_path.parent / name)
