"""The robot's design, as a user designing the next robot would change it (issue 23).

Unlike :class:`~badminton_twin.twin.variation.ModelVariation` (hardware that differs from
what the controller was designed for), a :class:`RobotDesign` is the robot's own: the
controllers are designed for it.

* ``drive_authority_scale`` k: the drive's torque bound, gear x voltage bound, times k (the
  gear is scaled; the voltage bound stays the paper's 0.2 V);
* ``face_angle_deg``: how far the racket face is opened, the head turned about the shaft
  (the scene's 25 deg, assets/README.md step 10); the drop point moves with the sweet spot so
  that the cork still meets it at q = 0 (:meth:`RobotDesign.release`);
* ``shuttle_presentation``: ``"cork_down"`` (this platform's drop mechanism: dropped cork
  down, met side-on) or ``"skirt_held"`` (held by the skirt with its axis along the face
  normal, the cork at the strings, and let go 0.3 m above the hit: the shortest drop that
  leaves the motion its time; it turns little in that fall).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from badminton_twin.twin.errors import TwinError, require_finite, require_positive
from badminton_twin.twin.variation import recompute_constants

__all__ = ["PRESENTATIONS", "SCENE_FACE_ANGLE_DEG", "RobotDesign"]

PRESENTATIONS = ("cork_down", "skirt_held")
SCENE_FACE_ANGLE_DEG = 25.0  #: the scene's racket_head euler (assets/README.md step 10)
#: the drop of a shuttle held by its skirt (the cork-down drop is the scene's or the study's)
SKIRT_HELD_DROP_M = 0.3
_CORK_BEHIND_COM_M = 0.016  #: the cork centre behind the centre of mass (step 1)
_CORK_RADIUS_M = 0.013


def _hit_pose(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(sweet spot, face normal) at q = 0."""
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("hit_pose").id)
    mujoco.mj_forward(model, d)
    s = d.site_xpos[model.site("sweet_spot").id].copy()
    n = d.geom_xmat[model.geom("string_bed").id].reshape(3, 3)[:, 1].copy()
    return s, n


@dataclass(frozen=True)
class RobotDesign:
    """What a robot designer changes: the drive's authority, the face, the presentation."""

    drive_authority_scale: float = 1.0
    face_angle_deg: float = SCENE_FACE_ANGLE_DEG
    shuttle_presentation: str = "cork_down"

    def __post_init__(self) -> None:
        require_positive("drive_authority_scale", self.drive_authority_scale)
        face = require_finite("face_angle_deg", self.face_angle_deg)
        if not 0.0 <= face < 90.0:
            raise TwinError(f"face_angle_deg must be in [0, 90), got {face}")
        if self.shuttle_presentation not in PRESENTATIONS:
            raise TwinError(
                f"shuttle_presentation must be one of {', '.join(PRESENTATIONS)}, got {self.shuttle_presentation!r}"
            )

    @property
    def nominal(self) -> bool:
        return self == SCENE_DESIGN

    def apply(self, model: mujoco.MjModel, base_gear: float | None = None) -> mujoco.MjModel:
        """Give ``model`` this design in place (the gear from ``base_gear`` when given, else
        from the model's own: apply once to a fresh model), its derived constants recomputed
        as compiling would (:func:`.variation.recompute_constants`); returns it."""
        act = model.actuator("hit_motor").id
        gear = float(model.actuator_gear[act, 0]) if base_gear is None else base_gear
        model.actuator_gear[act, 0] = gear * self.drive_authority_scale
        if self.face_angle_deg != SCENE_FACE_ANGLE_DEG:  # the scene's own quaternion otherwise
            self.apply_face(model)
        if not self.nominal:
            recompute_constants(model)
        return model

    def apply_face(self, model: mujoco.MjModel) -> None:
        """Turn the racket head about the shaft to this design's face angle."""
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, np.array([1.0, 0.0, 0.0]), math.radians(self.face_angle_deg))
        model.body_quat[model.body("racket_head").id] = q

    def release(
        self, model: mujoco.MjModel, drop_height_m: float | None
    ) -> tuple[float, np.ndarray, float | None]:
        """(tilt of the shuttle at release, deg; the release point's move, m; the drop) for
        this design's face: the cork's meeting point S + r_cork n moves with the face, and a
        shuttle held by its skirt is tilted with its axis along the normal about its centre
        of mass, the cork kept in place. ``model`` is left as it was."""
        head = model.body("racket_head").id
        kept = model.body_quat[head].copy()
        RobotDesign().apply_face(model)
        s0, n0 = _hit_pose(model)
        self.apply_face(model)
        s1, n1 = _hit_pose(model)
        model.body_quat[head] = kept
        shift = (s1 + _CORK_RADIUS_M * n1) - (s0 + _CORK_RADIUS_M * n0)
        if self.shuttle_presentation == "cork_down":
            return 0.0, shift, drop_height_m
        tilt = 90.0 - self.face_angle_deg  # the axis (cork -> skirt) along the face normal
        axis = np.array([0.0, math.sin(math.radians(tilt)), math.cos(math.radians(tilt))])
        shift = shift + _CORK_BEHIND_COM_M * (axis - np.array([0.0, 0.0, 1.0]))
        return tilt, shift, SKIRT_HELD_DROP_M if drop_height_m is None else drop_height_m


#: The scene's own design (nothing changed)
SCENE_DESIGN = RobotDesign()
