"""The MJCF model: it loads cleanly, everything is named, the locked axes stay put."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import ModelVariation, Twin, TwinError, VariationApplier, load_model
from badminton_twin.twin._assets import assets_dir


def test_model_loads_and_serves_without_mujoco_warnings(twin, baseline_serve):
    assert baseline_serve.score.mujoco_warnings == {}
    assert twin.warnings() == {}


@pytest.mark.parametrize(
    ("kind", "count", "name_of"),
    [
        ("body", "nbody", lambda m, i: m.body(i).name),
        ("joint", "njnt", lambda m, i: m.joint(i).name),
        ("geom", "ngeom", lambda m, i: m.geom(i).name),
        ("site", "nsite", lambda m, i: m.site(i).name),
        ("actuator", "nu", lambda m, i: m.actuator(i).name),
        ("sensor", "nsensor", lambda m, i: m.sensor(i).name),
        ("equality", "neq", lambda m, i: m.equality(i).name),
        ("key", "nkey", lambda m, i: m.key(i).name),
        ("pair", "npair", lambda m, i: m.pair(i).name),
    ],
)
def test_every_element_is_named(kind, count, name_of):
    m = load_model()
    unnamed = [i for i in range(1 if kind == "body" else 0, getattr(m, count)) if not name_of(m, i)]
    assert not unnamed, f"unnamed {kind}s: {unnamed}"


def test_robot_file_stands_alone_and_scene_includes_it():
    robot = mujoco.MjModel.from_xml_path(str(assets_dir() / "badminton_robot.xml"))
    assert robot.nu == 3
    assert robot.njnt == 4
    scene = (assets_dir() / "scene.xml").read_text()
    assert '<include file="badminton_robot.xml"/>' in scene


def test_locked_axes_move_less_than_a_micron_over_a_serve(baseline_serve):
    s = baseline_serve.score
    assert s.rail_max_abs_m < 1e-6
    assert s.roll_max_abs_rad < 1e-6


def test_unlocked_axes_do_move_under_the_same_serve(runner, baseline):
    """The lock is what holds them: without it the reaction of the swing moves the carriage."""
    twin = runner.twin
    twin.reset()
    twin.lock_axes(False)
    rail0 = twin.rail_position()
    for k in range(200):
        twin.set_drive_voltage(baseline.voltage(k, 0.0, 0.0))
        twin.step()
    moved = abs(twin.rail_position() - rail0) + abs(twin.roll_angle())
    twin.reset()
    assert moved > 1e-6


def test_rigid_time_optimal_serve_leaves_room_for_friction_within_the_papers_0_21_s(twin):
    """Bang-bang from (-pi/4, 0) to (0, 3 rad/s) at the nominal acceleration a (rigid, no
    friction): v_peak^2 = a pi/4 + v_f^2 / 2, T = (2 v_peak - v_f) / a. The drive is sized so
    that friction, flex and a racket head at rest at the hit bring the identified model's
    optimum to the paper's 0.21 s: the rigid optimum is a few per cent shorter, never longer."""
    a = twin.nominal_acceleration_rad_s2()
    v_f = 3.0
    v_peak = math.sqrt(a * math.pi / 4 + v_f**2 / 2)
    t_rigid = (2 * v_peak - v_f) / a
    assert 0.95 * 0.21 <= t_rigid < 0.21


def test_hit_axis_inertia_is_the_designs_with_a_real_racket(twin):
    """0.1175 kg m^2 on the hit axis; the racket 80-100 g [BWF Law 4 and practice]."""
    assert twin.hit_inertia_kg_m2() == pytest.approx(0.1175, rel=2e-3)
    m = twin.model
    racket = sum(m.body_mass[m.body(n).id] for n in ("racket_shaft", "racket_head"))
    assert 0.080 <= racket <= 0.100


def test_visual_geoms_do_not_collide_and_collision_geoms_are_in_group_3(twin):
    m = twin.model
    pair_geoms = set(m.pair_geom1) | set(m.pair_geom2)
    for g in range(m.ngeom):
        if m.geom_group[g] == 2:
            assert m.geom_contype[g] == 0, m.geom(g).name
            assert m.geom_conaffinity[g] == 0, m.geom(g).name
            assert g not in pair_geoms, m.geom(g).name
    for name in ("string_bed", "shuttle_cork", "shuttle_skirt"):
        assert m.geom_group[m.geom(name).id] == 3


def test_keyframes_carry_ctrl_and_the_scene_has_no_fluid(twin):
    m = twin.model
    assert m.key_ctrl.shape == (m.nkey, m.nu)
    assert m.opt.density == 0.0
    assert m.opt.viscosity == 0.0


def test_hit_joint_range_is_the_papers(twin):
    lo, hi = twin.hit_range_rad
    assert lo == pytest.approx(-math.pi / 2, abs=1e-6)
    assert hi == pytest.approx(math.pi / 4, abs=1e-6)


def test_drive_saturates_at_0_2_volt(twin):
    twin.reset()
    twin.set_drive_voltage(5.0)
    twin.step()
    torque = twin.data.qfrc_actuator[twin.addresses.hit_qvel]
    assert torque == pytest.approx(0.2 * twin.torque_per_volt_nm_v)
    assert twin.drive_voltage() == pytest.approx(0.2)
    twin.reset()


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(TwinError, match="not found"):
        load_model(tmp_path / "nope.xml")


def test_malformed_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='x'><geom type='sphere'/></body>")
    with pytest.raises(TwinError, match="malformed MJCF") as err:
        load_model(bad)
    assert "\n" not in str(err.value)


def test_model_without_the_required_names_is_refused(tmp_path):
    other = tmp_path / "other.xml"
    other.write_text(
        "<mujoco><worldbody><body name='b'><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(TwinError, match="lacks joint 'rail'"):
        Twin(scene_path=other)


def test_sweet_spot_site_lies_on_the_string_bed(twin):
    m = twin.model
    bed = m.geom("string_bed")
    site = m.site("sweet_spot")
    assert site.bodyid[0] == bed.bodyid[0]
    rel = np.abs(site.pos - bed.pos)
    assert np.all(rel <= bed.size + 1e-9)


# ---------------------------------------------------------------------------- public internals
def test_addresses_index_the_state_the_named_accessors_read():
    tw = Twin()
    a = tw.addresses
    tw.data.qpos[a.hit_qpos] = -0.3
    tw.data.qvel[a.hit_qvel] = 1.5
    tw.data.qpos[a.flex_qpos] = 0.01
    tw.data.qvel[a.flex_qvel] = -0.2
    assert (tw.hit_angle(), tw.hit_velocity()) == (-0.3, 1.5)
    assert (tw.flex_angle(), tw.flex_velocity()) == (0.01, -0.2)
    tw.set_drive_voltage(0.1)
    assert tw.data.ctrl[a.ctrl_hit] == 0.1
    with pytest.raises(AttributeError):
        a.hit_qpos = 0  # read only


def test_set_hit_state_equals_writing_the_joint_state_then_forward():
    a, b = Twin(), Twin()
    a.reset(-0.5)
    a.set_hit_state(-0.5, 2.0, 0.002, -0.1)
    b.reset(-0.5)
    ad = b.addresses
    b.data.qvel[ad.hit_qvel] = 2.0
    b.data.qpos[ad.flex_qpos] = 0.002
    b.data.qvel[ad.flex_qvel] = -0.1
    mujoco.mj_forward(b.model, b.data)
    assert np.array_equal(a.sweet_spot_velocity(), b.sweet_spot_velocity())
    for tw in (a, b):
        tw.set_drive_voltage(0.2)
        tw.step(50)
    assert np.array_equal(a.data.qpos, b.data.qpos)
    assert np.array_equal(a.data.qvel, b.data.qvel)


def test_set_hit_state_refuses_angles_outside_the_joint_and_non_finite_values(twin):
    hi = twin.hit_range_rad[1]
    with pytest.raises(TwinError, match="outside the joint range"):
        twin.set_hit_state(hi + 0.1, 0.0)
    with pytest.raises(TwinError, match="finite"):
        twin.set_hit_state(0.0, math.nan)
    twin.reset()


# ---------------------------------------------------------------------------- variations
def _arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(m):
        if name.startswith("_"):
            continue
        v = getattr(m, name, None)
        if isinstance(v, np.ndarray):
            out[name] = v.copy()
    return out


def test_varied_arrays_are_exactly_those_a_variation_changes():
    base = load_model()
    keys = ModelVariation.KEYS
    varied = ModelVariation(**dict.fromkeys(keys, 2.0)).apply(load_model())
    a, b = _arrays(base), _arrays(varied)
    changed = {name for name in a if not np.array_equal(a[name], b[name])}
    # and the constants MuJoCo derives from them (tests/test_variation_constants.py), no other
    assert set(ModelVariation.VARIED_ARRAYS) <= changed
    assert changed - set(ModelVariation.VARIED_ARRAYS) <= set(ModelVariation.DERIVED_ARRAYS)


def test_variation_keys_are_its_fields_and_round_trip_through_a_mapping():
    v = ModelVariation(1.1, 0.9, 1.2, 0.8, 1.3, 0.7, 1.4, 0.6)
    assert dict(zip(ModelVariation.KEYS, v.as_tuple(), strict=True)) == {
        "racket_inertia_scale": 1.1,
        "rotor_inertia_scale": 0.9,
        "drive_gain_scale": 1.2,
        "bearing_friction_scale": 0.8,
        "flex_stiffness_scale": 1.3,
        "flex_damping_scale": 0.7,
        "coulomb_friction_scale": 1.4,
        "viscous_friction_scale": 0.6,
    }
    values = dict(zip(ModelVariation.KEYS, v.as_tuple(), strict=True))
    assert ModelVariation.from_mapping({**values, "other": "x"}) == v


def test_applier_gives_the_model_a_fresh_copy_with_the_variation_would_have():
    tw = Twin()
    applier = VariationApplier(tw.model)
    nominal = tw.physics_fingerprint()
    first = ModelVariation(racket_inertia_scale=1.3, drive_gain_scale=0.7)
    second = ModelVariation(rotor_inertia_scale=1.2, bearing_friction_scale=2.0, flex_damping_scale=0.5)
    applier.apply(first)
    applier.apply(second)
    assert applier.current == second
    fresh = Twin(variation=second)
    assert tw.physics_fingerprint() == fresh.physics_fingerprint() != nominal
    for name in ModelVariation.VARIED_ARRAYS:
        assert np.array_equal(getattr(tw.model, name), getattr(fresh.model, name)), name
    applier.apply(ModelVariation())
    assert tw.physics_fingerprint() == nominal


def test_applier_serves_like_a_twin_built_with_the_variation(runner, baseline):
    from badminton_twin.twin import ServeRunner

    v = ModelVariation(racket_inertia_scale=1.2, drive_gain_scale=0.9)
    tw = Twin()
    VariationApplier(tw.model).apply(v)
    a = ServeRunner(tw).run(baseline)
    b = ServeRunner(Twin(variation=v)).run(baseline)
    assert a.score == b.score


def test_the_fingerprint_follows_every_hashed_array_and_a_copied_twin_its_own_model():
    """The fingerprint reads the model's arrays at every call (views looked up once): a change
    of any hashed value changes it, undoing it restores it; a deep copy of the twin follows its
    own model, not the original's."""
    import copy

    tw = Twin()
    nominal = tw.physics_fingerprint()
    for name in (
        "body_mass",
        "body_inertia",
        "dof_damping",
        "jnt_range",
        "actuator_gear",
        "actuator_ctrlrange",
    ):
        arr = getattr(tw.model, name)
        kept = float(arr.flat[-1])
        arr.flat[-1] = kept + 0.25
        assert tw.physics_fingerprint() != nominal, name
        arr.flat[-1] = kept
        assert tw.physics_fingerprint() == nominal, name
    tw.model.opt.timestep *= 2
    assert tw.physics_fingerprint() != nominal
    tw.model.opt.timestep /= 2
    twin_copy = copy.deepcopy(tw)
    twin_copy.model.body_mass[1] *= 1.5
    assert twin_copy.physics_fingerprint() != nominal == tw.physics_fingerprint()
    assert twin_copy.physics_fingerprint() == Twin(copy.deepcopy(twin_copy.model)).physics_fingerprint()
