"""The MuJoCo twin of the badminton robot: loading, named SI accessors, variations.

The physics lives in ``assets/badminton_robot.xml`` and ``assets/scene.xml``; this module
only finds things in it by name and reads them out in SI units, like dm_control's
``Physics``. It knows nothing of controllers, planners or learners.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, fields
from pathlib import Path

import mujoco
import numpy as np

from badminton_twin.twin._assets import default_scene_path
from badminton_twin.twin.errors import TwinError, require_finite, require_positive

#: Names the code relies on; a user's MJCF must define all of them.
REQUIRED_NAMES: dict[str, tuple[str, ...]] = {
    "joint": ("rail", "roll", "hit", "racket_flex", "shuttle_free"),
    "body": ("racket_hub", "racket_shaft", "racket_head", "shuttle", "drop_mechanism"),
    "site": ("sweet_spot", "shuttle_cork", "shuttle_centre", "release_point"),
    "actuator": ("rail_motor", "roll_motor", "hit_motor"),
    "equality": ("lock_rail", "lock_roll", "shuttle_hold"),
    "sensor": ("hit_angle", "hit_velocity", "racket_shuttle_contact"),
    "key": ("serve_ready",),
}

_OBJ = {
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "body": mujoco.mjtObj.mjOBJ_BODY,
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
    ) -> None:
        self.model = model if model is not None else load_model(scene_path)
        if variation is not None:
            variation.apply(self.model)
        self.data = mujoco.MjData(self.model)
        m = self.model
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
        sens = m.sensor("racket_shuttle_contact")
        self._contact_adr = int(sens.adr[0])
        self._key_ready = int(m.key("serve_ready").id)
        lo, hi = m.actuator_ctrlrange[self._hit_act]
        self.drive_limit_v: float = float(min(-lo, hi))
        lo, hi = m.jnt_range[m.joint("hit").id]
        self.hit_range_rad: tuple[float, float] = (float(lo), float(hi))
        self._scratch = mujoco.MjData(m)
        self._hit_point: np.ndarray | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, hit_angle_rad: float | None = None) -> None:
        """Reset to the ``serve_ready`` keyframe (eq. 1), shuttle held, axes locked."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._key_ready)
        if hit_angle_rad is not None:
            q = require_finite("hit_angle_rad", hit_angle_rad)
            lo, hi = self.hit_range_rad
            if not lo <= q <= hi:
                raise TwinError(f"hit angle {q:.4f} rad outside the joint range [{lo:.4f}, {hi:.4f}]")
            self.data.qpos[self._hit_qadr] = q
        mujoco.mj_forward(self.model, self.data)

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=nstep)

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
        """Centre of the shuttle's skirt, m (world)."""
        return self.data.site_xpos[self._shuttle_site].copy()

    def shuttle_cork_position(self) -> np.ndarray:
        return self.data.site_xpos[self._cork_site].copy()

    def shuttle_velocity(self) -> np.ndarray:
        """Linear velocity of the shuttle's skirt centre, m/s (world)."""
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

    def release_shuttle(self, offset_m: np.ndarray | None = None) -> None:
        """Open the drop mechanism: the shuttle falls from rest.

        ``offset_m`` (3,) moves the point of release, for studies of release jitter.
        """
        if offset_m is not None:
            off = np.asarray(offset_m, dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)):
                raise TwinError(f"release offset must be 3 finite numbers in m, got {offset_m!r}")
            self.data.qpos[self._shuttle_qadr : self._shuttle_qadr + 3] += off
        self.data.qvel[self._shuttle_vadr : self._shuttle_vadr + 6] = 0.0
        self.data.eq_active[self._hold_eq] = 0
        mujoco.mj_forward(self.model, self.data)

    def shuttle_held(self) -> bool:
        return bool(self.data.eq_active[self._hold_eq])

    # ------------------------------------------------------------------ contact
    def racket_shuttle_contact(self) -> np.ndarray | None:
        """The deepest racket-shuttle contact point (world, m), or None."""
        adr = self._contact_adr
        if self.data.sensordata[adr] > 0.0:
            return self.data.sensordata[adr + 1 : adr + 4].copy()
        return None

    def physics_fingerprint(self, salt: str = "") -> str:
        """A short hash of the physics values a controller is tuned to (masses, inertias, joint
        damping and friction, stiffness, ranges, the drive, the time step): two twins with the
        same fingerprint serve alike. Plan, policy and export files record it. A ``salt`` (a
        method version, as the identified-model cache uses) is hashed first; ``""`` adds nothing."""
        m = self.model
        h = hashlib.sha256()
        h.update(salt.encode())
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
