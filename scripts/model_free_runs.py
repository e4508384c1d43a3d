"""One seed of ``bench_model_free.py``: each learner trained, measured and validated (a worker).

Learners (``--learners``):

* ``switching``: ``badminton train --algo switching`` (SwitchingConfig's defaults) on
  ``BadmintonHitMinTime-v0``, ``episodes`` episodes, every rollout counted;
* ``mnac-min``: mNAC with the paper's settings on ``BadmintonHitMinTime-v0``, its episodes
  perturbed as the switching learner's exploring ones (``learn.perturbed_env.PerturbedEnv``
  with ``SwitchingConfig``'s perturbation sizes), ``episodes`` episodes;
* ``mnac``: the earlier table's mNAC on eq. (9) (``BadmintonHit-v0``, 200 and ``mnac_episodes``)
  and ``two-step`` (those 200, then mNAC on the time-optimal task).

Episodes to 5 %: the first episode whose learned policy is within 5 % of T* with
|hit velocity error| <= 0.3 rad/s (switching: every learned policy is an episode of the run;
mNAC: the deterministic policy measured every ``check_every`` episodes, outside the count).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from badminton_twin.learn import (
    GaussianPolicy,
    MNACConfig,
    SwitchingConfig,
    evaluate_deterministic,
    make_env,
    save_policy,
    train_mnac,
    train_switching,
)
from badminton_twin.learn.actor import build_policy
from badminton_twin.learn.perturbed_env import with_switching_perturbations
from badminton_twin.learn.state import initial_state

EQ9 = "badminton_twin.twin:BadmintonHit-v0"
MIN_TIME = "badminton_twin.twin:BadmintonHitMinTime-v0"
TOL = 0.05  # within 5 % of T*
V_TOL = 0.3  # validation's hit velocity tolerance
V_HIT = 3.0  # the task's hit velocity


def good(T: float, v: float, t_star: float) -> bool:
    return math.isfinite(T) and (1 + TOL) * t_star >= T and abs(v - V_HIT) <= V_TOL


class Checker:
    """The deterministic mNAC policy measured every ``every`` episodes (not counted as episodes)."""

    def __init__(self, env_id: str, policy0: GaussianPolicy, every: int, t_star: float, offset: int = 0):
        self.env, self.p, self.every = make_env(env_id), policy0.copy(), every
        self.t_star, self.offset = t_star, offset
        self.first: int | None = None

    def __call__(self, st: Any, row: dict) -> None:
        if self.first is not None or st.episode % self.every:
            return
        self.p.theta, self.p.eta = st.theta.copy(), st.eta
        ev = evaluate_deterministic(self.env, self.p, 300)
        T, v = ev.info.get("motion_time_s", math.nan), ev.info.get("hit_velocity_rad_s", math.nan)
        if ev.info.get("target_reached") and good(T, v, self.t_star):
            self.first = self.offset + st.episode


def measure(policy: Any, env_id: str) -> dict[str, Any]:
    env = make_env(env_id)
    ev = evaluate_deterministic(env, policy, 300)
    env.close()
    v = ev.info.get("hit_velocity_rad_s", math.nan)
    return {
        "T": ev.info.get("motion_time_s", math.nan) if ev.info.get("target_reached") else math.nan,
        "v_hit": v,
        "v_error": v - V_HIT if v is not None else math.nan,
        "env_return": ev.total_reward,
    }


def serve_and_validate(policy: Any, path: Path, validate: bool) -> dict[str, Any]:
    """Interception in one serve and the full ``badminton validate`` verdict (one worker)."""
    from badminton_twin.controllers.policy import policy_controller
    from badminton_twin.study import ControllerSpec
    from badminton_twin.twin import ServeRunner, ServeTask, Twin, TwinError
    from badminton_twin.validation import validate_controller

    # every environment of this script has the default task: the record the serve checks
    save_policy(path, policy, control_dt_s=0.01, algorithm="bench", task=dataclasses.asdict(ServeTask()))
    twin = Twin()
    out: dict[str, Any] = {"intercepted": None, "passed": None, "success_rate": None, "failed_checks": None}
    try:
        ctrl = policy_controller(twin, ServeTask(), policy_file=path)
        out["intercepted"] = bool(ServeRunner(twin).run(ctrl, np.random.default_rng(0)).score.intercepted)
    except (ValueError, TwinError) as exc:  # cannot be scheduled (too slow, or never hits)
        out["note"] = str(exc)
        out["intercepted"], out["passed"] = False, False if validate else None
        out["failed_checks"] = [f"the serve cannot run: {exc}"[:120]]
        return out
    if validate:
        rep = validate_controller(ControllerSpec("policy", "policy", str(path)), workers=1, keep_worst=False)
        out.update(
            passed=rep.passed,
            success_rate=rep.success_rate,
            failed_checks=[c.name for c in rep.checks if not c.passed],
        )
    return out


def run_switching(seed: int, opts: dict[str, Any], t_star: float, tmp: Path) -> dict[str, Any]:
    env = make_env(MIN_TIME)
    t0 = time.process_time()
    res = train_switching(env, SwitchingConfig(), opts["episodes"], seed=seed)
    cpu = time.process_time() - t0
    h = res.state.history
    T, V = np.array(h["policy_motion_time_s"]), np.array(h["policy_hit_velocity_rad_s"])
    ok = [i for i in range(T.size) if good(T[i], V[i], t_star)]
    row = {"learner": "switching", "seed": seed, "episodes": res.state.episode, "train_cpu_s": cpu}
    row["episodes_to_5pct"] = ok[0] + 1 if ok else None
    row["T_200"] = float(T[min(199, T.size - 1)])
    row.update(measure(res.policy, MIN_TIME))
    row.update(serve_and_validate(res.policy, tmp / f"switching_{seed}.json", opts["validate"]))
    return row


def run_mnac_min(seed: int, opts: dict[str, Any], t_star: float, tmp: Path) -> dict[str, Any]:
    env = with_switching_perturbations(make_env(MIN_TIME))
    cfg = MNACConfig()
    policy0, _phi = build_policy(env, cfg)
    check = Checker(MIN_TIME, policy0, opts["check_every"], t_star)
    t0 = time.process_time()
    res = train_mnac(env, cfg, opts["episodes"], seed=seed, callback=check)
    row = {"learner": "mnac-min", "seed": seed, "episodes": opts["episodes"]}
    row.update(train_cpu_s=time.process_time() - t0, episodes_to_5pct=check.first)
    row.update(measure(res.policy, MIN_TIME))
    row["T_200"] = row["T"]
    row.update(serve_and_validate(res.policy, tmp / f"mnac_min_{seed}.json", opts["validate"]))
    return row


def run_mnac_eq9(seed: int, opts: dict[str, Any], t_star: float, tmp: Path) -> list[dict[str, Any]]:
    """The earlier table: mNAC on eq. (9) (200 and ``mnac_episodes``) and the two-step learner."""
    env = make_env(EQ9)
    cfg = MNACConfig()
    policy0, _phi = build_policy(env, cfg)
    check = Checker(EQ9, policy0, opts["check_every"], t_star)
    t0 = time.process_time()
    first = train_mnac(env, cfg, 200, seed=seed, callback=check)
    p200 = first.policy.copy()
    longer = train_mnac(env, cfg, opts["mnac_episodes"], seed=seed, state=first.state, callback=check)
    m200 = measure(p200, EQ9)
    row = {"learner": "mnac-eq9", "seed": seed, "episodes": opts["mnac_episodes"]}
    row.update(episodes_to_5pct=check.first, T_200=m200["T"], eq9_return_200=m200["env_return"])
    row.update(measure(longer.policy, EQ9))
    row["eq9_return_end"], row["train_cpu_s"] = row["env_return"], time.process_time() - t0
    row.update(serve_and_validate(p200, tmp / f"mnac_{seed}.json", opts["validate"]))
    env2 = make_env(MIN_TIME)
    cfg2 = MNACConfig(alpha=opts["two_step_alpha"])
    pol2, phi2 = build_policy(env2, cfg2)
    pol2.theta, pol2.eta = p200.theta.copy(), p200.eta
    state = initial_state(
        "mnac", pol2, pol2.n_params + phi2.n_features, cfg2.delta, np.random.default_rng(seed)
    )
    check2 = Checker(MIN_TIME, pol2, opts["check_every"], t_star, offset=200)
    check2.first = check.first if check.first is not None and check.first <= 200 else None
    n2 = opts["two_step_episodes"]
    mid = train_mnac(env2, cfg2, min(200, n2), seed=seed, state=state, callback=check2)
    T_at_400 = measure(mid.policy, MIN_TIME)["T"]
    second = train_mnac(env2, cfg2, n2, seed=seed, state=mid.state, callback=check2)
    two = {"learner": "two-step", "seed": seed, "episodes": 200 + n2}
    two.update(episodes_to_5pct=check2.first, T_200=m200["T"], T_400=T_at_400)
    two.update(measure(second.policy, MIN_TIME))
    two.update(serve_and_validate(second.policy, tmp / f"two_{seed}.json", opts["validate"]))
    return [row, two]


def run_seed(seed: int, opts: dict[str, Any], t_star: float) -> list[dict[str, Any]]:
    """Every learner of ``opts["learners"]`` on one seed (the pool's task)."""
    rows: list[dict[str, Any]] = []
    with threadpool_limits(limits=1, user_api="blas"), tempfile.TemporaryDirectory() as tmp:
        if "switching" in opts["learners"]:
            rows.append(run_switching(seed, opts, t_star, Path(tmp)))
        if "mnac-min" in opts["learners"]:
            rows.append(run_mnac_min(seed, opts, t_star, Path(tmp)))
        if "mnac" in opts["learners"]:
            rows.extend(run_mnac_eq9(seed, opts, t_star, Path(tmp)))
    return rows
