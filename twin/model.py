"""The MuJoCo twin of the badminton robot: loading, named SI accessors, variations.

The physics lives in ``assets/badminton_robot.xml`` and ``assets/scene.xml``; this module
only finds things in it by name and reads them out in SI units, like dm_control's
``Physics``. It knows nothing of controllers, planners or learners.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, fields
from pathlib import Path

import mujoco
import numpy as np

from badminton_twin.twin._assets import default_scene_path
from badminton_twin.twin.aero import AeroConfig
from badminton_twin.twin.errors import TwinError, require_finite, require_positive
from badminton_twin.twin.stepping import ContactLog, RacketContact, ShuttleStepper

#: Names the code relies on; a user's MJCF must define all of them.
REQUIRED_NAMES: dict[str, tuple[str, ...]] = {
    "joint": ("rail", "roll", "hit", "racket_flex", "shuttle_free"),
    "body": ("racket_hub", "racket_shaft", "racket_head", "shuttle", "drop_mechanism"),
    "geom": ("string_bed", "shuttle_cork", "shuttle_skirt"),
    "site": ("sweet_spot", "shuttle_cork", "shuttle_centre", "shuttle_pressure", "release_point"),
    "actuator": ("rail_motor", "roll_motor", "hit_motor"),
    "equality": ("lock_rail", "lock_roll", "shuttle_hold"),
    "sensor": ("racket_shuttle_contact",),
    "key": ("serve_ready",),
}

_OBJ = {
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "equality": mujoco.mjtObj.mjOBJ_EQUALITY,
    "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
    "key": mujoco.mjtObj.mjOBJ_KEY,
}


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Load and check an MJCF scene (the default serve scene when ``path`` is None).

    Raises TwinError with a one-line message for a missing file, an MJCF MuJoCo refuses,
    or a model that lacks one of the names in :data:`REQUIRED_NAMES`.
    """
    scene = Path(path) if path is not None else default_scene_path()
    if not scene.is_file():
        raise TwinError(f"MJCF file not found: {scene}")
    try:
        model = mujoco.MjModel.from_xml_path(str(scene))
    except ValueError as exc:  # MuJoCo's parse and compile errors
        first = " ".join(str(exc).split())
        raise TwinError(f"malformed MJCF {scene}: {first}") from None
    missing = [
        f"{kind} '{name}'"
        for kind, names in REQUIRED_NAMES.items()
        for name in names
        if mujoco.mj_name2id(model, _OBJ[kind], name) < 0
    ]
    if missing:
        raise TwinError(f"MJCF {scene} lacks {', '.join(missing)}")
    return model


def _tilt(quat: np.ndarray, tilt_deg: float) -> None:
    """Turn the orientation ``quat`` (a view, w x y z) by ``tilt_deg`` about world -x, in place."""
    if tilt_deg:
        half = math.radians(tilt_deg) / 2
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, np.array([math.cos(half), -math.sin(half), 0.0, 0.0]), quat.copy())
        quat[:] = out


@dataclass(frozen=True)
class ModelVariation:
    """Multiplicative mismatch of the twin's physical parameters (1.0 = nominal).

    Used to ask how a controller designed on the nominal twin fares on hardware that
    differs from it. Each factor scales the named MJCF value(s).
    """

    racket_inertia_scale: float = 1.0  #: racket shaft and head mass and inertia
    rotor_inertia_scale: float = 1.0  #: hit-joint armature (motor rotor)
    drive_gain_scale: float = 1.0  #: hit_motor gear (torque per volt)
    bearing_friction_scale: float = 1.0  #: hit-joint damping and frictionloss
    flex_stiffness_scale: float = 1.0  #: racket_flex stiffness
    flex_damping_scale: float = 1.0  #: racket_flex damping

    def __post_init__(self) -> None:
        for f in fields(self):
            require_positive(f.name, getattr(self, f.name))

    def apply(self, model: mujoco.MjModel) -> mujoco.MjModel:
        """Scale the parameters of ``model`` in place and return it."""
        hit = model.joint("hit")
        flex = model.joint("racket_flex")
        for name in ("racket_shaft", "racket_head"):
            b = model.body(name).id
            model.body_mass[b] *= self.racket_inertia_scale
            model.body_inertia[b] *= self.racket_inertia_scale
        model.dof_armature[hit.dofadr[0]] *= self.rotor_inertia_scale
        model.actuator_gear[model.actuator("hit_motor").id, 0] *= self.drive_gain_scale
        model.dof_damping[hit.dofadr[0]] *= self.bearing_friction_scale
        model.dof_frictionloss[hit.dofadr[0]] *= self.bearing_friction_scale
        model.jnt_stiffness[flex.id] *= self.flex_stiffness_scale
        model.dof_damping[flex.dofadr[0]] *= self.flex_damping_scale
        return model


class Twin:
    """The MuJoCo twin with named accessors in SI units.

    ``twin.model`` and ``twin.data`` are the plain MuJoCo objects; everything a
    controller, scenario or report needs is read through the methods below.
    """

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        *,
        scene_path: str | Path | None = None,
        variation: ModelVariation | None = None,
        aero: AeroConfig | None = None,
        contact_substeps: int = 10,
    ) -> None:
        self.model = model if model is not None else load_model(scene_path)
        if variation is not None:
            variation.apply(self.model)
        self.data = mujoco.MjData(self.model)
        m = self.model
        #: steps with the shuttle's aerodynamics and fine substeps around racket contacts
        self.stepper = ShuttleStepper(m, self.data, aero, substeps=contact_substeps)
        #: string-bed contacts since the last reset
        self.contacts = ContactLog()
        self._hit_qadr = int(m.joint("hit").qposadr[0])
        self._hit_vadr = int(m.joint("hit").dofadr[0])
        self._flex_qadr = int(m.joint("racket_flex").qposadr[0])
        self._flex_vadr = int(m.joint("racket_flex").dofadr[0])
        self._rail_qadr = int(m.joint("rail").qposadr[0])
        self._roll_qadr = int(m.joint("roll").qposadr[0])
        self._shuttle_qadr = int(m.joint("shuttle_free").qposadr[0])
        self._shuttle_vadr = int(m.joint("shuttle_free").dofadr[0])
        self._hit_act = int(m.actuator("hit_motor").id)
        self._hold_eq = int(m.equality("shuttle_hold").id)
        self._lock_eqs = (int(m.equality("lock_rail").id), int(m.equality("lock_roll").id))
        self._head_body = int(m.body("racket_head").id)
        self._shuttle_body = int(m.body("shuttle").id)
        self._sweet_site = int(m.site("sweet_spot").id)
        self._shuttle_site = int(m.site("shuttle_centre").id)
        self._cork_site = int(m.site("shuttle_cork").id)
        self._bed_geom = int(m.geom("string_bed").id)
        self._cork_geom = int(m.geom("shuttle_cork").id)
        sens = m.sensor("racket_shuttle_contact")
        self._contact_adr = int(sens.adr[0])
        self._key_ready = int(m.key("serve_ready").id)
        lo, hi = m.actuator_ctrlrange[self._hit_act]
        self.drive_limit_v: float = float(min(-lo, hi))
        lo, hi = m.jnt_range[m.joint("hit").id]
        self.hit_range_rad: tuple[float, float] = (float(lo), float(hi))
        self._scratch = mujoco.MjData(m)
        self._hit_point: np.ndarray | None = None
        self._cork_hit: np.ndarray | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, hit_angle_rad: float | None = None) -> None:
        """Reset to the ``serve_ready`` keyframe (eq. 1), shuttle held, axes locked."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._key_ready)
        self.contacts.clear()
        self.stepper.reset()
        if hit_angle_rad is not None:
            q = require_finite("hit_angle_rad", hit_angle_rad)
            lo, hi = self.hit_range_rad
            if not lo <= q <= hi:
                raise TwinError(f"hit angle {q:.4f} rad outside the joint range [{lo:.4f}, {hi:.4f}]")
            self.data.qpos[self._hit_qadr] = q
        mujoco.mj_forward(self.model, self.data)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps (aerodynamics and contact substeps included)."""
        self.stepper.step(nstep, self.contacts)

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------ drive
    def set_drive_voltage(self, u_v: float) -> None:
        """Command the hit-motor drive; the drive saturates to +-drive_limit_v."""
        self.data.ctrl[self._hit_act] = u_v

    def drive_voltage(self) -> float:
        """The voltage the drive applies (the command, saturated)."""
        u = float(self.data.ctrl[self._hit_act])
        return max(-self.drive_limit_v, min(self.drive_limit_v, u))

    @property
    def torque_per_volt_nm_v(self) -> float:
        return float(self.model.actuator_gear[self._hit_act, 0])

    def hit_inertia_kg_m2(self) -> float:
        """Inertia about the hit axis of everything it drives, racket rigid (at q = 0)."""
        d = self._scratch
        mujoco.mj_resetDataKeyframe(self.model, d, self._key_ready)
        d.qpos[self._hit_qadr] = 0.0
        d.qpos[self._flex_qadr] = 0.0
        mujoco.mj_forward(self.model, d)
        mass = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, mass)
        return float(mass[self._hit_vadr, self._hit_vadr])

    def nominal_acceleration_rad_s2(self) -> float:
        """Acceleration at full drive voltage of the rigid, frictionless racket."""
        return self.torque_per_volt_nm_v * self.drive_limit_v / self.hit_inertia_kg_m2()

    # ------------------------------------------------------------------ axes
    def lock_axes(self, locked: bool = True) -> None:
        """Lock (or free) the linear and rotation axes: equality constraints."""
        for eq in self._lock_eqs:
            self.data.eq_active[eq] = 1 if locked else 0

    def rail_position(self) -> float:
        return float(self.data.qpos[self._rail_qadr])

    def roll_angle(self) -> float:
        return float(self.data.qpos[self._roll_qadr])

    # ------------------------------------------------------------------ racket
    def hit_angle(self) -> float:
        """q, the hit-joint angle in rad (0 at the hit point)."""
        return float(self.data.qpos[self._hit_qadr])

    def hit_velocity(self) -> float:
        """qdot in rad/s."""
        return float(self.data.qvel[self._hit_vadr])

    def flex_angle(self) -> float:
        """Deflection of the racket head at the throat, rad."""
        return float(self.data.qpos[self._flex_qadr])

    def flex_velocity(self) -> float:
        return float(self.data.qvel[self._flex_vadr])

    def racket_head_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and orientation quaternion (w, x, y, z) of the racket head frame."""
        return self.data.xpos[self._head_body].copy(), self.data.xquat[self._head_body].copy()

    def sweet_spot_position(self) -> np.ndarray:
        return self.data.site_xpos[self._sweet_site].copy()

    def sweet_spot_velocity(self) -> np.ndarray:
        """Linear velocity of the sweet spot in the world frame, m/s."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._sweet_site, vel, 0)
        return vel[3:].copy()

    def hit_point(self) -> np.ndarray:
        """Where the sweet spot is at the hit pose q = 0 with an undeflected racket."""
        if self._hit_point is None:
            d = self._scratch
            mujoco.mj_resetDataKeyframe(self.model, d, self._key_ready)
            d.qpos[self._hit_qadr] = 0.0
            d.qpos[self._flex_qadr] = 0.0
            mujoco.mj_kinematics(self.model, d)
            self._hit_point = d.site_xpos[self._sweet_site].copy()
        return self._hit_point.copy()

    # ------------------------------------------------------------------ shuttle
    def shuttle_position(self) -> np.ndarray:
        """The shuttle's centre of mass, m (world)."""
        return self.data.site_xpos[self._shuttle_site].copy()

    def shuttle_cork_position(self) -> np.ndarray:
        return self.data.site_xpos[self._cork_site].copy()

    def shuttle_velocity(self) -> np.ndarray:
        """Linear velocity of the shuttle's centre of mass (the ``shuttle_centre`` site), m/s (world)."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._shuttle_site, vel, 0)
        return vel[3:].copy()

    def shuttle_com_velocity(self) -> np.ndarray:
        """Linear velocity of the shuttle's centre of mass, m/s (world)."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self._shuttle_body, vel, 0)
        return vel[3:].copy()

    def shuttle_spin_rad_s(self) -> float:
        """Angular speed of the shuttle, rad/s."""
        w = self.data.qvel[self._shuttle_vadr + 3 : self._shuttle_vadr + 6]
        return float(np.linalg.norm(w))

    def shuttle_mass_kg(self) -> float:
        return float(self.model.body_subtreemass[self._shuttle_body])

    def shuttle_axis(self) -> np.ndarray:
        """Unit vector from the cork towards the skirt (world); (0, 0, 1) when held cork-down."""
        return self.data.xmat[self._shuttle_body].reshape(3, 3)[:, 2].copy()

    def cork_hit_position(self) -> np.ndarray:
        """Where the cork centre is when it touches the sweet spot of the racket at q = 0."""
        if self._cork_hit is None:
            d = self._scratch
            mujoco.mj_resetDataKeyframe(self.model, d, self._key_ready)
            d.qpos[self._hit_qadr] = 0.0
            d.qpos[self._flex_qadr] = 0.0
            mujoco.mj_kinematics(self.model, d)
            normal = d.geom_xmat[self._bed_geom].reshape(3, 3)[:, 1]
            radius = float(self.model.geom_size[self._cork_geom][0])
            self._cork_hit = d.site_xpos[self._sweet_site] + radius * normal
        return self._cork_hit.copy()

    def release_shuttle(self, offset_m: np.ndarray | None = None, tilt_deg: float = 0.0) -> None:
        """Open the drop mechanism: the shuttle falls from rest.

        ``offset_m`` (3,) moves the point of release, for studies of release jitter;
        ``tilt_deg`` tilts the shuttle's axis about its centre of mass and the world x axis
        (the racket's length at the hit), the skirt leaning towards +y (away from the racket).
        """
        q = self.data.qpos
        a = self._shuttle_qadr
        if offset_m is not None:
            off = np.asarray(offset_m, dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)):
                raise TwinError(f"release offset must be 3 finite numbers in m, got {offset_m!r}")
            q[a : a + 3] += off
        _tilt(q[a + 3 : a + 7], require_finite("tilt_deg", tilt_deg))
        self.data.qvel[self._shuttle_vadr : self._shuttle_vadr + 6] = 0.0
        self.data.eq_active[self._hold_eq] = 0
        self.contacts.clear()
        self.stepper.reset()
        mujoco.mj_forward(self.model, self.data)

    def first_racket_contact(self) -> RacketContact | None:
        """The first string-bed contact since the last reset or release (or None)."""
        return self.contacts.first

    def drop_time_s(self, tilt_deg: float = 0.0) -> float:
        """T_drop: from release until the cork centre falls to :meth:`cork_hit_position`'s height.

        Simulated on a scratch copy (racket at rest at the start angle), interpolated between
        physics steps.
        """
        m = self.model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, self._key_ready)
        _tilt(d.qpos[self._shuttle_qadr + 3 : self._shuttle_qadr + 7], tilt_deg)
        d.eq_active[self._hold_eq] = 0
        mujoco.mj_forward(m, d)
        z_hit = float(self.cork_hit_position()[2])
        z_prev = float(d.site_xpos[self._cork_site, 2])
        if z_prev <= z_hit:
            raise TwinError("the shuttle is released below the hit point: check the drop mechanism")
        t_prev = float(d.time)
        stepper = self.stepper.for_data(d)
        for _ in range(int(5.0 / m.opt.timestep)):
            stepper.step()
            mujoco.mj_kinematics(m, d)  # site_xpos of the state after the step
            z = float(d.site_xpos[self._cork_site, 2])
            if z <= z_hit:
                frac = (z_prev - z_hit) / (z_prev - z)
                return t_prev + frac * (float(d.time) - t_prev)
            z_prev, t_prev = z, float(d.time)
        raise TwinError("the shuttle did not reach the hit point within 5 s of release")

    def shuttle_held(self) -> bool:
        return bool(self.data.eq_active[self._hold_eq])

    # ------------------------------------------------------------------ contact
    def racket_shuttle_contact(self) -> np.ndarray | None:
        """The deepest racket-shuttle contact point (world, m), or None."""
        adr = self._contact_adr
        if self.data.sensordata[adr] > 0.0:
            return self.data.sensordata[adr + 1 : adr + 4].copy()
        return None

    def physics_fingerprint(self) -> str:
        """A short hash of the physics values a controller is tuned to (masses, inertias, joint
        damping and friction, stiffness, ranges, the drive, the time step): two twins with the
        same fingerprint serve alike. Plan, policy and export files record it."""
        m = self.model
        h = hashlib.sha256()
        for arr in (
            m.opt.timestep,
            m.body_mass,
            m.body_inertia,
            m.body_ipos,
            m.body_pos,
            m.dof_armature,
            m.dof_damping,
            m.dof_frictionloss,
            m.jnt_stiffness,
            m.jnt_range,
            m.actuator_gear,
            m.actuator_ctrlrange,
        ):
            h.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
        return h.hexdigest()[:16]

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero (empty when all is well)."""
        counts = self.data.warning.number
        return {mujoco.mjtWarning(i).name: int(c) for i, c in enumerate(counts) if c}
