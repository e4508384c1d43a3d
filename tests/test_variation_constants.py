"""A varied model's derived constants are those compiling the varied MJCF gives.

MuJoCo derives constants from the masses, inertias and gains when it compiles: among them
``dof_invweight0``, the scale of the friction-loss and limit constraints' softness.
:meth:`ModelVariation.apply` scales the values at run time and recomputes them
(``mj_setConst``). Checked against the compiler itself (an MjSpec edited to the varied values)
and against a physical law: scaling every inertia, friction, stiffness and the drive's gain by
one factor ``c`` multiplies every torque and the inertia about the hit axis by ``c``, so the
motion under the same voltage is the same.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import ModelVariation, Twin, VariationApplier
from badminton_twin.twin._assets import default_scene_path
from badminton_twin.twin.experiment import HitAxis

VARIED = ModelVariation(
    racket_inertia_scale=1.3,
    rotor_inertia_scale=0.8,
    drive_gain_scale=1.15,
    bearing_friction_scale=1.2,
    flex_stiffness_scale=0.7,
    flex_damping_scale=1.6,
    coulomb_friction_scale=1.4,
    viscous_friction_scale=0.6,
)


def _edited_spec(v: ModelVariation) -> mujoco.MjModel:
    """The serve scene compiled from its MJCF with the values ``v`` gives (the racket bodies'
    mass and inertia stated explicitly, as the scene compiles them from their geoms)."""
    spec = mujoco.MjSpec.from_file(str(default_scene_path()))
    nominal = spec.compile()
    for name in ("racket_shaft", "racket_head"):
        body, i = spec.body(name), nominal.body(name).id
        body.explicitinertial = True
        body.mass = float(nominal.body_mass[i]) * v.racket_inertia_scale
        body.ipos = nominal.body_ipos[i].copy()
        body.iquat = nominal.body_iquat[i].copy()
        body.inertia = nominal.body_inertia[i] * v.racket_inertia_scale
    hit, flex = spec.joint("hit"), spec.joint("racket_flex")
    hit.armature *= v.rotor_inertia_scale
    hit.damping[0] *= v.bearing_friction_scale * v.viscous_friction_scale
    hit.frictionloss *= v.bearing_friction_scale * v.coulomb_friction_scale
    flex.stiffness[0] *= v.flex_stiffness_scale
    flex.damping[0] *= v.flex_damping_scale
    spec.actuator("hit_motor").gear[0] *= v.drive_gain_scale
    return spec.compile()


@pytest.mark.parametrize("how", ["apply", "applier"])
def test_a_varied_model_has_the_constants_its_compiled_mjcf_has(how):
    compiled = _edited_spec(VARIED)
    tw = Twin()
    nominal = {n: getattr(tw.model, n).copy() for n in ModelVariation.DERIVED_ARRAYS}
    stat = (tw.model.stat.meaninertia, tw.model.stat.meanmass)
    if how == "apply":
        VARIED.apply(tw.model)
    else:
        applier = VariationApplier(tw.model)
        applier.apply(ModelVariation(racket_inertia_scale=0.5, drive_gain_scale=2.0))
        applier.apply(VARIED)
    m = tw.model
    for name in ModelVariation.VARIED_ARRAYS:
        np.testing.assert_allclose(getattr(m, name), getattr(compiled, name), rtol=1e-14, err_msg=name)
    moved = []
    for name in ModelVariation.DERIVED_ARRAYS:
        np.testing.assert_allclose(
            getattr(m, name), getattr(compiled, name), rtol=1e-12, atol=1e-15, err_msg=name
        )
        if not np.array_equal(getattr(m, name), nominal[name]):
            moved.append(name)
    # the constants the variation changes did change (the check above is not vacuous)
    assert {"dof_invweight0", "body_invweight0", "body_subtreemass", "actuator_acc0"} <= set(moved)
    assert m.stat.meaninertia == pytest.approx(compiled.stat.meaninertia, rel=1e-12)
    assert m.stat.meanmass == pytest.approx(compiled.stat.meanmass, rel=1e-12)
    assert (m.stat.meaninertia, m.stat.meanmass) != stat


def test_the_applier_gives_the_constants_a_fresh_model_with_the_variation_has_bit_for_bit():
    tw, fresh = Twin(), Twin(variation=VARIED)
    applier = VariationApplier(tw.model)
    applier.apply(ModelVariation(racket_inertia_scale=0.5, drive_gain_scale=2.0))
    applier.apply(VARIED)
    for name in ModelVariation.DERIVED_ARRAYS:
        assert np.array_equal(getattr(tw.model, name), getattr(fresh.model, name)), name
    assert (tw.model.stat.meaninertia, tw.model.stat.meanmass) == (
        fresh.model.stat.meaninertia,
        fresh.model.stat.meanmass,
    )


def test_the_applier_restores_the_nominal_constants_bit_for_bit():
    tw = Twin()
    nominal = {n: getattr(tw.model, n).copy() for n in ModelVariation.DERIVED_ARRAYS}
    stat = (tw.model.stat.meaninertia, tw.model.stat.meanmass)
    applier = VariationApplier(tw.model)
    applier.apply(VARIED)
    assert not np.array_equal(tw.model.dof_invweight0, nominal["dof_invweight0"])
    applier.apply(ModelVariation())
    for name, base in nominal.items():
        assert np.array_equal(getattr(tw.model, name), base), name
    assert (tw.model.stat.meaninertia, tw.model.stat.meanmass) == stat


def _scaled(v: ModelVariation, c: float, rotor: float, hub: float) -> ModelVariation:
    """``v`` with the gain, frictions, flex and every inertia about the hit axis times ``c``
    (the hub's own inertia, which no factor scales, taken up by the rotor's)."""
    return ModelVariation(
        racket_inertia_scale=v.racket_inertia_scale * c,
        rotor_inertia_scale=(c * (v.rotor_inertia_scale * rotor + hub) - hub) / rotor,
        drive_gain_scale=v.drive_gain_scale * c,
        bearing_friction_scale=v.bearing_friction_scale * c,
        flex_stiffness_scale=v.flex_stiffness_scale * c,
        flex_damping_scale=v.flex_damping_scale * c,
        coulomb_friction_scale=v.coulomb_friction_scale,
        viscous_friction_scale=v.viscous_friction_scale,
    )


def _motion(axis: HitAxis, volts: np.ndarray) -> np.ndarray:
    axis.prepare(0.0, 0.0)
    q = np.empty(volts.size)
    for k, u in enumerate(volts):
        axis.data.ctrl[axis.ctrl_hit] = u
        mujoco.mj_step(axis.model, axis.data)
        q[k] = axis.data.qpos[axis.hit_qpos]
    return q


@pytest.mark.parametrize("c", [0.8, 1.25])
def test_scaling_every_torque_and_inertia_by_one_factor_leaves_the_motion_unchanged(c):
    a, b = HitAxis(), HitAxis()
    m = a.model
    rotor = float(m.dof_armature[a.hit_qvel])
    hub = float(m.body_inertia[m.body("racket_hub").id][2])
    VariationApplier(a.model).apply(VARIED)
    applier = VariationApplier(b.model)
    applier.apply(_scaled(VARIED, c, rotor, hub))
    assert b.model.actuator_gear[b.ctrl_hit, 0] != a.model.actuator_gear[a.ctrl_hit, 0]
    t = np.arange(int(1.5 / a.timestep_s)) * a.timestep_s
    # swings through zero velocity (the Coulomb friction sticks and slips) on either side
    volts = 0.25 * a.drive_limit_v * np.sin(2 * math.pi * 1.3 * t) * np.exp(-t)
    qa = _motion(a, volts)
    qb = _motion(b, volts)
    assert np.ptp(qa) > 0.1  # it moves (rad)
    assert np.max(np.abs(qa - qb)) < 1e-9
    # the same scaling with the constants left at the nominal model's moves the motion: the
    # friction-loss constraint's softness follows dof_invweight0
    for name in ModelVariation.DERIVED_ARRAYS:
        np.copyto(getattr(b.model, name), applier._base[name])
    assert np.max(np.abs(qa - _motion(b, volts))) > 1e-7


def _designed_spec(gear_scale: float, face_deg: float) -> mujoco.MjModel:
    """The serve scene compiled with its drive's gear scaled and its racket face turned."""
    spec = mujoco.MjSpec.from_file(str(default_scene_path()))
    spec.actuator("hit_motor").gear[0] *= gear_scale
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.array([1.0, 0.0, 0.0]), math.radians(face_deg))
    head = spec.body("racket_head")
    head.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT  # the MJCF states it by Euler angles
    head.quat = q
    return spec.compile()


def test_a_robot_design_has_the_constants_its_compiled_mjcf_has():
    """A design's gear and turned face (a study's design parameters) change the constants
    the compiler derives, the racket head's inverse weight among them; applied to a model,
    or by a study's worker over a varied serve before it, they are the compiled ones."""
    from pathlib import Path

    from badminton_twin.study import load_study
    from badminton_twin.study.parameters import nominal_parameters
    from badminton_twin.study.worker import RunContext, WorkerState
    from badminton_twin.twin.design import RobotDesign

    compiled = _designed_spec(1.2, 30.0)
    designed = RobotDesign(drive_authority_scale=1.2, face_angle_deg=30.0).apply(Twin().model)
    spec = load_study(Path(__file__).resolve().parents[1] / "studies" / "hardware_mismatch.toml")
    state = WorkerState(RunContext(spec.controllers, spec.task, spec.tolerances, spec.scene))
    base = nominal_parameters()
    state.runner({**base, "racket_inertia_scale": 1.3, "drive_gain_scale": 0.9})  # a varied serve first
    state.runner({**base, "drive_authority_scale": 1.2, "face_angle_deg": 30.0})
    nominal = Twin().model
    for m in (designed, state.twin.model):
        assert not np.array_equal(m.body_invweight0, nominal.body_invweight0)  # not vacuous
        for name in ModelVariation.DERIVED_ARRAYS:
            np.testing.assert_allclose(
                getattr(m, name), getattr(compiled, name), rtol=1e-12, atol=1e-15, err_msg=name
            )
        assert m.stat.meaninertia == pytest.approx(compiled.stat.meaninertia, rel=1e-14)
