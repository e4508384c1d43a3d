"""The badminton court of the BWF Laws, where the robot stands on it, and a singles serve's verdict.

Court frame: origin on the floor below the centre of the net, x across the court, y along
it towards the receiver, z up. All dimensions are the BWF Laws' (Law 1, the court and its
equipment; Law 9.1, the service), measured to the outer edges of the 40 mm lines, and every
line is part of the area it bounds, so a shuttle landing on a line is in.

The robot's MJCF world frame (its base at the origin, the racket sweeping +y at the hit) is
placed on the court by :class:`CourtPlacement`; ``assets/court.xml`` draws the court at
:data:`DEFAULT_PLACEMENT` (``tests/test_court.py`` holds the compiled MJCF to this module).
Nothing here reads XML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from badminton_twin.twin.errors import require_finite

__all__ = [
    "BWF",
    "DEFAULT_PLACEMENT",
    "SCENARIOS",
    "CourtDimensions",
    "CourtPlacement",
    "ServeScenario",
    "ServiceCourt",
    "line_segments",
    "serve_fault",
]


@dataclass(frozen=True)
class ServiceCourt:
    """A rectangle of the court (court frame, m), edges included."""

    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float

    def contains(self, x_m: float, y_m: float) -> bool:
        """Inside or on a boundary line (a line is part of the area it bounds)."""
        return self.x_min_m <= x_m <= self.x_max_m and self.y_min_m <= y_m <= self.y_max_m


@dataclass(frozen=True)
class CourtDimensions:
    """The court of BWF Law 1 (m), to the outer edges of the lines."""

    length_m: float = 13.40  #: back boundary to back boundary
    doubles_width_m: float = 6.10  #: outer edges of the doubles side lines (the net posts stand on them)
    singles_width_m: float = 5.18  #: outer edges of the singles side lines
    short_service_m: float = 1.98  #: net to the near edge of the short service line
    doubles_long_service_m: float = 0.76  #: back boundary to the far edge of the doubles long service line
    line_width_m: float = 0.04
    net_centre_height_m: float = 1.524  #: top of the net at the centre of the court
    net_post_height_m: float = 1.55  #: top of the net at the posts (on the doubles side lines)
    net_depth_m: float = 0.76  #: top tape to the bottom of the mesh
    service_height_m: float = 1.15  #: Law 9.1.6: the whole shuttle below this at the hit

    @property
    def half_length_m(self) -> float:
        """Net to the back boundary: also the singles long service line (6.70 m)."""
        return self.length_m / 2

    @property
    def post_x_m(self) -> float:
        return self.doubles_width_m / 2

    def net_height_m(self, x_m: float) -> float:
        """Height of the net's top at x: straight from the centre to each post (the cord's sag
        as two straight halves; 1.524 m at x = 0, 1.55 m at the posts)."""
        frac = min(abs(x_m) / self.post_x_m, 1.0)
        return self.net_centre_height_m + (self.net_post_height_m - self.net_centre_height_m) * frac

    def singles_service_court(self, receiver: bool, right: bool) -> ServiceCourt:
        """A singles service court: the server's (y < 0) or the receiver's (y > 0), its right
        or left as the player standing in it faces the net. The centre line is shared
        equally, so each court reaches to x = 0; the back boundary is the singles long
        service line."""
        half_w = self.singles_width_m / 2
        # facing +y (the server) the right is +x; facing -y (the receiver) it is -x
        positive_x = right != receiver
        x_min, x_max = (0.0, half_w) if positive_x else (-half_w, 0.0)
        near, far = self.short_service_m, self.half_length_m
        y_min, y_max = (near, far) if receiver else (-far, -near)
        return ServiceCourt(x_min, x_max, y_min, y_max)

    def serve_target(self) -> ServiceCourt:
        """Where a singles serve from the server's right service court must land: the
        receiver's right service court, diagonally opposite (Law 9.1.1)."""
        return self.singles_service_court(receiver=True, right=True)


#: The court of the BWF Laws.
BWF = CourtDimensions()


@dataclass(frozen=True)
class CourtPlacement:
    """Where the robot stands: its MJCF world frame in court coordinates.

    A point p of the MJCF world is at ``R(yaw) p + (robot_x_m, robot_y_m, robot_base_height_m)``
    on the court, R the turn about the vertical by ``robot_yaw_deg`` (positive: the robot's
    serve direction +y turns towards -x, across the centre line, i.e. diagonally).
    ``robot_base_height_m`` lifts the robot above the floor (negative: a shorter column; the
    locked rail and roll axes carry it, so it changes nothing of the serve's dynamics).
    """

    robot_x_m: float = 1.25  #: the robot's base across the court (the right service court is x > 0)
    robot_y_m: float = -2.60  #: along it (the server's half is y < 0)
    robot_yaw_deg: float = 25.0  #: the serve direction, turned from +y towards -x
    robot_base_height_m: float = 0.0  #: the base above the court surface

    def __post_init__(self) -> None:
        for name in ("robot_x_m", "robot_y_m", "robot_yaw_deg", "robot_base_height_m"):
            require_finite(name, getattr(self, name))

    def _cos_sin(self) -> tuple[float, float]:
        a = math.radians(self.robot_yaw_deg)
        return math.cos(a), math.sin(a)

    def to_court(self, p_world: tuple[float, float, float]) -> tuple[float, float, float]:
        """A point of the MJCF world in court coordinates."""
        c, s = self._cos_sin()
        x, y, z = (float(v) for v in p_world)
        return (c * x - s * y + self.robot_x_m, s * x + c * y + self.robot_y_m, z + self.robot_base_height_m)

    def to_world(self, p_court: tuple[float, float, float]) -> tuple[float, float, float]:
        """A point of the court in the MJCF world (the inverse of :meth:`to_court`)."""
        c, s = self._cos_sin()
        x = float(p_court[0]) - self.robot_x_m
        y = float(p_court[1]) - self.robot_y_m
        return (c * x + s * y, -s * x + c * y, float(p_court[2]) - self.robot_base_height_m)

    def vector_to_court(self, v_world: tuple[float, float, float]) -> tuple[float, float, float]:
        """A direction or velocity of the MJCF world in court coordinates."""
        c, s = self._cos_sin()
        x, y, z = (float(v) for v in v_world)
        return (c * x - s * y, s * x + c * y, z)

    @property
    def floor_z_world_m(self) -> float:
        """Height of the court surface in the MJCF world."""
        return -self.robot_base_height_m


#: The robot in the right service court, 0.6 m behind the short service line, turned so the
#: shuttle it launches along +y flies diagonally (assets/court.xml draws the court here).
DEFAULT_PLACEMENT = CourtPlacement()


def serve_fault(
    court: CourtDimensions,
    *,
    intercepted: bool,
    contact_height_m: float | None,
    net_clearance_m: float | None,
    net_crossing_x_m: float | None,
    landing_point_m: tuple[float, float] | None,
    under_net: bool = False,
) -> str | None:
    """Why a singles serve from the right service court is a fault, or None when it is legal.

    Checked in the order the shuttle meets them: hit at all, whole shuttle below
    ``service_height_m`` at the hit (``contact_height_m``: its top above the floor), over
    the net between the posts (``net_clearance_m`` > 0: its lowest point above the net's
    top as it crosses; below it, ``under_net`` tells passing under the 760 mm mesh from
    hitting it), landing in the diagonally opposite singles service court, lines in.
    """
    if not intercepted:
        return "not hit"
    if contact_height_m is None or contact_height_m >= court.service_height_m:
        return f"above {court.service_height_m:g} m at the hit"
    if net_clearance_m is None or net_crossing_x_m is None:
        return "did not reach the net"
    if abs(net_crossing_x_m) > court.post_x_m:
        return "passed outside the net posts"
    if net_clearance_m <= 0.0:
        return "passed under the net" if under_net else "hit the net"
    if landing_point_m is None:
        return "did not land"
    x, y = landing_point_m
    target = court.serve_target()
    if target.contains(x, y):
        return None
    if y < target.y_min_m:
        return "short of the short service line"
    if y > target.y_max_m:
        return "beyond the back boundary line"
    return "wide of the singles side line" if x < target.x_min_m else "in the wrong service court"


def line_segments(court: CourtDimensions = BWF) -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    """Every painted line as (name, start, end) of its centre line (court frame, m); each is
    ``line_width_m`` wide. For drawings (the Rerun recording); assets/court.xml has the same."""
    w2 = court.line_width_m / 2
    hl, hw, sw = court.half_length_m, court.doubles_width_m / 2, court.singles_width_m / 2
    out: list[tuple[str, tuple[float, float], tuple[float, float]]] = []
    for side, sx in (("left", -1.0), ("right", 1.0)):
        out.append((f"side_doubles_{side}", (sx * (hw - w2), -hl), (sx * (hw - w2), hl)))
        out.append((f"side_singles_{side}", (sx * (sw - w2), -hl), (sx * (sw - w2), hl)))
    for half, sy in (("server", -1.0), ("receiver", 1.0)):
        out.append((f"back_{half}", (-hw, sy * (hl - w2)), (hw, sy * (hl - w2))))
        y_long = sy * (hl - court.doubles_long_service_m + w2)
        out.append((f"long_doubles_{half}", (-hw, y_long), (hw, y_long)))
        y_short = sy * (court.short_service_m + w2)
        out.append((f"short_{half}", (-hw, y_short), (hw, y_short)))
        out.append((f"centre_{half}", (0.0, sy * court.short_service_m), (0.0, sy * hl)))
    return out


@dataclass(frozen=True)
class ServeScenario:
    """A named serve setting: the task's target, the drop and where the robot stands."""

    name: str
    doc: str
    hit_velocity_rad_s: float
    hit_angle_rad: float
    drop_height_m: float | None  #: None: the scene's drop mechanism (1.0 m)
    placement: CourtPlacement


#: The serve scenarios of ``badminton serve --scenario``: the paper's (the default) and the
#: platform's best attempt at a legal singles serve, the best of ``studies/serve_legality.toml``.
SCENARIOS: dict[str, ServeScenario] = {
    s.name: s
    for s in (
        ServeScenario(
            "paper",
            "the paper's target, 3 rad/s at q = 0, the scene's 1 m drop and placement",
            3.0,
            0.0,
            None,
            DEFAULT_PLACEMENT,
        ),
        ServeScenario(
            "serve",
            "the best attempt at a legal singles serve (studies/serve_legality.toml): 9 rad/s, "
            "a 1.5 m drop, the robot 10 cm lower so the whole shuttle is below 1.15 m at the hit; "
            "still a fault: it passes under the net, 0.93 m below its top",
            9.0,
            0.0,
            1.5,
            CourtPlacement(robot_base_height_m=-0.10),
        ),
    )
}
