"""The court: assets/court.xml (compiled) against twin/court.py and the BWF Laws, the robot's
place on it, and the serve's verdict (a line counts as in)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from badminton_twin.twin import Twin
from badminton_twin.twin.court import BWF, DEFAULT_PLACEMENT, CourtPlacement, serve_fault


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return Twin().model


def _box_in_court(m: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(min corner, max corner) of a court geom's box in court coordinates (axis-aligned there)."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    g = m.geom(name).id
    rot = d.geom_xmat[g].reshape(3, 3)
    corners = [
        DEFAULT_PLACEMENT.to_court(d.geom_xpos[g] + rot @ (np.array(s) * m.geom_size[g]))
        for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
    ]
    c = np.array(corners)
    return c.min(axis=0), c.max(axis=0)


def test_lines_are_where_the_laws_put_them(model):
    """Outer edges: 13.40 x 6.10 m doubles, 5.18 m singles, short service line 1.98 m from the
    net (its near edge), back boundary 6.70 m, the centre line on x = 0; 40 mm wide."""
    lo, hi = _box_in_court(model, "court_side_doubles_right")
    assert hi[0] == pytest.approx(BWF.doubles_width_m / 2, abs=1e-6)
    assert hi[1] == pytest.approx(BWF.length_m / 2, abs=1e-6)
    lo, hi = _box_in_court(model, "court_side_singles_left")
    assert lo[0] == pytest.approx(-BWF.singles_width_m / 2, abs=1e-6)
    assert hi[0] - lo[0] == pytest.approx(BWF.line_width_m, abs=1e-6)
    lo, hi = _box_in_court(model, "court_short_receiver")
    assert lo[1] == pytest.approx(BWF.short_service_m, abs=1e-6)
    lo, hi = _box_in_court(model, "court_short_server")
    assert hi[1] == pytest.approx(-BWF.short_service_m, abs=1e-6)
    lo, hi = _box_in_court(model, "court_back_receiver")
    assert hi[1] == pytest.approx(BWF.half_length_m, abs=1e-6)
    lo, hi = _box_in_court(model, "court_centre_receiver")
    assert (lo[0] + hi[0]) / 2 == pytest.approx(0.0, abs=1e-6)
    assert lo[1] == pytest.approx(BWF.short_service_m, abs=1e-6)
    assert hi[1] == pytest.approx(BWF.half_length_m, abs=1e-6)
    assert lo[2] >= -1e-6  # on the floor, not under it


def test_net_top_is_1524_at_the_centre_and_155_at_the_posts(model):
    """The net's top edge (the MJCF boxes) matches CourtDimensions.net_height_m along the court."""
    for name, sign in (("net_left", -1), ("net_right", 1)):
        lo, hi = _box_in_court(model, name)
        assert min(abs(lo[0]), abs(hi[0])) == pytest.approx(0.0, abs=5e-3)  # tilted: its foot leans in
        assert max(abs(lo[0]), abs(hi[0])) == pytest.approx(BWF.post_x_m, abs=5e-3)
        assert (lo[1] + hi[1]) / 2 == pytest.approx(0.0, abs=1e-6)
        # the top edge's ends (the box is tilted a hair about y)
        d = mujoco.MjData(model)
        mujoco.mj_kinematics(model, d)
        g = model.geom(name).id
        rot = d.geom_xmat[g].reshape(3, 3)
        for end in (-1, 1):
            top = d.geom_xpos[g] + rot @ (np.array([end, 0, 1]) * model.geom_size[g])
            x, _y, z = DEFAULT_PLACEMENT.to_court(top)
            assert z == pytest.approx(BWF.net_height_m(x), abs=1e-3)
        assert sign * (lo[0] + hi[0]) > 0
    assert BWF.net_height_m(0.0) == 1.524
    assert BWF.net_height_m(BWF.post_x_m) == pytest.approx(1.55)


def test_only_the_floor_and_net_collide_besides_the_strings(model):
    """Court lines and posts are visual (group 2, no contype/conaffinity, in no pair); the
    shuttle's pairs are the strings, the floor and the net."""
    court = [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.startswith("court_")]
    assert len(court) >= 12
    paired = {int(model.pair_geom1[i]) for i in range(model.npair)} | {
        int(model.pair_geom2[i]) for i in range(model.npair)
    }
    for name in court:
        g = model.geom(name).id
        assert model.geom_group[g] == 2
        assert model.geom_contype[g] == 0
        assert model.geom_conaffinity[g] == 0
        assert g not in paired
    others = {
        model.geom(int(model.pair_geom1[i])).name
        for i in range(model.npair)
        if model.geom(int(model.pair_geom2[i])).name.startswith("shuttle")
    }
    assert others == {"string_bed", "floor", "net_left", "net_right"}


def test_the_robot_stands_in_the_right_service_court(model):
    """Every corner of the guide and the carriage is inside the server's right service court
    and off its lines (Law 9.1.3: the server's feet touch no boundary line)."""
    right = BWF.singles_service_court(receiver=False, right=True)
    w = BWF.line_width_m
    for name in ("guide", "carriage_box"):
        lo, hi = _box_in_court(model, name)
        assert right.x_min_m + w / 2 < lo[0]
        assert hi[0] < right.x_max_m - w
        assert right.y_min_m + w < lo[1]
        assert hi[1] < right.y_max_m - w


def test_placement_round_trip_and_the_diagonal():
    p = CourtPlacement(robot_x_m=0.7, robot_y_m=-3.1, robot_yaw_deg=17.0, robot_base_height_m=-0.2)
    q = (0.3, -0.4, 1.1)
    assert np.allclose(p.to_world(p.to_court(q)), q)
    assert p.floor_z_world_m == pytest.approx(0.2)
    # the robot's serve direction +y turns towards -x, across the centre line
    vx, vy, _ = p.vector_to_court((0.0, 1.0, 0.0))
    assert vx < 0 < vy
    assert math.hypot(vx, vy) == pytest.approx(1.0)
    target = BWF.serve_target()
    assert target.x_max_m == 0.0
    assert target.x_min_m == pytest.approx(-2.59)
    assert (target.y_min_m, target.y_max_m) == pytest.approx((1.98, 6.70))


def _fault(landing, clearance=0.2, height=1.10, crossing_x=-0.5):
    return serve_fault(
        BWF,
        intercepted=True,
        contact_height_m=height,
        net_clearance_m=clearance,
        net_crossing_x_m=crossing_x,
        landing_point_m=landing,
    )


@pytest.mark.parametrize(
    "landing",
    [
        (-1.0, 1.98),  # on the short service line's near edge
        (-2.59, 4.0),  # on the singles side line's outer edge
        (0.0, 4.0),  # on the centre line (shared equally)
        (-1.0, 6.70),  # on the back boundary's outer edge
        (-2.59, 6.70),  # the corner
    ],
)
def test_a_landing_on_a_line_is_in(landing):
    assert _fault(landing) is None


@pytest.mark.parametrize(
    ("landing", "why"),
    [
        ((-1.0, 1.97), "short of the short service line"),
        ((-1.0, 6.71), "beyond the back boundary line"),
        ((-2.60, 4.0), "wide of the singles side line"),
        ((0.01, 4.0), "in the wrong service court"),
    ],
)
def test_a_landing_off_the_lines_is_out(landing, why):
    assert _fault(landing) == why


def test_the_faults_at_the_hit_and_the_net():
    assert _fault((-1.0, 3.0), height=1.15) == "above 1.15 m at the hit"
    assert _fault((-1.0, 3.0), clearance=-0.01) == "hit the net"
    assert (
        serve_fault(
            BWF,
            intercepted=True,
            contact_height_m=1.1,
            net_clearance_m=-1.2,
            net_crossing_x_m=0.5,
            landing_point_m=(0.5, 0.4),
            under_net=True,
        )
        == "passed under the net"
    )
    assert _fault((-1.0, 3.0), clearance=None) == "did not reach the net"
    assert _fault((-1.0, 3.0), crossing_x=3.2) == "passed outside the net posts"
    assert serve_fault(
        BWF,
        intercepted=False,
        contact_height_m=None,
        net_clearance_m=None,
        net_crossing_x_m=None,
        landing_point_m=None,
    ) == ("not hit")
