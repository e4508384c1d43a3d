"""The MJCF model: it loads cleanly, everything is named, the locked axes stay put."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import Twin, TwinError, load_model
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
    assert robot.nu == 3 and robot.njnt == 4  # rail, roll, hit, racket_flex; no shuttle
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
    that friction and flex bring the identified model's optimum to the paper's 0.21 s: the
    rigid optimum is a few per cent shorter, never longer."""
    a = twin.nominal_acceleration_rad_s2()
    v_f = 3.0
    v_peak = math.sqrt(a * math.pi / 4 + v_f**2 / 2)
    t_rigid = (2 * v_peak - v_f) / a
    assert 0.97 * 0.21 <= t_rigid < 0.21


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
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0, m.geom(g).name
            assert g not in pair_geoms, m.geom(g).name
    for name in ("string_bed", "shuttle_cork", "shuttle_skirt"):
        assert m.geom_group[m.geom(name).id] == 3


def test_keyframes_carry_ctrl_and_the_scene_has_no_fluid(twin):
    m = twin.model
    assert m.key_ctrl.shape == (m.nkey, m.nu)
    assert m.opt.density == 0.0 and m.opt.viscosity == 0.0


def test_hit_joint_range_is_the_papers(twin):
    lo, hi = twin.hit_range_rad
    assert lo == pytest.approx(-math.pi / 2, abs=1e-6)
    assert hi == pytest.approx(math.pi / 4, abs=1e-6)


def test_drive_saturates_at_0_2_volt(twin):
    twin.reset()
    twin.set_drive_voltage(5.0)
    twin.step()
    torque = twin.data.qfrc_actuator[twin._hit_vadr]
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
