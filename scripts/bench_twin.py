"""Throughput of the twin, measured side by side in one run (issue 2's benchmark).

* raw MuJoCo: ``mj_step(m, d, nstep=10)`` in C, physics steps per second, in the state the
  environment steps (racket moving, shuttle held in the drop mechanism);
* the environment: ``HitMotionEnv.step`` (10 physics substeps each) and the same through
  ``gym.make`` (with gymnasium's wrappers), as a ratio to raw MuJoCo for the same substeps;
* complete serves per second (drop, bang-bang motion, contact, follow-through, then the
  shuttle's own flight to the floor, ``twin/flight.py``), beside the raw MuJoCo rate of the
  same run, and the same serves without the flight (``ServeConfig(fly_to_floor=False)``,
  the serve before issue 15) interleaved with them: the flight's cost, before/after. The fall before the motion starts is the same for every
  controller: ``ServeRunner`` simulates it once and starts each serve from the cached state,
  so a serve costs its motion, contact substeps (0.125 ms, ``twin/step/stepper.py``) and
  follow-through;
* the same serves with the physics step in Python (``Twin(step="python")``), and with
  everything in Python (``Twin(aero_plugin=False)``: neither the aerodynamics plugin nor
  the C step, ``twin/step/plugin.py``), the twin without its compiled library;
* the plan's profile replayed by a state-feedback controller (the serve's motion loop in
  Python, as for mNAC and MPC policies), with the C step and with the Python step;
* the same complete serves with the default plan (``badminton plan``'s profile, the
  controller a user serves with: one clean hit) interleaved with them.

Each figure is the median of ``--repeats`` interleaved rounds, so a burst of load on this
shared machine hits all three alike. Single thread, one core. Every rate is in CPU time of
this process (``time.process_time``), not wall time: other processes on a loaded machine
slow the wall clock, not the CPU a serve takes. Beside each serve rate, the raw-physics
limit: the serve's MuJoCo steps (motion from the start, contact substeps) at the raw
``mj_step`` rate of the same run, and the serve's share of it: the ratio of the medians, and
round by round (each round's serves against its own raw rate) their median and spread, which
say how far one run's share can be trusted on a shared machine.

    python scripts/bench_twin.py [--repeats 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

from badminton_twin import twin
from badminton_twin.control.twin_plan import plan_controller
from badminton_twin.twin import ServeConfig, ServeRunner, StateFeedback, Twin, nominal_bang_bang


def raw_steps_per_s(env: twin.HitMotionEnv, n_calls: int) -> float:
    tw = env.twin
    m, d = tw.model, tw.data
    env.reset(seed=0)
    d.ctrl[tw.addresses.ctrl_hit] = 0.02
    t0 = time.process_time()
    for _ in range(n_calls):
        mujoco.mj_step(m, d, nstep=10)
    return 10 * n_calls / (time.process_time() - t0)


class StepCount:
    """What one serve simulates, counted on the Python step (the C step takes the same
    decisions): whole 1 ms steps, steps split into contact substeps and their substeps, the
    flight's steps in its own model, and the state of the first contact substep (a state
    to time a raw substep from)."""

    def __init__(self, controller, config: ServeConfig | None = None) -> None:
        from badminton_twin.twin.step.stepper import ShuttleStepper

        tw = Twin(step="python")
        runner = ServeRunner(tw, config)
        runner.run(controller)  # the fall, cached
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        fine, seen = ShuttleStepper._fine_step, {"split": 0, "state": None, "n": 0}

        def counted(stepper, data, n, log):
            seen["split"] += 1
            if seen["state"] is None:
                seen["state"] = np.empty(mujoco.mj_stateSize(stepper.model, spec))
                mujoco.mj_getState(stepper.model, data, seen["state"], spec)
                seen["n"] = n
            fine(stepper, data, n, log)

        ShuttleStepper._fine_step = counted
        try:
            result = runner.run(controller)
        finally:
            ShuttleStepper._fine_step = fine
        start = round(result.score.start_time_s / tw.timestep_s)
        self.steps = result.trace.time_s.size - 1 - start  #: 1 ms steps from the start
        self.split = seen["split"]  #: of which split into substeps
        self.substeps = tw.contacts.substeps_taken
        self.flight_steps = 0 if result.trace.flight is None else result.trace.flight.time_s.size
        self.twin, self.state, self.state_n, self.spec = tw, seen["state"], seen["n"], spec
        self.flight = runner.free_flight

    def raw_substeps_per_s(self, n_calls: int) -> float:
        """Raw mj_step at the contact substep's time step, from the first contact substep's state."""
        m, d = self.twin.model, self.twin.data
        dt = m.opt.timestep
        t = 0.0
        for _ in range(n_calls):
            mujoco.mj_setState(m, d, self.state, self.spec)
            m.opt.timestep = dt / self.state_n
            t0 = time.process_time()
            mujoco.mj_step(m, d, nstep=self.state_n)
            t += time.process_time() - t0
            m.opt.timestep = dt
        return n_calls * self.state_n / t

    def raw_flight_steps_per_s(self, n_calls: int) -> float:
        """Raw mj_step of the flight's model (the shuttle alone, 4 ms steps)."""
        m, d = self.flight.model, self.flight.data
        mujoco.mj_resetData(m, d)
        d.qpos[2] = 1e6  # far up: a fall that never ends in the timing
        d.qpos[3] = 1.0
        t0 = time.process_time()
        for _ in range(n_calls):
            mujoco.mj_step(m, d, nstep=10)
        return 10 * n_calls / (time.process_time() - t0)


def env_steps_per_s(env: gym.Env, n_calls: int) -> float:
    env.reset(seed=0)
    a = np.array([0.02])
    t0 = time.process_time()
    for _ in range(n_calls):
        env.step(a)
    return n_calls / (time.process_time() - t0)


def serves_per_s(runner: ServeRunner, controller, n: int) -> float:
    t0 = time.process_time()
    for _ in range(n):
        runner.run(controller)
    return n / (time.process_time() - t0)


def feedback_serves_per_s(runner: ServeRunner, profile, n: int) -> float:
    """The plan's profile replayed by a state-feedback controller, which the serve cannot
    run in C (its motion loop stays in Python, calling the controller every step)."""

    def replay() -> StateFeedback:
        samples = iter(profile.voltages_v.tolist())
        return StateFeedback(lambda q, qdot: next(samples, 0.0), profile.control_dt_s, profile.motion_time_s)

    controllers = [replay() for _ in range(n)]
    t0 = time.process_time()
    for c in controllers:
        runner.run(c)
    return n / (time.process_time() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    bare = twin.HitMotionEnv()
    wrapped = gym.make(twin.ENV_ID)
    tw = Twin()
    runner = ServeRunner(tw)
    no_flight = ServeRunner(Twin(), ServeConfig(fly_to_floor=False))
    python_aero = ServeRunner(Twin(aero_plugin=False))  # no compiled library: all in Python
    python_step = ServeRunner(Twin(step="python"))  # the compiled aerodynamics, the Python step
    task = runner.config.task
    ctrl = nominal_bang_bang(tw, task)
    plan = plan_controller(tw, task)
    # 45 env steps = 0.45 s: at 0.02 V the racket reaches neither the hit angle nor a buffer (0.55 s)
    n_env = 45
    rows: dict[str, list[float]] = {
        "raw": [],
        "env": [],
        "env_wrapped": [],
        "serves": [],
        "no_flight": [],
        "plan": [],
        "python_aero": [],
        "python_step": [],
        "feedback": [],
        "feedback_python_step": [],
        "raw_substeps": [],
        "raw_flight": [],
    }
    counts = StepCount(ctrl)
    serves_per_s(runner, ctrl, 3)  # warm up
    serves_per_s(no_flight, ctrl, 3)
    serves_per_s(python_aero, ctrl, 3)
    serves_per_s(python_step, ctrl, 3)
    round_raw: list[float] = []  #: each round's median raw rate (its own raw-physics limit)
    for _ in range(args.repeats):
        for _ in range(20):
            rows["raw"].append(raw_steps_per_s(bare, n_env))
            rows["env"].append(env_steps_per_s(bare, n_env))
            rows["env_wrapped"].append(env_steps_per_s(wrapped, n_env))
            rows["raw_substeps"].append(counts.raw_substeps_per_s(n_env))
            rows["raw_flight"].append(counts.raw_flight_steps_per_s(n_env))
        round_raw.append(statistics.median(rows["raw"][-20:]))
        rows["serves"].append(serves_per_s(runner, ctrl, 40))
        rows["no_flight"].append(serves_per_s(no_flight, ctrl, 40))
        rows["plan"].append(serves_per_s(runner, plan, 40))
        rows["python_aero"].append(serves_per_s(python_aero, ctrl, 40))
        rows["python_step"].append(serves_per_s(python_step, ctrl, 40))
        rows["feedback"].append(feedback_serves_per_s(runner, plan, 40))
        rows["feedback_python_step"].append(feedback_serves_per_s(python_step, plan, 40))
    med = {k: statistics.median(v) for k, v in rows.items()}
    steps_per_serve = runner.run(ctrl).trace.time_s.size - 1
    motion_steps = steps_per_serve - runner.run(ctrl).score.start_time_s / tw.timestep_s
    substeps = tw.contacts.substeps_taken
    plan_result = runner.run(plan)
    plan_substeps = tw.contacts.substeps_taken
    plan_steps = plan_result.trace.time_s.size - 1 - plan_result.score.start_time_s / tw.timestep_s
    limit = med["raw"] / (motion_steps + substeps)  # serves/s if a serve cost only its mj_steps
    # the steps it simulates, each at its own raw rate: the whole steps (a split step is its
    # substeps), the contact substeps, the flight's steps in the shuttle's own model
    whole = counts.steps - counts.split
    honest_s = (
        whole / med["raw"] + counts.substeps / med["raw_substeps"] + counts.flight_steps / med["raw_flight"]
    )
    plan_limit = med["raw"] / (plan_steps + plan_substeps)
    # the shares round by round (each round's serves against its own raw rate): their median
    # and spread say how far one run's share can be trusted on this machine
    shares = {
        "serve": [s * (motion_steps + substeps) / r for s, r in zip(rows["serves"], round_raw, strict=True)],
        "plan": [s * (plan_steps + plan_substeps) / r for s, r in zip(rows["plan"], round_raw, strict=True)],
    }
    spread = {k: (statistics.median(v), min(v), max(v)) for k, v in shares.items()}
    out = {
        "raw_mujoco_steps_per_s": med["raw"],
        "env_steps_per_s": med["env"],
        "env_ratio_to_raw": med["env"] * 10 / med["raw"],
        "gym_make_env_steps_per_s": med["env_wrapped"],
        "gym_make_env_ratio_to_raw": med["env_wrapped"] * 10 / med["raw"],
        "serves_per_s": med["serves"],
        "serves_without_flight_per_s": med["no_flight"],
        "plan_serves_per_s": med["plan"],
        "python_aero_serves_per_s": med["python_aero"],
        "python_step_serves_per_s": med["python_step"],
        "feedback_serves_per_s": med["feedback"],
        "feedback_python_step_serves_per_s": med["feedback_python_step"],
        "aero_plugin": tw.stepper.aero.compiled,
        "compiled_step": tw.stepper.native is not None,
        "step_backend": tw.stepper.backend,
        "plan_contact_substeps_per_serve": plan_substeps,
        "flight_steps_per_serve": int(runner.run(ctrl).trace.flight.time_s.size - 1),
        "physics_steps_per_serve": steps_per_serve,
        "simulated_steps_per_serve": motion_steps,
        "contact_substeps_per_serve": substeps,
        "serve_ms": 1e3 / med["serves"],
        "serve_physics_share": (motion_steps + substeps) / med["raw"] * med["serves"],
        "raw_physics_limit_serves_per_s": limit,
        "plan_raw_physics_limit_serves_per_s": plan_limit,
        "plan_serve_physics_share": med["plan"] / plan_limit,
        "whole_steps_per_serve": whole,
        "split_steps_per_serve": counts.split,
        "raw_contact_substeps_per_s": med["raw_substeps"],
        "raw_flight_steps_per_s": med["raw_flight"],
        "serve_physics_share_rounds": shares["serve"],
        "serve_physics_share_round_median": spread["serve"][0],
        "plan_serve_physics_share_rounds": shares["plan"],
        "plan_serve_physics_share_round_median": spread["plan"][0],
        "simulated_physics_limit_serves_per_s": 1.0 / honest_s,
        "serve_simulated_physics_share": med["serves"] * honest_s,
        "timing": "CPU time of this process (time.process_time)",
    }
    if args.json:
        print(json.dumps(out))
        return
    print("rates in CPU time (time.process_time), medians of interleaved rounds")
    print(f"raw MuJoCo (mj_step nstep=10)   {out['raw_mujoco_steps_per_s']:10.0f} physics steps/s")
    print(
        f"HitMotionEnv.step               {out['env_steps_per_s']:10.0f} env steps/s   "
        f"ratio to raw {out['env_ratio_to_raw']:.3f}  (target >= 0.8)"
    )
    print(
        f"gym.make(BadmintonHit-v0).step  {out['gym_make_env_steps_per_s']:10.0f} env steps/s   "
        f"ratio to raw {out['gym_make_env_ratio_to_raw']:.3f}"
    )
    print(
        f"complete serves                 {out['serves_per_s']:10.1f} serves/s      "
        f"{out['serve_ms']:.2f} ms each, {steps_per_serve} physics steps of which {motion_steps:.0f} "
        f"simulated (the fall is cached) and {substeps} contact substeps "
        f"({100 * out['serve_physics_share']:.0f} % of it in mj_step)  (target >= 300); "
        f"raw-physics limit {limit:.1f} serves/s, {out['serve_physics_share']:.3f} of it "
        f"(round by round: median {spread['serve'][0]:.3f}, {spread['serve'][1]:.3f}-{spread['serve'][2]:.3f} "
        f"over {args.repeats} rounds)"
    )
    print(
        f"  every simulated step at its own raw rate: {whole} whole steps at the raw rate, "
        f"{substeps} contact substeps (of {counts.split} split steps) at {out['raw_contact_substeps_per_s']:.0f}/s "
        f"(raw, from the first contact's state), {counts.flight_steps} flight steps at "
        f"{out['raw_flight_steps_per_s']:.0f}/s: limit {out['simulated_physics_limit_serves_per_s']:.1f} serves/s, "
        f"{out['serve_simulated_physics_share']:.3f} of it"
    )
    print(
        f"  the same without the flight    {out['serves_without_flight_per_s']:10.1f} serves/s      "
        f"(before issue 15; the flight adds {out['flight_steps_per_serve']} steps of the shuttle alone, "
        f"{1e3 / out['serves_per_s'] - 1e3 / out['serves_without_flight_per_s']:.2f} ms)"
    )
    print(
        f"  the same, step in Python         {out['python_step_serves_per_s']:8.1f} serves/s      "
        f"(the compiled aerodynamics, ShuttleStepper.step in Python instead of "
        f"twin/step/stepper.c: x{out['serves_per_s'] / out['python_step_serves_per_s']:.2f})"
    )
    print(
        f"  the same, all in Python          {out['python_aero_serves_per_s']:8.1f} serves/s      "
        f"(Twin(aero_plugin=False), no compiled library; the library is "
        f"{'in use' if out['aero_plugin'] and out['compiled_step'] else 'NOT installed'}: "
        f"x{out['serves_per_s'] / out['python_aero_serves_per_s']:.2f})"
    )
    print(
        f"  the plan replayed by feedback    {out['feedback_serves_per_s']:8.1f} serves/s      "
        f"(StateFeedback: the motion loop in Python; with the step in Python too "
        f"{out['feedback_python_step_serves_per_s']:.1f}/s)"
    )
    print(
        f"complete serves, default plan      {out['plan_serves_per_s']:10.1f} serves/s      "
        f"{1e3 / out['plan_serves_per_s']:.2f} ms each, {plan_substeps} contact substeps; "
        f"raw-physics limit {plan_limit:.1f} serves/s, {out['plan_serve_physics_share']:.3f} of it "
        f"(round by round: median {spread['plan'][0]:.3f}, {spread['plan'][1]:.3f}-{spread['plan'][2]:.3f})"
    )


if __name__ == "__main__":
    main()
