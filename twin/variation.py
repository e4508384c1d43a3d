"""Model mismatch: multiplicative variations of the twin's physical parameters.

:class:`ModelVariation` says which MJCF values it scales (:attr:`ModelVariation.VARIED_ARRAYS`)
and by what; :class:`VariationApplier` keeps one model's base values so that variation after
variation can be applied to the same model without reloading it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import ClassVar

import mujoco
import numpy as np

from badminton_twin.twin.errors import require_positive


@dataclass(frozen=True)
class ModelVariation:
    """Multiplicative mismatch of the twin's physical parameters (1.0 = nominal).

    Used to ask how a controller designed on the nominal twin fares on hardware that
    differs from it. Each factor scales the named MJCF value(s).
    """

    racket_inertia_scale: float = 1.0  #: racket shaft and head mass and inertia
    rotor_inertia_scale: float = 1.0  #: hit-joint armature (motor rotor)
    drive_gain_scale: float = 1.0  #: hit_motor gear (torque per volt)
    bearing_friction_scale: float = 1.0  #: hit-joint damping and frictionloss (multiplies both below)
    flex_stiffness_scale: float = 1.0  #: racket_flex stiffness
    flex_damping_scale: float = 1.0  #: racket_flex damping
    coulomb_friction_scale: float = 1.0  #: hit-joint frictionloss (Coulomb), times bearing_friction_scale
    viscous_friction_scale: float = 1.0  #: hit-joint damping (viscous), times bearing_friction_scale

    #: The MjModel arrays :meth:`apply` scales (and :class:`VariationApplier` restores).
    VARIED_ARRAYS: ClassVar[tuple[str, ...]] = (
        "body_mass",
        "body_inertia",
        "dof_armature",
        "actuator_gear",
        "dof_damping",
        "dof_frictionloss",
        "jnt_stiffness",
    )
    #: The names of the factors, in field order (set below the class).
    KEYS: ClassVar[tuple[str, ...]]

    def __post_init__(self) -> None:
        for key in self.KEYS:
            require_positive(key, getattr(self, key))

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> ModelVariation:
        """The variation whose factors are ``values[key]`` for every key in :attr:`KEYS` that
        ``values`` has (a missing key is nominal; other entries are ignored)."""
        return cls(**{key: float(values[key]) for key in cls.KEYS if key in values})  # type: ignore[arg-type]

    def as_tuple(self) -> tuple[float, ...]:
        """The factors in the order of :attr:`KEYS`."""
        return tuple(getattr(self, key) for key in self.KEYS)

    def apply(self, model: mujoco.MjModel, where: VariedEntries | None = None) -> mujoco.MjModel:
        """Scale the parameters of ``model`` in place and return it (``where``: the model's
        :class:`VariedEntries`, looked up here if not given)."""
        w = where if where is not None else VariedEntries.of(model)
        for b in w.racket_bodies:
            model.body_mass[b] *= self.racket_inertia_scale
            model.body_inertia[b] *= self.racket_inertia_scale
        model.dof_armature[w.hit_dof] *= self.rotor_inertia_scale
        model.actuator_gear[w.motor, 0] *= self.drive_gain_scale
        model.dof_damping[w.hit_dof] *= self.bearing_friction_scale * self.viscous_friction_scale
        model.dof_frictionloss[w.hit_dof] *= self.bearing_friction_scale * self.coulomb_friction_scale
        model.jnt_stiffness[w.flex_joint] *= self.flex_stiffness_scale
        model.dof_damping[w.flex_dof] *= self.flex_damping_scale
        return model


ModelVariation.KEYS = tuple(f.name for f in fields(ModelVariation))
#: No variation (what a restored model has)
NOMINAL = ModelVariation()


@dataclass(frozen=True)
class VariedEntries:
    """Where in one model :meth:`ModelVariation.apply` scales (looked up by name once)."""

    racket_bodies: tuple[int, int]  #: racket_shaft, racket_head
    hit_dof: int
    motor: int  #: hit_motor
    flex_joint: int
    flex_dof: int

    @classmethod
    def of(cls, model: mujoco.MjModel) -> VariedEntries:
        hit, flex = model.joint("hit"), model.joint("racket_flex")
        return cls(
            (int(model.body("racket_shaft").id), int(model.body("racket_head").id)),
            int(hit.dofadr[0]),
            int(model.actuator("hit_motor").id),
            int(flex.id),
            int(flex.dofadr[0]),
        )


class VariationApplier:
    """Applies variations, one after another, to one model.

    The model's values of :attr:`ModelVariation.VARIED_ARRAYS` are copied when the applier
    is made (the base); :meth:`apply` restores them and then scales, so the model ends up
    as ``variation.apply`` would leave a fresh copy of the base model.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._base = {name: getattr(model, name).copy() for name in ModelVariation.VARIED_ARRAYS}
        #: the model's arrays (views of its memory, kept) with their base values
        self._views = [(getattr(model, name), base) for name, base in self._base.items()]
        self._where = VariedEntries.of(model)
        self._current: ModelVariation | None = NOMINAL

    @property
    def current(self) -> ModelVariation | None:
        """The variation the model has now (None after a failed :meth:`apply`)."""
        return self._current

    def restore(self) -> None:
        """Put the base values back."""
        for view, base in self._views:
            np.copyto(view, base)
        self._current = NOMINAL

    def apply(self, variation: ModelVariation) -> mujoco.MjModel:
        """Restore the base values, scale them by ``variation``; a no-op when the model has
        it already. Returns the model."""
        if variation == self._current:
            return self.model
        self.restore()
        self._current = None  # unknown until the scaling has gone through
        variation.apply(self.model, self._where)
        self._current = variation
        return self.model
