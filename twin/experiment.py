"""An identification experiment played on the twin: a reference through a loop into the drive.

The loop the stand-in robot (``badminton excite --run-on-twin``) runs, on the full twin or
on :class:`HitAxis`, the hit axis alone that the calibration's replay (:mod:`.replay`) drives,
so a log made on the twin and its replay differ only by the physics and the sensor. Three loop laws, all evaluated on the measured (q, qdot) at the
log's sample rate, the hit axis alone (the other axes locked)::

    open          u = ref
    pd_position   u = ref - kp (q - centre) - kd qdot          (ref in V, injected at the drive)
    pi_velocity   e = ref - qdot,  u = kp e + ki int e          (ref in rad/s; anti-windup)

The drive applies the command ``drive_delay_steps`` physics steps later (the transport delay
of :class:`.serve.ServeConfig`); a fractional delay ``n + a`` interpolates between the
commands n and n + 1 steps back (the calibration's continuous search; a robot's is whole).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np

from badminton_twin.twin._assets import default_scene_path
from badminton_twin.twin.errors import TwinError, require_finite, require_non_negative
from badminton_twin.twin.model import Twin
from badminton_twin.twin.sensors import Encoder, EncoderConfig

LoopKind = Literal["open", "pd_position", "pi_velocity"]
LOOP_KINDS: tuple[str, ...] = ("open", "pd_position", "pi_velocity")


@dataclass(frozen=True)
class ExperimentLoop:
    """The loop around the reference (gains in V per rad, V s/rad, V/rad; centre in rad)."""

    kind: LoopKind = "open"
    kp: float = 0.0
    kd: float = 0.0
    ki: float = 0.0
    centre_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in LOOP_KINDS:
            raise TwinError(f"loop kind must be one of {', '.join(LOOP_KINDS)}, got {self.kind!r}")
        for name in ("kp", "kd", "ki"):
            require_non_negative(f"loop {name}", getattr(self, name))
        require_finite("loop centre_rad", self.centre_rad)

    def to_dict(self) -> dict[str, float | str]:
        return {"kind": self.kind, "kp": self.kp, "kd": self.kd, "ki": self.ki, "centre_rad": self.centre_rad}


def reduced_spec(scene_path: str | Path | None = None) -> mujoco.MjSpec:
    """The scene's spec without the shuttle, the rail and roll joints, the other actuators, the
    sensors and equalities; every geom without contacts (:class:`HitAxis` before its geoms go)."""
    spec = mujoco.MjSpec.from_file(str(Path(scene_path) if scene_path is not None else default_scene_path()))
    try:
        spec.delete(spec.body("shuttle"))
        for j in ("rail", "roll"):
            spec.delete(spec.joint(j))
        for act in list(spec.actuators):
            if act.name != "hit_motor":
                spec.delete(act)
        for sensor in list(spec.sensors):
            spec.delete(sensor)
        for eq in list(spec.equalities):
            spec.delete(eq)
        for geom in list(spec.geoms):
            geom.contype = 0
            geom.conaffinity = 0
    except (ValueError, AttributeError, TypeError) as exc:
        raise TwinError(
            f"cannot reduce the scene to its hit axis: {' '.join(str(exc).split())[:200]}"
        ) from None
    return spec


class HitAxis:
    """The hit axis alone, for fast replays: the twin's MJCF with the shuttle, the linear and
    rotation axes (their joints: the bodies welded, as the locks hold them) and every contact
    removed. Over a 10 s log it follows the full twin (axes locked) to about 3e-7 rad.

    What no replay reads goes too, to make a physics step cheaper (about 25 %, to the last bit
    the same motion): every geom, site, camera and light (each body keeps the mass and inertia
    the twin compiles, stated explicitly); the contact and sensor stages and the constraint
    islands (the axis is one kinematic tree: one island) are disabled."""

    def __init__(self, scene_path: str | Path | None = None) -> None:
        spec = reduced_spec(scene_path)
        try:
            self.model = _without_geoms(spec, spec.compile())
        except (ValueError, AttributeError, TypeError) as exc:
            raise TwinError(
                f"cannot reduce the scene to its hit axis: {' '.join(str(exc).split())[:200]}"
            ) from None
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.hit_qpos = int(m.joint("hit").qposadr[0])
        self.hit_qvel = int(m.joint("hit").dofadr[0])
        self.ctrl_hit = int(m.actuator("hit_motor").id)
        lo, hi = m.actuator_ctrlrange[self.ctrl_hit]
        self.drive_limit_v = float(min(-lo, hi))
        lo, hi = m.jnt_range[m.joint("hit").id]
        self.hit_range_rad = (float(lo), float(hi))
        self.timestep_s = float(m.opt.timestep)

    def prepare(self, q_rad: float, qdot_rad_s: float) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.hit_qpos] = q_rad
        self.data.qvel[self.hit_qvel] = qdot_rad_s
        mujoco.mj_forward(self.model, self.data)


def _without_geoms(spec: mujoco.MjSpec, compiled: mujoco.MjModel) -> mujoco.MjModel:
    """``spec`` without geoms, sites, cameras and lights, each body's inertia as ``compiled``
    has it (from its geoms, where the MJCF states none), contact, sensors and islands disabled."""
    for body in spec.bodies:
        if body.name == "world":
            continue
        i = compiled.body(body.name).id
        body.explicitinertial = True
        body.mass = float(compiled.body_mass[i])
        body.ipos = compiled.body_ipos[i].copy()
        body.iquat = compiled.body_iquat[i].copy()
        body.inertia = compiled.body_inertia[i].copy()
    for item in [*spec.geoms, *spec.sites, *spec.cameras, *spec.lights]:
        spec.delete(item)
    model = spec.compile()
    off = mujoco.mjtDisableBit
    model.opt.disableflags |= off.mjDSBL_CONTACT | off.mjDSBL_SENSOR | off.mjDSBL_ISLAND  # one tree
    return model


class _TwinAxis:
    """The full twin, axes locked, behind :class:`HitAxis`'s interface."""

    def __init__(self, twin: Twin) -> None:
        a = twin.addresses
        self.twin, self.model, self.data = twin, twin.model, twin.data
        self.hit_qpos, self.hit_qvel, self.ctrl_hit = a.hit_qpos, a.hit_qvel, a.ctrl_hit
        self.drive_limit_v, self.hit_range_rad, self.timestep_s = (
            twin.drive_limit_v,
            twin.hit_range_rad,
            twin.timestep_s,
        )

    def prepare(self, q_rad: float, qdot_rad_s: float) -> None:
        self.twin.reset(q_rad)
        self.twin.set_hit_state(q_rad, qdot_rad_s)
        self.twin.lock_axes(True)


@dataclass(frozen=True)
class ExperimentRun:
    """What the experiment produced, one sample per reference sample (the state before the
    steps that apply the command)."""

    u_v: np.ndarray  #: the command (what a robot's controller logs)
    q_rad: np.ndarray  #: the measured angle
    qdot_rad_s: np.ndarray  #: the measured velocity
    q_true_rad: np.ndarray  #: the physics' angle (equal to q_rad with an ideal sensor)
    saturated: np.ndarray  #: bool, the command beyond the drive limit


def run_experiment(
    twin: Twin | HitAxis,
    ref: np.ndarray,
    loop: ExperimentLoop,
    sample_time_s: float,
    *,
    start: tuple[float, float] = (0.0, 0.0),
    drive_delay_steps: float = 0.0,
    encoder: EncoderConfig | None = None,
    rng: np.random.Generator | None = None,
) -> ExperimentRun:
    """Play ``ref`` through ``loop`` on ``twin`` from ``start`` = (q, qdot) at rest otherwise.

    The loop runs every ``sample_time_s`` (a whole number of physics steps); the command is
    held in between and reaches the drive ``drive_delay_steps`` physics steps late."""
    axis = twin if isinstance(twin, HitAxis) else _TwinAxis(twin)
    dt = axis.timestep_s
    sub = round(sample_time_s / dt)
    if sub < 1 or abs(sub * dt - sample_time_s) > 1e-9 * max(1.0, sample_time_s):
        raise TwinError(f"sample time {sample_time_s:g} s is not a multiple of the physics step {dt:g} s")
    delay = require_non_negative("drive delay (steps)", drive_delay_steps)
    n_del = math.floor(delay)
    frac = delay - n_del
    ref = np.asarray(ref, dtype=float)
    n = ref.size
    lo, hi = axis.hit_range_rad
    if not lo <= start[0] <= hi:
        raise TwinError(f"start angle {start[0]:.4f} rad outside the joint range [{lo:.4f}, {hi:.4f}]")
    axis.prepare(require_finite("start angle", start[0]), require_finite("start velocity", start[1]))
    m, d = axis.model, axis.data
    hq, hv, act = axis.hit_qpos, axis.hit_qvel, axis.ctrl_hit
    qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
    enc = Encoder(
        encoder or EncoderConfig(), rng if rng is not None else np.random.default_rng(0), sample_time_s
    )
    ideal = enc.config.ideal
    kind, kp, kd, ki, qc = loop.kind, loop.kp, loop.kd, loop.ki, loop.centre_rad
    limit = axis.drive_limit_v
    u = np.empty(n)
    qm_out, vm_out, q_true = np.empty(n), np.empty(n), np.empty(n)
    hist = np.zeros(n * sub + n_del + 2)  # command per physics step, delayed reads index back
    integ = 0.0
    j = n_del + 1  # hist[j] is the command applied now without delay
    for k in range(n):
        q, v = qpos[hq], qvel[hv]
        qm, vm = (q, v) if ideal else enc.read(q, v)
        if kind == "pd_position":
            uk = ref[k] - kp * (qm - qc) - kd * vm
        elif kind == "pi_velocity":
            e = ref[k] - vm
            uk = kp * e + ki * integ
            if -limit <= uk <= limit:
                integ += e * sample_time_s
            else:
                uk = limit if uk > 0 else -limit
        else:
            uk = ref[k]
        u[k], qm_out[k], vm_out[k], q_true[k] = uk, qm, vm, q
        for _ in range(sub):
            if delay == 0.0:
                ctrl[act] = uk
            else:
                hist[j] = uk
                ctrl[act] = (1 - frac) * hist[j - n_del] + frac * hist[j - n_del - 1]
                j += 1
            mujoco.mj_step(m, d)
    ctrl[act] = 0.0
    if not np.all(np.isfinite(q_true)):
        raise TwinError("the experiment diverged on the twin (non-finite angle)")
    return ExperimentRun(u, qm_out, vm_out, q_true, np.abs(u) > limit)
