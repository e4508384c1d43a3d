"""The shuttle's flight after the hit, to the floor: apex, net crossing, landing point.

Once the racket contact has ended and the racket is braked, the shuttle's flight no longer
depends on the robot, so the serve's MuJoCo simulation of the whole twin stops at the end of
the follow-through (``ServeConfig.follow_through_s`` after the hit) and :class:`FreeFlight`
flies the shuttle on from there in a MuJoCo model of its own: the same rigid body (mass,
inertia, centre of pressure) with the same wrench of :mod:`.aero` (the compiled plugin of
:mod:`.step.plugin` where the twin has it), without the robot, at a 4 ms step (about 2 us a
step, 0.2 ms a flight; 6 us a step with the wrench from Python).

Why not a point mass: 0.1 s after the hit the shuttle still swings 15 deg about its flight
direction (it weathervanes slowly at 3 m/s), and the cross-flow force of :mod:`.aero`
(C_N = 6, ten times the drag coefficient) then bends the path: a drag-only point mass lands
up to 9 cm from the full model, the shuttle alone within 5 mm (``tests/test_flight.py``).

:func:`fly_in_mujoco` continues the full twin instead (the robot frozen, the floor and net
contacts of ``assets/court.xml``, 1 ms steps) until the shuttle touches the floor: the
reference the test holds :class:`FreeFlight` to.

The shuttle's extent (cork sphere, skirt rims) comes from the model: the landing point is
where its lowest point touches the floor, the net clearance that of its lowest point as its
centre of mass crosses the net's plane (both interpolated between steps).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from mujoco import rollout

from badminton_twin.twin.aero import AeroConfig, ShuttleAero
from badminton_twin.twin.court import BWF, CourtDimensions, CourtPlacement
from badminton_twin.twin.shape import ShuttleShape, Vec3
from badminton_twin.twin.step.backend import StepBackend
from badminton_twin.twin.step.flight_loop import FlightLoop, flight_backend
from badminton_twin.twin.step.plugin import AERO_NUMERIC, AERO_NUMERIC_SIZE, AERO_PLUGIN, has_aero_plugin

if TYPE_CHECKING:
    from badminton_twin.twin.model import Twin

__all__ = ["FlightPath", "FreeFlight", "ShuttleShape", "fly_in_mujoco"]

#: MuJoCo's rollout objects, one per thread (FreeFlight.roll)
_ROLLERS = threading.local()

#: A flight is given up after this long (a shuttle balanced on the net cannot hang forever).
MAX_FLIGHT_S = 10.0


def _lerp(a: Vec3, b: Vec3, f: float) -> Vec3:
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))


@dataclass(frozen=True)
class FlightPath:
    """A flight from the hand-off to the floor (or the net). Positions are the centre of
    mass in the MJCF world; the outcome is in court coordinates."""

    time_s: np.ndarray  #: (n,) from the hand-off
    position_m: np.ndarray  #: (n, 3) world
    axis: np.ndarray  #: (n, 3) the shuttle's axis (cork to skirt), world
    flight_time_s: float | None  #: from the hand-off to the touch-down (or the net; None: timed out)
    apex_height_m: float  #: the centre of mass's highest point above the floor
    net_clearance_m: float | None  #: lowest point above the net's top at the crossing (None: never crossed)
    net_crossing_x_m: float | None  #: court x of the crossing
    under_net: bool  #: it crossed below the net's mesh (760 mm deep: open below 0.764 m) and flew on
    landing_point_m: (
        tuple[float, float] | None
    )  #: court (x, y) of the touch-down (the net's foot after a net hit)
    landed: bool  #: touched the floor (False: stopped by the net, or timed out)
    hit_net: bool


def _free_flight_xml(model: mujoco.MjModel, timestep_s: float) -> str:
    """MJCF of the shuttle alone (its mass, inertia and centre of pressure from ``model``),
    with the compiled aerodynamics (:mod:`.step.plugin`) where ``model``'s shuttle has them."""
    b = int(model.body("shuttle").id)
    site = int(model.site("shuttle_pressure").id)
    compiled = has_aero_plugin(model, b)

    def fmt(v: np.ndarray) -> str:
        return " ".join(repr(float(x)) for x in v)

    return (
        f'<mujoco model="shuttle_alone"><option timestep="{timestep_s!r}" integrator="Euler" '
        'density="0" viscosity="0" gravity="0 0 -9.81"/>'
        + (
            f'<custom><numeric name="{AERO_NUMERIC}" size="{AERO_NUMERIC_SIZE}"/></custom><extension>'
            f'<plugin plugin="{AERO_PLUGIN}"><instance name="aero"/></plugin></extension>'
            if compiled
            else ""
        )
        + '<worldbody><body name="shuttle"><freejoint name="shuttle_free"/>'
        f'<inertial pos="{fmt(model.body_ipos[b])}" quat="{fmt(model.body_iquat[b])}" '
        f'mass="{float(model.body_mass[b])!r}" diaginertia="{fmt(model.body_inertia[b])}"/>'
        f'<site name="shuttle_pressure" pos="{fmt(model.site_pos[site])}"/>'
        + ('<plugin instance="aero"/>' if compiled else "")
        + "</body></worldbody></mujoco>"
    )


class FreeFlight:
    """The shuttle alone in a MuJoCo model of its own: the same rigid body and the same
    :class:`~badminton_twin.twin.aero.ShuttleAero` wrench as in the twin, without the robot,
    stepped at ``timestep_s`` until its lowest point touches the floor or it meets the net."""

    def __init__(
        self,
        model: mujoco.MjModel,
        aero: AeroConfig | None = None,
        timestep_s: float = 0.004,
        shape: ShuttleShape | None = None,
        step: StepBackend | None = None,
    ) -> None:
        """``shape``: the shuttle's, already read from ``model`` (the twin's stepper has it);
        ``step``: the backend of :meth:`fly`'s loop (a serve passes its twin's; None: C
        where it can run, :func:`~badminton_twin.twin.step.flight_loop.flight_backend`)."""
        self.model = mujoco.MjModel.from_xml_string(_free_flight_xml(model, timestep_s))
        self.model.opt.gravity[:] = model.opt.gravity
        self.data = mujoco.MjData(self.model)
        self.aero = ShuttleAero(self.model, aero)
        self.shape = shape if shape is not None else ShuttleShape.of(model)
        self.mass_kg = float(model.body_subtreemass[model.body("shuttle").id])
        #: "c" or "python": the loop of :meth:`fly`, chosen once
        self.backend = flight_backend(step, self.aero.compiled)
        self._loop = FlightLoop(self.model, self.data) if self.backend == "c" else None
        self._reach = self.shape.reach_m

    def roll(self, state: np.ndarray, nstep: int) -> tuple[np.ndarray, np.ndarray]:
        """``nstep`` steps of MuJoCo from ``state`` (its full physics, ``mjSTATE_FULLPHYSICS``),
        by ``rollout`` on this thread (the shuttle's fall alone, ``twin/serve_timeline.py``):
        the states after each step, (nstep, n), and the sensors (none)."""
        m = self.model
        states = np.empty((1, nstep, state.size))
        sensed = np.empty((1, nstep, m.nsensordata))
        start = np.ascontiguousarray(state, dtype=float).reshape(1, -1)
        if start.shape[1] != mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS) or nstep < 1:
            raise ValueError("a rollout needs the model's full physics state and a step")
        roller = getattr(_ROLLERS, "roller", None)
        if roller is None:  # one per thread, running on it (no pool)
            roller = _ROLLERS.roller = rollout.Rollout(nthread=0)
        control = int(mujoco.mjtState.mjSTATE_CTRL)
        roller.rollout([m], [self.data], start, None, control_spec=control, skip_checks=True,
                       nstep=nstep, state=states, sensordata=sensed)  # fmt: skip
        return states[0], sensed[0]

    def fly(
        self,
        qpos: np.ndarray,
        qvel: np.ndarray,
        placement: CourtPlacement,
        court: CourtDimensions = BWF,
        max_flight_s: float = MAX_FLIGHT_S,
    ) -> FlightPath:
        """The flight from the shuttle free joint's state (``qpos`` (7,), ``qvel`` (6,)): on
        the backend chosen at construction (:attr:`backend`), the same flight either way."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        h = float(m.opt.timestep)
        watch = FlightWatch(self.shape, self._reach, placement, court, h)
        n = int(max_flight_s / h) + 1
        if self._loop is not None:  # the same loop in C (twin/step/flight_loop.py)
            pos, axes = self._loop.fly(watch, n)
            return watch.path(np.arange(pos.shape[0]) * h, pos, axes)
        times: list[float] = []
        samples: list[tuple[float, float, float]] = []
        axes_: list[tuple[float, float, float]] = []
        xfrc, wrench = d.xfrc_applied[1], self.aero.wrench_now
        compiled = self.aero.compiled  # MuJoCo computes the wrench in mj_step1
        com, rot = d.xipos[1], d.xmat[1]
        look = watch.look
        for k in range(n):
            mujoco.mj_step1(m, d)  # this state's kinematics and velocities (Euler: step1 + step2 = step)
            p = tuple(com.tolist())
            r = rot.tolist()
            ax = (r[2], r[5], r[8])
            times.append(k * h)
            samples.append(p)
            axes_.append(ax)
            if look(k, p, ax, (samples[-2], axes_[-2]) if k else None):
                break
            if not compiled:
                xfrc[:] = wrench(d)
            mujoco.mj_step2(m, d)
        return watch.path(np.array(times), np.array(samples), np.array(axes_))


class FlightWatch:
    """The flight's look at each sample (the net crossing, the touch-down): the one place
    its decisions are taken, for the Python loop and for the C loop's stops
    (:class:`~badminton_twin.twin.step.flight_loop.FlightLoop`)."""

    def __init__(
        self, shape: ShuttleShape, reach: float, placement: CourtPlacement, court: CourtDimensions, h: float
    ) -> None:
        """``reach``: ``shape.reach_m``; ``h``: the flight's step."""
        self.shape, self.placement, self.court, self.h = shape, placement, court, h
        self.floor = placement.floor_z_world_m
        yaw = math.radians(placement.robot_yaw_deg)
        self.cy, self.sy = math.cos(yaw), math.sin(yaw)
        self.ry = placement.robot_y_m
        self.reach = reach
        self.prev_y = math.nan
        self.crossing: tuple[float, float] | None = None
        self.under = False
        self.low: Vec3 = (math.nan, math.nan, math.inf)
        self.t_end, self.end = math.nan, "timeout"

    @property
    def crossed(self) -> bool:
        return self.crossing is not None

    def court_y(self, p: tuple[float, ...]) -> float:
        """The court y of a world point (the net's plane is y = 0)."""
        return self.sy * p[0] + self.cy * p[1] + self.ry

    def look(self, k: int, p: Vec3, ax: Vec3, prev: tuple[Vec3, Vec3] | None) -> bool:
        """Sample k (centre of mass ``p``, axis ``ax``; ``prev``: sample k - 1's): whether
        the flight ends here (at the net or on the floor)."""
        shape, court, floor, h = self.shape, self.court, self.floor, self.h
        y = self.sy * p[0] + self.cy * p[1] + self.ry
        prev_y = self.prev_y
        if self.crossing is None and prev_y < 0.0 <= y and prev is not None:
            f = -prev_y / (y - prev_y)
            x_c = self.placement.to_court(_lerp(prev[0], p, f))[0]
            z0, z1 = shape.lowest_point(*prev)[2], shape.lowest_point(p, ax)[2]
            self.crossing = (x_c, z0 + f * (z1 - z0) - floor - court.net_height_m(x_c))
            top = shape.highest_z(_lerp(prev[0], p, f), ax) - floor
            self.under = top < court.net_centre_height_m - court.net_depth_m  # below the mesh: flies on
            if self.crossing[1] <= 0.0 and abs(x_c) <= court.post_x_m and not self.under:
                self.t_end, self.end = (k - 1 + f) * h, "net"
                return True
        if p[2] - self.reach <= floor:  # it may touch: its lowest point (else it is above reach)
            low = self.low = shape.lowest_point(p, ax)
            if low[2] <= floor:
                f = 1.0
                if prev is not None:  # between the last two samples
                    prev_low = shape.lowest_point(*prev)
                    if prev_low[2] > floor:
                        f = (prev_low[2] - floor) / (prev_low[2] - low[2])
                        self.low = _lerp(prev_low, low, f)
                self.t_end, self.end = (k - 1 + f) * h, "floor"
                return True
        self.prev_y = y
        return False

    def path(self, times: np.ndarray, pos: np.ndarray, axes: np.ndarray) -> FlightPath:
        """The flight of the samples looked at (times (n,), centres of mass and axes (n, 3))."""
        crossing, placement, end = self.crossing, self.placement, self.end
        landing: tuple[float, ...] | None = None
        if end == "floor":
            landing = placement.to_court(self.low)[:2]
        elif end == "net" and crossing is not None:
            landing = (crossing[0], 0.0)  # it drops at the net's foot, on the server's side
        return FlightPath(
            time_s=times,
            position_m=pos,
            axis=axes,
            flight_time_s=None if end == "timeout" else float(self.t_end),
            apex_height_m=float(np.maximum.reduce(pos[:, 2]) - self.floor),  # .max() without its wrapper
            net_clearance_m=None if crossing is None else float(crossing[1]),
            net_crossing_x_m=None if crossing is None else float(crossing[0]),
            under_net=self.under and crossing is not None,
            landing_point_m=None if landing is None else (float(landing[0]), float(landing[1])),
            landed=end == "floor",
            hit_net=end == "net",
        )


def fly_in_mujoco(
    twin: Twin, placement: CourtPlacement, max_flight_s: float = MAX_FLIGHT_S
) -> tuple[float, float] | None:
    """The reference: continue the twin's MuJoCo simulation from its current state with the
    robot frozen (its joints held where they are, at rest) until the shuttle first touches the
    floor; returns the court (x, y) of that contact point, or None (timed out, or the net
    touched first). The court must be where the MJCF draws it (``placement`` is only used to
    express the point in court coordinates)."""
    m, d = twin.model, twin.data
    a = twin.addresses
    floor = int(m.geom("floor").id)
    net = {int(m.geom(n).id) for n in ("net_left", "net_right")}
    robot_q = [a.hit_qpos, a.flex_qpos, a.rail_qpos, a.roll_qpos]
    robot_v = [a.hit_qvel, a.flex_qvel, int(m.joint("rail").dofadr[0]), int(m.joint("roll").dofadr[0])]
    held = d.qpos[robot_q].copy()
    d.ctrl[:] = 0.0
    for _ in range(round(max_flight_s / m.opt.timestep)):
        d.qpos[robot_q] = held
        d.qvel[robot_v] = 0.0
        twin.step()
        for i in range(d.ncon):
            g = {int(d.contact.geom1[i]), int(d.contact.geom2[i])}
            if g & net:
                return None
            if floor in g:
                return placement.to_court(d.contact.pos[i])[:2]
    return None
