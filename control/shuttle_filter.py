"""The falling shuttle's state from a stereo camera's frames, and where it will cross the sweep.

An extended Kalman filter on the shuttle's flight model: the cork's position p, velocity v
and its drag parameter beta (1/m) under gravity and quadratic drag,

    p' = v,     v' = g - beta |v| v,     beta' = w_beta,

with white acceleration noise (``accel_noise``, ``horizontal_accel_noise``: what the
point-mass model leaves out), a side force across (``side_accel_noise``) and a slow random
walk of beta. The twin's shuttle is a rigid body with its drag at the centre of pressure:
released tilted it turns cork-down while it falls, and meanwhile its drag is larger and the
cross-flow force pushes it sideways. Measured on the twin (a 30 deg tilt, a 1 m drop, the
aerodynamics of twin/aero.py) that is a fall 2 ms slower than the axis-aligned one, and a
sideways velocity that is nil for 100 ms (below 0.1 mm/s) and grows to about 1 cm/s while
the shuttle turns, 200-400 ms into the fall. The filter keeps no attitude state: it takes
the attitude's effect on the fall as a larger drag (beta estimated), and the side force as
white noise whose intensity follows the aerodynamic force it stands for, the dynamic
pressure: ``side_accel_noise`` at the terminal velocity, times (|v| / v_t)^2 (0.2 m/s^2
per sqrt(s) there gives the 1 cm/s over the turn at its speed). A dropped shuttle starts
from rest, so its horizontal velocity's prior is narrow (2 mm/s): the stereo camera's depth
error (4 mm per frame, along the rail's axis) is then not extrapolated over the fall as a
velocity (issue 24: 150 ms ahead the point's error along the racket fell from 2.1 mm to
0.8 mm std on the twin's falls).

The filter knows neither the release time nor the release point: it starts at the first
frame it gets (position = the frame's, velocity 0 with ``initial_velocity_std_m_s``
vertically and ``initial_horizontal_velocity_std_m_s`` across, beta
the nominal one of the shuttle's terminal velocity, ``initial_drag_rel_std``).

:meth:`ShuttleFilter.crossing` predicts when and where the cork reaches the racket's sweep,
the horizontal plane ``z = plane_z_m`` in which the cork centre meets the sweet spot at the
hit (``Twin.cork_hit_position``), in closed form: with the fall's speed w = -v_z, the
terminal velocity v_t = sqrt(g / beta), phi = atanh(w0 / v_t) and u = g t / v_t + phi,

    w(t) = v_t tanh u,    fallen s(t) = (v_t^2 / g) ln(cosh u / cosh phi),
    v_h(t) = v_h0 cosh phi / cosh u,    p_h(t) = p_h0 + v_h0 cosh phi (v_t / g)(gd u - gd phi),

gd the Gudermannian (exact for a vertical fall; the horizontal drag taken with |v| ~ w,
right to 1e-4 relative while the horizontal speed is below a few cm/s). The crossing's
covariance (time, x, y) is the filter's covariance mapped through that prediction's
Jacobian (in closed form too). Tests: ``tests/test_vision.py`` (against the twin's falls).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from badminton_twin.control.errors import ControlError, require_positive

__all__ = ["Crossing", "ShuttleFilter", "ShuttleFilterConfig", "fall_crossing"]

GRAVITY_M_S2 = 9.81
#: state: p (3), v (3), beta
N_STATE = 7


@dataclass(frozen=True)
class ShuttleFilterConfig:
    """The filter's model and noise levels (defaults chosen on the twin's falls, module doc)."""

    terminal_velocity_m_s: float = 6.85  #: sets the nominal beta = g / v_t^2 (twin.aero: 6.85 m/s)
    accel_noise_m_s2: float = 0.05  #: std of the unmodelled vertical acceleration, m/s^2 per sqrt(s)
    horizontal_accel_noise_m_s2: float = 0.001  #: the same across, at any speed (a floor)
    #: the attitude's side force across, per unit mass, m/s^2 per sqrt(s) at the terminal
    #: velocity; scaled by the dynamic pressure (|v| / v_t)^2 (module doc)
    side_accel_noise_m_s2: float = 0.2
    drag_walk_rel: float = 0.1  #: random walk of beta, relative to nominal, per sqrt(s)
    initial_velocity_std_m_s: float = 1.0  #: the first frame's vertical velocity uncertainty
    #: the same across: a dropped shuttle falls from rest, and the side force is nil at low
    #: speed (the twin's fall: below 0.1 mm/s in its first 100 ms)
    initial_horizontal_velocity_std_m_s: float = 0.002
    initial_drag_rel_std: float = 0.3  #: beta's initial uncertainty, relative to nominal

    def __post_init__(self) -> None:
        for name in (
            "terminal_velocity_m_s",
            "accel_noise_m_s2",
            "horizontal_accel_noise_m_s2",
            "drag_walk_rel",
            "initial_velocity_std_m_s",
            "initial_horizontal_velocity_std_m_s",
            "initial_drag_rel_std",
        ):
            require_positive(name, getattr(self, name))
        v = self.side_accel_noise_m_s2
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
            raise ControlError(f"side_accel_noise_m_s2 must be a finite number >= 0, got {v!r}")

    @property
    def drag_nominal(self) -> float:
        return GRAVITY_M_S2 / self.terminal_velocity_m_s**2


@dataclass(frozen=True)
class Crossing:
    """When and where the cork is predicted to reach the sweep's plane."""

    time_s: float
    point_m: np.ndarray  #: (3,) world (z = the plane's)
    covariance: np.ndarray  #: (3, 3) of (time s, x m, y m)

    @property
    def time_std_s(self) -> float:
        return math.sqrt(max(0.0, float(self.covariance[0, 0])))


def _accel(vx: float, vy: float, vz: float, beta: float) -> tuple[float, float, float]:
    k = beta * math.sqrt(vx * vx + vy * vy + vz * vz)
    return -k * vx, -k * vy, -GRAVITY_M_S2 - k * vz


def _rk4(x: list[float], h: float) -> list[float]:
    """One classical Runge-Kutta step of the flight model (beta constant over the step)."""
    px, py, pz, vx, vy, vz, beta = x
    h2 = 0.5 * h
    a1 = _accel(vx, vy, vz, beta)
    v2 = (vx + h2 * a1[0], vy + h2 * a1[1], vz + h2 * a1[2])
    a2 = _accel(*v2, beta)
    v3 = (vx + h2 * a2[0], vy + h2 * a2[1], vz + h2 * a2[2])
    a3 = _accel(*v3, beta)
    v4 = (vx + h * a3[0], vy + h * a3[1], vz + h * a3[2])
    a4 = _accel(*v4, beta)
    w = h / 6.0
    v1 = (vx, vy, vz)
    p = [c + w * (v1[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]) for i, c in enumerate((px, py, pz))]
    v = [c + w * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]) for i, c in enumerate(v1)]
    return [*p, *v, beta]


def _time_and_reach(pz: float, vz: float, beta: float, plane_z_m: float) -> tuple[float, float]:
    """(t, f): the time to fall to the plane and the horizontal reach per unit horizontal
    speed (p_h(t) = p_h0 + v_h0 f), the closed form of the module doc."""
    s = pz - plane_z_m
    if s <= 0.0:
        return 0.0, 0.0
    beta = max(beta, 1e-6)
    vt = math.sqrt(GRAVITY_M_S2 / beta)
    phi = math.atanh(min(max(-vz / vt, 0.0), 0.999999))
    cphi = math.cosh(phi)
    uc = math.acosh(cphi * math.exp(s * beta))
    tau = vt / GRAVITY_M_S2
    gd = math.atan(math.sinh(uc)) - math.atan(math.sinh(phi))
    return (uc - phi) * tau, cphi * tau * gd


def time_and_reach_jacobian(
    pz: float, vz: float, beta: float, plane_z_m: float
) -> tuple[float, float, tuple[float, float, float], tuple[float, float, float]]:
    """:func:`_time_and_reach` and the derivatives of t and f by (p_z, v_z, beta), from the
    same closed form (y = cosh phi e^(s beta), u_c = acosh y: du_c/ds = beta coth u_c,
    du_c/dphi = r coth u_c with r = tanh phi = w0 / v_t, dphi/dw0 = cosh^2 phi / v_t; v_t
    and tau scale as beta^-1/2). Where r is clamped its derivatives are nil."""
    s = pz - plane_z_m
    if s <= 0.0:
        return 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    beta = max(beta, 1e-6)
    vt = math.sqrt(GRAVITY_M_S2 / beta)
    r_raw = -vz / vt
    r = min(max(r_raw, 0.0), 0.999999)
    free = r == r_raw
    phi = math.atanh(r)
    c = math.cosh(phi)
    uc = math.acosh(c * math.exp(s * beta))
    tau = vt / GRAVITY_M_S2
    su, cu = math.sinh(uc), math.cosh(uc)
    coth = cu / su
    gd = math.atan(su) - math.atan(math.sinh(phi))
    t, f = (uc - phi) * tau, c * tau * gd
    dphi_w = c * c / vt if free else 0.0  # dphi / dw0, w0 = -v_z
    dphi_b = c * c * r / (2.0 * beta) if free else 0.0
    duc_b = coth * (r * dphi_b + s)
    dt = (
        tau * beta * coth,
        -tau * (r * coth - 1.0) * dphi_w,
        tau * (duc_b - dphi_b) - t / (2.0 * beta),
    )
    df = (
        c * tau * beta / su,
        -tau * (c * r * gd + c * r / su - 1.0) * dphi_w,
        c * r * dphi_b * tau * gd - f / (2.0 * beta) + c * tau * (duc_b / cu - dphi_b / c),
    )
    return t, f, dt, df


def fall_crossing(x: np.ndarray | list[float], plane_z_m: float) -> tuple[float, float, float]:
    """(time to go, x, y) when the state ``x`` (p, v, beta) reaches ``z = plane_z_m`` falling
    (module doc: the closed form). Already below: time 0 and the state's (x, y)."""
    px, py, pz, vx, vy, vz, beta = (float(a) for a in x)
    t, f = _time_and_reach(pz, vz, beta, plane_z_m)
    return t, px + vx * f, py + vy * f


def _inverse3(m: np.ndarray) -> np.ndarray:
    """The inverse of a 3 x 3 matrix by cofactors (np.linalg.inv costs ten times more here)."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    co = [e * i - f * h, c * h - b * i, b * f - c * e]
    det = a * co[0] + d * co[1] + g * co[2]
    if det == 0.0 or not math.isfinite(det):
        raise ControlError("the shuttle filter's innovation covariance is singular")
    r = 1.0 / det
    return np.array(
        [
            [co[0] * r, co[1] * r, co[2] * r],
            [(f * g - d * i) * r, (a * i - c * g) * r, (c * d - a * f) * r],
            [(d * h - e * g) * r, (b * g - a * h) * r, (a * e - b * d) * r],
        ]
    )


class ShuttleFilter:
    """The EKF of the module doc; :meth:`update` with each frame (in exposure order).

    Written for a control period's budget (issue 24: estimator and re-targeting <= 0.2 ms):
    the state is kept in floats, the transition matrix is assembled from its closed form
    (D = -beta |v| I - (beta / |v|) v v^T, so D^2 and D b are multiples of I, v v^T and v:
    24 numbers, no matrix products), the process noise from per-interval caches, and the
    covariance is the one numpy array (two products per prediction, two per frame)."""

    def __init__(self, config: ShuttleFilterConfig | None = None) -> None:
        self.config = config if config is not None else ShuttleFilterConfig()
        c = self.config
        self._vt2 = c.terminal_velocity_m_s**2
        self._qa = (c.horizontal_accel_noise_m_s2**2, c.accel_noise_m_s2**2)
        self._qs = c.side_accel_noise_m_s2**2
        self._qb = (c.drag_walk_rel * c.drag_nominal) ** 2
        self._q_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._eye = np.eye(N_STATE)
        self.reset()

    def reset(self) -> None:
        """Nothing seen yet."""
        self.x: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self._xs: list[float] = []
        self.time_s = math.nan
        self.frames = 0
        #: the latest distinct times between two frames' exposures (frames come on the
        #: physics grid: 150 Hz on 1 ms steps gives 6 and 7 ms)
        self._intervals: list[float] = []
        #: the estimate propagated ahead by each of those, from the current estimate
        self._ahead: list[tuple[float, list[float], np.ndarray, np.ndarray]] = []

    @property
    def started(self) -> bool:
        return self.x is not None

    def _start(self, time_s: float, pos: np.ndarray, cov: np.ndarray) -> None:
        c = self.config
        b0 = c.drag_nominal
        self._xs = [*pos.tolist(), 0.0, 0.0, 0.0, b0]
        self.x = np.array(self._xs)
        p = np.zeros((N_STATE, N_STATE))
        p[:3, :3] = cov
        p[3:6, 3:6] = np.diag(
            [c.initial_horizontal_velocity_std_m_s**2] * 2 + [c.initial_velocity_std_m_s**2]
        )
        p[6, 6] = (c.initial_drag_rel_std * b0) ** 2
        self.p = p
        self.time_s = time_s

    def prepare(self) -> bool:
        """Propagate the estimate ahead to one more of the times the next frame may have
        (the last one's plus an interval seen between frames), kept aside: a frame with that
        time stamp then costs :meth:`update` only its correction. Called in control periods
        without a frame, one propagation a call; the estimates are the same as without it
        (a frame at another time, after a dropped one, is propagated as usual). Returns
        whether there was anything left to do."""
        if self.x is None or len(self._ahead) >= len(self._intervals):
            return False
        h = self._intervals[len(self._ahead)]
        self._ahead.append((self.time_s + h, *self._propagate(h)))
        return True

    def predict(self, time_s: float) -> None:
        """Propagate the estimate to ``time_s`` (no later frame may have been used)."""
        if self.x is None or self.p is None:
            raise ControlError("the shuttle filter has no estimate yet")
        h = time_s - self.time_s
        if h < -1e-12:
            raise ControlError(f"frame at {time_s:.6f} s older than the estimate ({self.time_s:.6f} s)")
        if h <= 0.0:
            return
        ahead, self._ahead = self._ahead, []
        for t, xs, x, p in ahead:
            if abs(t - time_s) <= 1e-12:
                self._xs, self.x, self.p = xs, x, p
                break
        else:
            self._xs, self.x, self.p = self._propagate(h)
        seen = self._intervals  # the three newest distinct ones
        for i, g in enumerate(seen):
            if abs(h - g) <= 1e-9:
                del seen[i]
                break
        seen.insert(0, h)
        del seen[3:]
        self.time_s = time_s

    def _propagate(self, h: float) -> tuple[list[float], np.ndarray, np.ndarray]:
        """The state (floats and array) and covariance ``h`` after the estimate's time."""
        assert self.p is not None
        xs = self._xs
        f = self._transition(xs, h)
        q_fixed, q_side = self._process_noise(h)
        vx, vy, vz = xs[3], xs[4], xs[5]
        side = (vx * vx + vy * vy + vz * vz) / self._vt2  # dynamic pressure / its terminal value
        p = f @ self.p @ f.T
        p += q_fixed
        if self._qs > 0.0:
            p += (side * side) * q_side
        xn = _rk4(xs, h)
        return xn, np.array(xn), p

    def update(self, time_s: float, pos: np.ndarray, cov: np.ndarray) -> None:
        """One frame: its exposure time, triangulated point and covariance."""
        self.frames += 1
        pos = np.asarray(pos, dtype=float)
        cov = np.asarray(cov, dtype=float)
        if self.x is None:
            self._start(time_s, pos, cov)
            return
        self.predict(time_s)
        assert self.p is not None
        p = self.p  # the prediction's own array (never handed out): updated in place
        ph = p[:, :3]  # P H^T
        gain = ph @ _inverse3(ph[:3] + cov)
        x = self.x + gain @ (pos - self.x[:3])
        p -= gain @ ph.T
        p += p.T  # symmetric again (numpy buffers the overlapping transpose)
        p *= 0.5
        if x[6] < 1e-6:
            x[6] = 1e-6
        self.x, self._xs = x, x.tolist()

    def crossing(self, plane_z_m: float) -> Crossing | None:
        """The predicted crossing of ``z = plane_z_m`` (None: no estimate yet)."""
        if self.x is None or self.p is None:
            return None
        px, py, pz, vx, vy, vz, beta = self._xs
        # t and f depend on (z, v_z, beta) only: their derivatives in closed form
        t0, f0, (tz, tv, tb), (gz, gv, gb) = time_and_reach_jacobian(pz, vz, beta, plane_z_m)
        jac = np.array(
            [
                [0.0, 0.0, tz, 0.0, 0.0, tv, tb],
                [1.0, 0.0, vx * gz, f0, 0.0, vx * gv, vx * gb],
                [0.0, 1.0, vy * gz, 0.0, f0, vy * gv, vy * gb],
            ]
        )
        cov = jac @ self.p @ jac.T
        return Crossing(self.time_s + t0, np.array([px + vx * f0, py + vy * f0, plane_z_m]), cov)

    # ------------------------------------------------------------------ model
    def _transition(self, xs: list[float], h: float) -> np.ndarray:
        """I + A h + A^2 h^2 / 2, A = [[0, I, 0], [0, D, b], [0, 0, 0]] the Jacobian of the
        flight model at ``xs`` (D = dv'/dv, b = dv'/dbeta). With s = |v|,
        D = -beta s I - (beta / s) v v^T, b = -s v, so D^2 = (beta s)^2 I + 3 beta^2 v v^T and
        D b = 2 beta s^2 v: every block is a I + c v v^T or e v."""
        vx, vy, vz, beta = xs[3], xs[4], xs[5], xs[6]
        sp = math.sqrt(vx * vx + vy * vy + vz * vz)
        k = -beta / sp if sp > 1e-9 else 0.0
        bs = beta * sp
        hh = 0.5 * h * h
        a1, c1, e1 = h - hh * bs, hh * k, -hh * sp  # position rows: h I + hh D, hh b
        a2 = 1.0 - h * bs + hh * bs * bs  # velocity rows: I + h D + hh D^2, h b + hh D b
        c2 = h * k + 3.0 * hh * beta * beta
        e2 = -h * sp + 2.0 * hh * beta * sp * sp
        cx, cy, cz = c1 * vx, c1 * vy, c1 * vz
        dx, dy, dz = c2 * vx, c2 * vy, c2 * vz
        return np.array(
            [
                [1.0, 0.0, 0.0, a1 + cx * vx, cx * vy, cx * vz, e1 * vx],
                [0.0, 1.0, 0.0, cy * vx, a1 + cy * vy, cy * vz, e1 * vy],
                [0.0, 0.0, 1.0, cz * vx, cz * vy, a1 + cz * vz, e1 * vz],
                [0.0, 0.0, 0.0, a2 + dx * vx, dx * vy, dx * vz, e2 * vx],
                [0.0, 0.0, 0.0, dy * vx, a2 + dy * vy, dy * vz, e2 * vy],
                [0.0, 0.0, 0.0, dz * vx, dz * vy, a2 + dz * vz, e2 * vz],
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            ]
        )

    def _process_noise(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Over ``h``: the white-acceleration and drag-walk noise, and the side force's part at
        terminal dynamic pressure (scaled by the caller). Kept per interval: the frames'
        intervals are a few multiples of the physics step."""
        key = round(h * 1e7)
        hit = self._q_cache.get(key)
        if hit is not None:
            return hit
        h3, h2 = h**3 / 3.0, h**2 / 2.0
        fixed = np.zeros((N_STATE, N_STATE))
        side = np.zeros((N_STATE, N_STATE))
        for i, qa in enumerate((self._qa[0], self._qa[0], self._qa[1])):
            fixed[i, i], fixed[i, i + 3], fixed[i + 3, i], fixed[i + 3, i + 3] = (
                qa * h3,
                qa * h2,
                qa * h2,
                qa * h,
            )
        for i in (0, 1):
            q = self._qs
            side[i, i], side[i, i + 3], side[i + 3, i], side[i + 3, i + 3] = q * h3, q * h2, q * h2, q * h
        fixed[6, 6] = self._qb * h
        if len(self._q_cache) < 256:
            self._q_cache[key] = (fixed, side)
        return fixed, side
