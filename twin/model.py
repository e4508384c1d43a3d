"""The MuJoCo twin of the badminton robot: named SI accessors, variations (loading: :mod:`.scene`).

The physics lives in ``assets/badminton_robot.xml`` and ``assets/scene.xml``; this module
only finds things in it by name and reads them out in SI units, like dm_control's
``Physics``. It knows nothing of controllers, planners or learners.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from badminton_twin.twin.aero import AeroConfig
from badminton_twin.twin.contacts import ContactLog, RacketContact
from badminton_twin.twin.errors import TwinError, TwinWarning, require_finite
from badminton_twin.twin.scene import load_model
from badminton_twin.twin.step.backend import StepBackend
from badminton_twin.twin.step.stepper import ShuttleStepper
from badminton_twin.twin.variation import ModelVariation

#: (file, recorded, this twin) fingerprint mismatches already warned of in this process.
_WARNED_FINGERPRINTS: set[tuple[str, str, str]] = set()


def tilt_shuttle(quat: np.ndarray, tilt_deg: float) -> None:
    """Turn the orientation ``quat`` (a view, w x y z) by ``tilt_deg`` about world -x, in place."""
    if tilt_deg:
        half = math.radians(tilt_deg) / 2
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, np.array([math.cos(half), -math.sin(half), 0.0, 0.0]), quat.copy())
        quat[:] = out


@dataclass(frozen=True)
class TwinAddresses:
    """Where the twin's named things live in MuJoCo's arrays, for loops that must be fast.

    ``data.qpos[a.hit_qpos]`` is q, ``data.qvel[a.hit_qvel]`` is qdot, ``data.ctrl[a.ctrl_hit]``
    the hit-motor command; everything else should go through :class:`Twin`'s methods.
    """

    hit_qpos: int  #: qpos index of the hit joint (q, rad)
    hit_qvel: int  #: qvel index of the hit joint (qdot, rad/s)
    flex_qpos: int  #: qpos index of the racket's flex joint (rad)
    flex_qvel: int  #: qvel index of the racket's flex joint (rad/s)
    rail_qpos: int  #: qpos index of the linear axis (m)
    roll_qpos: int  #: qpos index of the rotation axis (rad)
    shuttle_qpos: int  #: first of the shuttle free joint's 7 qpos (position m, quaternion)
    shuttle_qvel: int  #: first of its 6 qvel (linear m/s, then angular rad/s)
    ctrl_hit: int  #: ctrl index of the hit motor (V)
    contact_sensor: int  #: sensordata index of racket_shuttle_contact: found (> 0), then the point (3)
    hold_eq: int  #: eq_active index of the drop mechanism's hold
    lock_eqs: tuple[int, ...]  #: eq_active indices of the axis locks (rail, roll)
    racket_head_body: int
    shuttle_body: int
    sweet_spot_site: int
    shuttle_centre_site: int
    shuttle_cork_site: int
    serve_ready_key: int  #: keyframe of eq. (1)

    @classmethod
    def of(cls, m: mujoco.MjModel) -> TwinAddresses:
        """The addresses in ``m`` (which must define :data:`.scene.REQUIRED_NAMES`)."""
        return cls(
            hit_qpos=int(m.joint("hit").qposadr[0]),
            hit_qvel=int(m.joint("hit").dofadr[0]),
            flex_qpos=int(m.joint("racket_flex").qposadr[0]),
            flex_qvel=int(m.joint("racket_flex").dofadr[0]),
            rail_qpos=int(m.joint("rail").qposadr[0]),
            roll_qpos=int(m.joint("roll").qposadr[0]),
            shuttle_qpos=int(m.joint("shuttle_free").qposadr[0]),
            shuttle_qvel=int(m.joint("shuttle_free").dofadr[0]),
            ctrl_hit=int(m.actuator("hit_motor").id),
            contact_sensor=int(m.sensor("racket_shuttle_contact").adr[0]),
            hold_eq=int(m.equality("shuttle_hold").id),
            lock_eqs=(int(m.equality("lock_rail").id), int(m.equality("lock_roll").id)),
            racket_head_body=int(m.body("racket_head").id),
            shuttle_body=int(m.body("shuttle").id),
            sweet_spot_site=int(m.site("sweet_spot").id),
            shuttle_centre_site=int(m.site("shuttle_centre").id),
            shuttle_cork_site=int(m.site("shuttle_cork").id),
            serve_ready_key=int(m.key("serve_ready").id),
        )


class Twin:
    """The MuJoCo twin with named accessors in SI units.

    ``twin.model`` and ``twin.data`` are the plain MuJoCo objects; everything a
    controller, scenario or report needs is read through the methods below. Loops that
    must be fast index ``twin.data`` with the public, read-only ``twin.addresses``.
    """

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        *,
        scene_path: str | Path | None = None,
        variation: ModelVariation | None = None,
        aero: AeroConfig | None = None,
        contact_substeps: int = 8,
        feather_substeps: int = 2,
        aero_plugin: bool | None = None,
        step: StepBackend | None = None,
    ) -> None:
        """``step``: the physics step's backend, ``"c"`` or ``"python"`` (None: by the rule of
        :mod:`.step.backend`, ``BADMINTON_TWIN_STEP`` or automatic)."""
        self.model = model if model is not None else load_model(scene_path, aero_plugin=aero_plugin)
        if variation is not None:
            variation.apply(self.model)
        self.data = mujoco.MjData(self.model)
        self._fingerprint_views: tuple[int, tuple[np.ndarray, ...]] | None = None
        m = self.model
        #: MuJoCo array indices of the named joints, actuator, sensor, ... (read only)
        self.addresses: TwinAddresses = TwinAddresses.of(m)
        a = self.addresses
        #: steps with the shuttle's aerodynamics and fine substeps around racket contacts
        self.stepper = ShuttleStepper(
            m, self.data, aero, substeps=contact_substeps, feather_substeps=feather_substeps, step=step
        )
        #: string-bed contacts since the last reset or release
        self.contacts = ContactLog()
        self._bed_geom = int(m.geom("string_bed").id)
        self._cork_geom = int(m.geom("shuttle_cork").id)
        self._cork_hit: np.ndarray | None = None
        lo, hi = m.actuator_ctrlrange[a.ctrl_hit]
        self.drive_limit_v: float = float(min(-lo, hi))
        lo, hi = m.jnt_range[m.joint("hit").id]
        self.hit_range_rad: tuple[float, float] = (float(lo), float(hi))
        #: The drive's dead time (s) this twin is known to have: 0 on the base twin, a
        #: calibration's fitted one on the calibrated twin (``Calibration.twin``). An open-loop
        #: plan built on the twin leads by it; a serve's own dead time is its ``ServeConfig``'s.
        self.calibrated_drive_delay_s: float = 0.0
        self._scratch = mujoco.MjData(m)
        self._hit_point: np.ndarray | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, hit_angle_rad: float | None = None) -> None:
        """Reset to the ``serve_ready`` keyframe (eq. 1), shuttle held, axes locked."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.addresses.serve_ready_key)
        self.contacts.clear()
        self.stepper.reset()
        if hit_angle_rad is not None:
            self.data.qpos[self.addresses.hit_qpos] = self._checked_hit_angle(hit_angle_rad)
        mujoco.mj_forward(self.model, self.data)

    def set_hit_state(
        self, q_rad: float, qdot_rad_s: float, flex_rad: float = 0.0, flex_rate_rad_s: float = 0.0
    ) -> None:
        """Put the racket at hit angle ``q_rad`` moving at ``qdot_rad_s``, its head deflected
        by ``flex_rad`` at ``flex_rate_rad_s``; the rest of the state is kept. Recomputes the
        derived quantities (``mj_forward``)."""
        a, d = self.addresses, self.data
        d.qpos[a.hit_qpos] = self._checked_hit_angle(q_rad)
        d.qvel[a.hit_qvel] = require_finite("qdot_rad_s", qdot_rad_s)
        d.qpos[a.flex_qpos] = require_finite("flex_rad", flex_rad)
        d.qvel[a.flex_qvel] = require_finite("flex_rate_rad_s", flex_rate_rad_s)
        mujoco.mj_forward(self.model, d)

    def _checked_hit_angle(self, q_rad: float) -> float:
        q = require_finite("hit_angle_rad", q_rad)
        lo, hi = self.hit_range_rad
        if not lo <= q <= hi:
            raise TwinError(f"hit angle {q:.4f} rad outside the joint range [{lo:.4f}, {hi:.4f}]")
        return q

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps (the shuttle's aerodynamics and contact substeps included)."""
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
        self.data.ctrl[self.addresses.ctrl_hit] = u_v

    def drive_voltage(self) -> float:
        """The voltage the drive applies (the command, saturated)."""
        u = float(self.data.ctrl[self.addresses.ctrl_hit])
        return max(-self.drive_limit_v, min(self.drive_limit_v, u))

    @property
    def torque_per_volt_nm_v(self) -> float:
        return float(self.model.actuator_gear[self.addresses.ctrl_hit, 0])

    def hit_inertia_kg_m2(self) -> float:
        """Inertia about the hit axis of everything it drives, racket rigid (at q = 0)."""
        d = self._scratch
        mujoco.mj_resetDataKeyframe(self.model, d, self.addresses.serve_ready_key)
        d.qpos[self.addresses.hit_qpos] = 0.0
        d.qpos[self.addresses.flex_qpos] = 0.0
        mujoco.mj_forward(self.model, d)
        mass = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, mass)
        return float(mass[self.addresses.hit_qvel, self.addresses.hit_qvel])

    def nominal_acceleration_rad_s2(self) -> float:
        """Acceleration at full drive voltage of the rigid, frictionless racket."""
        return self.torque_per_volt_nm_v * self.drive_limit_v / self.hit_inertia_kg_m2()

    # ------------------------------------------------------------------ axes
    def lock_axes(self, locked: bool = True) -> None:
        """Lock (or free) the linear and rotation axes: equality constraints."""
        for eq in self.addresses.lock_eqs:
            self.data.eq_active[eq] = 1 if locked else 0

    def rail_position(self) -> float:
        return float(self.data.qpos[self.addresses.rail_qpos])

    def roll_angle(self) -> float:
        return float(self.data.qpos[self.addresses.roll_qpos])

    # ------------------------------------------------------------------ racket
    def hit_angle(self) -> float:
        """q, the hit-joint angle in rad (0 at the hit point)."""
        return float(self.data.qpos[self.addresses.hit_qpos])

    def hit_velocity(self) -> float:
        """qdot in rad/s."""
        return float(self.data.qvel[self.addresses.hit_qvel])

    def flex_angle(self) -> float:
        """Deflection of the racket head at the throat, rad."""
        return float(self.data.qpos[self.addresses.flex_qpos])

    def flex_velocity(self) -> float:
        return float(self.data.qvel[self.addresses.flex_qvel])

    def racket_head_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and orientation quaternion (w, x, y, z) of the racket head frame."""
        return self.data.xpos[self.addresses.racket_head_body].copy(), self.data.xquat[
            self.addresses.racket_head_body
        ].copy()

    def sweet_spot_position(self) -> np.ndarray:
        return self.data.site_xpos[self.addresses.sweet_spot_site].copy()

    def sweet_spot_velocity(self) -> np.ndarray:
        """Linear velocity of the sweet spot in the world frame, m/s."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.addresses.sweet_spot_site, vel, 0
        )
        return vel[3:].copy()

    def hit_point(self) -> np.ndarray:
        """Where the sweet spot is at the hit pose q = 0 with an undeflected racket."""
        if self._hit_point is None:
            d = self._scratch
            mujoco.mj_resetDataKeyframe(self.model, d, self.addresses.serve_ready_key)
            d.qpos[self.addresses.hit_qpos] = 0.0
            d.qpos[self.addresses.flex_qpos] = 0.0
            mujoco.mj_kinematics(self.model, d)
            self._hit_point = d.site_xpos[self.addresses.sweet_spot_site].copy()
        return self._hit_point.copy()

    # ------------------------------------------------------------------ shuttle
    def shuttle_position(self) -> np.ndarray:
        """The shuttle's centre of mass, m (world)."""
        return self.data.site_xpos[self.addresses.shuttle_centre_site].copy()

    def shuttle_cork_position(self) -> np.ndarray:
        return self.data.site_xpos[self.addresses.shuttle_cork_site].copy()

    def shuttle_velocity(self) -> np.ndarray:
        """Linear velocity of the shuttle's centre of mass (``shuttle_centre``), m/s (world)."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.addresses.shuttle_centre_site, vel, 0
        )
        return vel[3:].copy()

    def shuttle_com_velocity(self) -> np.ndarray:
        """Linear velocity of the shuttle's centre of mass, m/s (world)."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self.addresses.shuttle_body, vel, 0
        )
        return vel[3:].copy()

    def shuttle_spin_rad_s(self) -> float:
        """Angular speed of the shuttle, rad/s."""
        w = self.data.qvel[self.addresses.shuttle_qvel + 3 : self.addresses.shuttle_qvel + 6]
        return float(np.linalg.norm(w))

    def shuttle_mass_kg(self) -> float:
        return float(self.model.body_subtreemass[self.addresses.shuttle_body])

    def shuttle_axis(self) -> np.ndarray:
        """Unit vector from the cork towards the skirt (world); (0, 0, 1) when held cork-down."""
        return self.data.xmat[self.addresses.shuttle_body].reshape(3, 3)[:, 2].copy()

    def cork_hit_position(self) -> np.ndarray:
        """Where the cork centre is when it touches the sweet spot of the racket at q = 0."""
        if self._cork_hit is None:
            d = self._scratch
            mujoco.mj_resetDataKeyframe(self.model, d, self.addresses.serve_ready_key)
            d.qpos[self.addresses.hit_qpos] = 0.0
            d.qpos[self.addresses.flex_qpos] = 0.0
            mujoco.mj_kinematics(self.model, d)
            normal = d.geom_xmat[self._bed_geom].reshape(3, 3)[:, 1]
            radius = float(self.model.geom_size[self._cork_geom][0])
            self._cork_hit = d.site_xpos[self.addresses.sweet_spot_site] + radius * normal
        return self._cork_hit.copy()

    def release_shuttle(
        self, offset_m: np.ndarray | None = None, tilt_deg: float = 0.0, forward: bool = True
    ) -> None:
        """Open the drop mechanism: the shuttle falls from rest.

        ``offset_m`` (3,) moves the point of release, for studies of release jitter;
        ``tilt_deg`` tilts the shuttle about its centre of mass and the world x axis (the
        racket's length at the hit), the skirt leaning towards +y (away from the racket).
        ``forward=False`` leaves MuJoCo's derived quantities as they were (a caller that reads
        only the state and sets it again, as the shuttle-alone fall does: serve_timeline).
        """
        a = self.addresses
        q = self.data.qpos
        if offset_m is not None:
            off = np.asarray(offset_m, dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)):
                raise TwinError(f"release offset must be 3 finite numbers in m, got {offset_m!r}")
            q[a.shuttle_qpos : a.shuttle_qpos + 3] += off
        tilt_shuttle(q[a.shuttle_qpos + 3 : a.shuttle_qpos + 7], require_finite("tilt_deg", tilt_deg))
        self.data.qvel[a.shuttle_qvel : a.shuttle_qvel + 6] = 0.0
        self.data.eq_active[a.hold_eq] = 0
        self.contacts.clear()
        self.stepper.reset()
        if forward:
            mujoco.mj_forward(self.model, self.data)

    def first_racket_contact(self) -> RacketContact | None:
        """The first string-bed contact since the last reset or release (or None)."""
        return self.contacts.first

    def shuttle_held(self) -> bool:
        return bool(self.data.eq_active[self.addresses.hold_eq])

    # ------------------------------------------------------------------ contact
    def racket_shuttle_contact(self) -> np.ndarray | None:
        """The deepest racket-shuttle contact point (world, m), or None."""
        adr = self.addresses.contact_sensor
        if self.data.sensordata[adr] > 0.0:
            return self.data.sensordata[adr + 1 : adr + 4].copy()
        return None

    def physics_fingerprint(self, salt: str = "") -> str:
        """A short hash of the physics values a controller is tuned to (masses, inertias, joint
        damping and friction, stiffness, ranges, the drive, the time step): two twins with the
        same fingerprint serve alike. Plan, policy and export files record it. A ``salt`` (a
        method version, as the identified-model cache uses) is hashed first; ``""`` adds nothing."""
        h = hashlib.sha256()
        h.update(salt.encode())
        h.update(np.asarray(self.model.opt.timestep, dtype=float).tobytes())
        for arr in self._fingerprint_arrays():
            h.update(arr.data)  # its bytes, as tobytes() gives them (C-contiguous float64)
        return h.hexdigest()[:16]

    def physics_key(self) -> bytes:
        """The values :meth:`physics_fingerprint` hashes (the time step, then its arrays), as
        bytes: exact where the fingerprint is a short hash, and cheaper to make, for a cache
        key taken at every serve (``ServeRunner.fall_key``)."""
        step = np.asarray(self.model.opt.timestep, dtype=float).reshape(1)
        return np.concatenate((step, *self._fingerprint_arrays()), axis=None).tobytes()

    def _fingerprint_arrays(self) -> tuple[np.ndarray, ...]:
        """The model's arrays :meth:`physics_fingerprint` hashes: views of the model's memory
        (their values read at every hash), looked up once per model (a copied twin's model
        has another address; the views keep theirs alive)."""
        model = self.model
        cached = self._fingerprint_views
        if cached is None or cached[0] != model._address:
            views = tuple(
                np.ascontiguousarray(np.asarray(arr, dtype=float))
                for arr in (
                    model.body_mass,
                    model.body_inertia,
                    model.body_ipos,
                    model.body_pos,
                    model.dof_armature,
                    model.dof_damping,
                    model.dof_frictionloss,
                    model.jnt_stiffness,
                    model.jnt_range,
                    model.actuator_gear,
                    model.actuator_ctrlrange,
                )
            )
            if not all(v.base is not None for v in views):  # a copy would not see the model change
                raise TwinError("the model's physics arrays are not views of its memory")
            cached = self._fingerprint_views = (model._address, views)
        return cached[1]

    def warn_if_other_physics(self, source: str | Path, recorded: object, made: str = "made") -> bool:
        """Warn (:class:`TwinWarning`, once per file and twin per process) when ``recorded``, the
        fingerprint a plan, policy or export file records, is not this twin's; files that record
        none (``recorded`` not a string) pass silently. Returns whether the fingerprints differ."""
        if not isinstance(recorded, str):
            return False
        mine = self.physics_fingerprint()
        if recorded == mine:
            return False
        key = (str(source), recorded, mine)
        if key not in _WARNED_FINGERPRINTS:
            _WARNED_FINGERPRINTS.add(key)
            warnings.warn(
                f"{source} was {made} on a twin with other physics (fingerprint {recorded}, this twin {mine})",
                TwinWarning,
                stacklevel=2,
            )
        return True

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters that are non-zero (empty when all is well)."""
        counts = self.data.warning.number
        return {mujoco.mjtWarning(int(i)).name: int(counts[i]) for i in counts.nonzero()[0]}
