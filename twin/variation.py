"""Model mismatch: multiplicative variations of the twin's physical parameters.

:class:`ModelVariation` says which MJCF values it scales (:attr:`ModelVariation.VARIED_ARRAYS`)
and by what; :class:`VariationApplier` keeps one model's base values so that variation after
variation can be applied to the same model without reloading it.

A varied model's derived constants (MuJoCo's ``dof_invweight0``, which sets the softness of the
friction-loss constraint, ``body_invweight0``, ``body_subtreemass``, ``actuator_acc0``, ...:
:attr:`ModelVariation.DERIVED_ARRAYS`) are recomputed by ``mujoco.mj_setConst`` after the
scaling, as compiling an MJCF with the varied values would give them, and so are the two
statistics MuJoCo's compiler derives from them (``stat.meaninertia``, the constraint solver's
tolerance scale, and ``stat.meanmass``; ``mj_setConst`` leaves them).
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
    #: The constants MuJoCo derives from them (``mujoco.mj_setConst``; :class:`VariationApplier`
    #: restores them too).
    DERIVED_ARRAYS: ClassVar[tuple[str, ...]] = (
        "body_subtreemass",
        "body_invweight0",
        "dof_invweight0",
        "dof_M0",
        "tendon_invweight0",
        "tendon_length0",
        "flexedge_invweight0",
        "flexedge_length0",
        "actuator_acc0",
        "actuator_length0",
        "cam_pos0",
        "cam_poscom0",
        "cam_mat0",
        "light_pos0",
        "light_poscom0",
        "light_dir0",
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

    def apply(
        self,
        model: mujoco.MjModel,
        where: VariedEntries | None = None,
        scratch: mujoco.MjData | None = None,
    ) -> mujoco.MjModel:
        """Scale the parameters of ``model`` in place, recompute its derived constants
        (:attr:`DERIVED_ARRAYS`, as compiling would) and return it. ``where``: the model's
        :class:`VariedEntries`, looked up here if not given; ``scratch``: an MjData of
        ``model`` that ``mj_setConst`` may overwrite (made here if not given). The nominal
        variation leaves the model untouched."""
        if self == NOMINAL:
            return model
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
        return recompute_constants(model, scratch)


def recompute_constants(model: mujoco.MjModel, scratch: mujoco.MjData | None = None) -> mujoco.MjModel:
    """Recompute in place what MuJoCo's compiler derives from a model's masses, inertias,
    gains and body frames (:attr:`ModelVariation.DERIVED_ARRAYS` by ``mj_setConst``, and the
    two statistics it leaves), after they were changed at run time: by a variation, or by a
    robot design (its gear, its turned racket face). ``scratch``: an MjData of ``model`` that
    may be overwritten (made here if not given). Returns ``model``."""
    mujoco.mj_setConst(model, scratch if scratch is not None else mujoco.MjData(model))
    model.stat.meaninertia, model.stat.meanmass = _mean_statistics(model)
    return model


def _mean_statistics(model: mujoco.MjModel) -> tuple[float, float]:
    """(stat.meaninertia, stat.meanmass) as MuJoCo's compiler computes them: the mean of the
    mass matrix's diagonal at qpos0 (``dof_M0``) and of the bodies' masses but the world's,
    summed in order (to the compiler's last bit)."""
    inertia = float(np.add.accumulate(model.dof_M0)[-1]) if model.nv else 0.0  # in order
    mass = float(np.add.accumulate(model.body_mass[1:])[-1]) if model.nbody > 1 else 0.0
    return inertia / max(model.nv, 1), mass / max(model.nbody - 1, 1)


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

    The model's values of :attr:`ModelVariation.VARIED_ARRAYS` and
    :attr:`ModelVariation.DERIVED_ARRAYS` are copied when the applier is made (the base);
    :meth:`apply` restores them and then scales, so the model ends up as ``variation.apply``
    would leave a fresh copy of the base model (a scratch MjData for ``mj_setConst`` is kept).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        names = (*ModelVariation.VARIED_ARRAYS, *ModelVariation.DERIVED_ARRAYS)
        self._base = {name: getattr(model, name).copy() for name in names}
        self._base_statistics = (float(model.stat.meaninertia), float(model.stat.meanmass))
        self._scratch = mujoco.MjData(model)
        #: the model's arrays (views of its memory, kept) with their base values: the scaled
        #: ones, and the derived ones (the non-empty: what ``mj_setConst`` rewrites)
        self._scaled_views = [(getattr(model, n), self._base[n]) for n in ModelVariation.VARIED_ARRAYS]
        derived = ModelVariation.DERIVED_ARRAYS
        self._derived_views = [(getattr(model, n), self._base[n]) for n in derived if self._base[n].size]
        self._where = VariedEntries.of(model)
        self._current: ModelVariation | None = NOMINAL

    @property
    def current(self) -> ModelVariation | None:
        """The variation the model has now (None after a failed :meth:`apply`)."""
        return self._current

    def restore(self) -> None:
        """Put the base values back."""
        self._restore_scaled()
        for view, base in self._derived_views:
            np.copyto(view, base)
        self.model.stat.meaninertia, self.model.stat.meanmass = self._base_statistics
        self._current = NOMINAL

    def recompute(self) -> None:
        """Recompute the derived constants after a further edit of the model on top of the
        applied variation (a robot design's gear and face: :mod:`.design`); :meth:`restore`
        puts the base back."""
        recompute_constants(self.model, self._scratch)

    def _restore_scaled(self) -> None:
        for view, base in self._scaled_views:
            np.copyto(view, base)

    def apply(self, variation: ModelVariation) -> mujoco.MjModel:
        """Restore the base values, scale them by ``variation``; a no-op when the model has
        it already. Returns the model."""
        if variation == self._current:
            return self.model
        if variation == NOMINAL:
            self.restore()
            return self.model
        self._restore_scaled()  # (the derived constants: recomputed by the scaling)
        self._current = None  # unknown until the scaling has gone through
        variation.apply(self.model, self._where, self._scratch)
        self._current = variation
        return self.model
