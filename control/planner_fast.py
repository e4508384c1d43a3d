"""The planner's model pieces and its exact, solver-free path (see ``planner.py``).

* ZOH discretization, the start state, the terminal conditions (q, qdot and, for the
  racket head at rest, the oscillatory modal coordinates at their uniform-motion values).
* :class:`TerminalMap`: the states eliminated, y_N = f_N + G_N (v - c), with the
  Coulomb offset c; the exact least peak voltage of the (q, qdot) rows (weighted median).
* :func:`energy_box_solve`: min sum u^2 s.t. G u = r, |u| <= u_max for any number of rows,
  exactly through its dual (Newton), with an infeasibility certificate from weak duality.
"""

from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np
from scipy.linalg.lapack import dposv

from badminton_twin.control.errors import ControlError
from badminton_twin.control.lti import LtiModel

BoxStatus = Literal["feasible", "infeasible", "unknown"]


#: Warnings of the planner (the CLI prints them as one line each).
_log = logging.getLogger(__name__)


def expm_small(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: scaling and squaring with an order-18 Taylor series.

    After scaling to ||M / 2^s||_1 <= 1/2 the truncation error is below 0.5^19 / 19! ~ 1e-23
    (relative), i.e. exact in double precision. (scipy.linalg.expm is exact too, but on this
    machine its first BLAS call per process step can cost ~10 ms in OpenBLAS thread start-up;
    this costs ~50 us.)
    """
    norm = float(np.max(np.sum(np.abs(m), axis=0))) if m.size else 0.0
    if not math.isfinite(norm):
        raise ControlError("the model matrices overflow at this sampling time")
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    a = m / 2.0**s
    term = np.eye(m.shape[0])
    out = term.copy()
    for k in range(1, 19):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def discretize_zoh(model: LtiModel, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of the zero-order-hold discretization at ``ts_s``."""
    n = model.n_states
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = model.a
    m[:n, n:] = model.b
    e = expm_small(m * ts_s)
    ad, bd = e[:n, :n], e[:n, n:]
    if not (np.all(np.isfinite(ad)) and np.all(np.isfinite(bd))):
        raise ControlError(
            f"the model's discretization at Ts = {ts_s} s overflows (unstable poles too fast?)"
        )
    return ad, bd


def initial_state(model: LtiModel, y0: np.ndarray) -> tuple[np.ndarray, bool]:
    """The model state with outputs ``y0`` = (q, qdot), as close to rest as possible.

    Solves min ||A x||^2 s.t. C x = y0 (least norm on ties). Returns (x0, at_rest) where
    at_rest means A x0 = 0 (an equilibrium under u = 0). A start at rest (qdot = 0) that
    the model cannot hold (no integrating pole) is rejected.
    """
    a, c = model.a, model.c
    # C x = y0 on the affine set x_p + N z (SVD of C: sound whatever A's scale), then the z
    # closest to rest. A stiff model (fast poles, entries of 1e6) keeps C's rows exact.
    _, sv, vt = np.linalg.svd(c)
    if sv.size < 2 or not sv[0] > 0.0 or sv[1] <= 1e-12 * sv[0]:
        raise ControlError(
            "the model's outputs cannot take the start state: its C matrix does not observe q and qdot "
            "independently (its two rows are dependent)"
        )
    x_p = vt[:2].T @ ((vt[:2] @ np.zeros(c.shape[1])) + np.linalg.solve(c @ vt[:2].T, y0))
    null = vt[2:].T
    x0 = x_p
    if null.size:
        z, *_ = np.linalg.lstsq(a @ null, -(a @ x_p), rcond=None)
        x0 = x_p + null @ z
    scale = max(1.0, float(np.max(np.abs(y0))))
    size = max(scale, float(np.linalg.norm(x0)))
    if np.max(np.abs(c @ x0 - y0)) > 1e-8 * max(scale, float(np.linalg.norm(c)) * size):
        raise ControlError(
            "the model's outputs cannot take the start state: its C matrix does not observe q and qdot"
        )
    resid = float(np.linalg.norm(a @ x0))
    at_rest = resid <= 1e-9 * max(1.0, float(np.linalg.norm(a))) * size
    if y0[1] == 0.0 and not at_rest:
        raise ControlError(
            f"the model cannot rest at q = {y0[0]:.4f} rad with u = 0 (it has no integrating pole): "
            "the planner needs a start at rest"
        )
    return x0, at_rest


def uniform_motion_state(model: LtiModel, y: np.ndarray) -> tuple[np.ndarray, float]:
    """(x_ss, u_ss): the state at outputs ``y`` = (q, qdot) of the model moving uniformly.

    Uniform motion under a constant (effective) input u_ss: xdot = w constant, so
    A x + B u_ss = w and A w = 0, with C x + D u_ss = y. Unique for a model with one
    integrating pole (the stable modes at their steady values). ControlError otherwise.
    """
    n = model.n_states
    a, b, c, d = model.a, model.b, model.c, model.d
    # unknowns [x (n), u_ss (1), w (n)]
    rows = np.zeros((2 * n + 2, 2 * n + 1))
    rows[:n, :n], rows[:n, n], rows[:n, n + 1 :] = a, b[:, 0], -np.eye(n)
    rows[n : 2 * n, n + 1 :] = a
    rows[2 * n :, :n], rows[2 * n :, n] = c, d[:, 0]
    rhs = np.concatenate([np.zeros(2 * n), y])
    col = np.linalg.norm(rows, axis=0)
    col[col == 0.0] = 1.0  # columns equilibrated: a stiff model's rank is not lost to scale
    sol, _, rank, _ = np.linalg.lstsq(rows / col, rhs, rcond=None)
    sol = sol / col
    scale = max(1.0, float(np.max(np.abs(y))))
    if rank < 2 * n + 1 or np.max(np.abs(rows @ sol - rhs)) > 1e-8 * scale:
        raise ControlError(
            "the model has no unique uniform motion at the target (it needs exactly one integrating pole) "
            "for the racket-head condition"
        )
    return sol[:n], float(sol[n])


def oscillatory_rows(model: LtiModel) -> np.ndarray:
    """(2 p, n) real rows M: the modal coordinates (Re, Im) of the p oscillatory mode pairs.

    With A = V L V^-1 and z = V^-1 x, pair i contributes 2 Re(c_q v_i z_i) to q; the rows
    are Re and Im of (c_q v_i) w_i (w_i the row of V^-1), so M x is that contribution in
    rad (well scaled whatever the realization's state scaling).
    """
    lam, vec = np.linalg.eig(model.a)
    left = np.linalg.inv(vec)
    scale = max(1.0, float(np.max(np.abs(lam))))
    rows = []
    for i in np.argsort(-lam.imag):
        if lam[i].imag > 1e-9 * scale:
            weight = complex(model.c[0] @ vec[:, i])
            if abs(weight) < 1e-12 * float(np.linalg.norm(model.c[0])) * float(np.linalg.norm(vec[:, i])):
                weight = 1.0 / float(np.max(np.abs(left[i])))  # a mode q does not see: unit rows
            w = weight * left[i]
            rows += [w.real, w.imag]
    return np.array(rows).reshape(-1, model.n_states)


def terminal_conditions(
    model: LtiModel, y_target: np.ndarray, head_at_rest: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C_T, D_T, y_T): the rows of the terminal equality C_T x_N + D_T u_{N-1} = y_T.

    Always q and qdot (3c). With ``head_at_rest`` also M x_N = M x_ss: the oscillatory
    modal coordinates equal those of uniform motion at the target (racket head at rest
    relative to the hub); with q and qdot fixed this puts the whole state at x_ss.
    """
    if not head_at_rest:
        return model.c, model.d, y_target
    m = oscillatory_rows(model)
    if m.shape[0] == 0:
        return model.c, model.d, y_target
    x_ss, _ = uniform_motion_state(model, y_target)
    c_t = np.vstack([model.c, m])
    d_t = np.vstack([model.d, np.zeros((m.shape[0], 1))])
    return c_t, d_t, np.concatenate([y_target, m @ x_ss])


class TerminalMap:
    """The states eliminated: terminal rows y_N = f_N + G_N (v - c), v in time-to-go order.

    ``generators[:, j]`` = C_T Ad^j Bd (+ D_T for j = 0), computed by doubling up to n_max;
    ``c`` is the Coulomb offset (the input the model sees is u - c).
    """

    def __init__(
        self,
        ad: np.ndarray,
        bd: np.ndarray,
        c: np.ndarray,
        d: np.ndarray,
        x0: np.ndarray,
        n_max: int,
        offset_v: float = 0.0,
    ) -> None:
        w = bd.copy()
        p = ad.copy()
        while w.shape[1] < n_max:
            w = np.hstack([w, p @ w])
            p = p @ p
        self.impulse = w[:, :n_max]  #: Ad^j Bd, (n_states, n_max)
        self.generators = c @ self.impulse
        self.generators[:, 0] += d[:, 0]
        if not np.all(np.isfinite(self.generators)):
            raise ControlError("the model's response overflows within the horizon (unstable model?)")
        self.offset_v = float(offset_v)
        self._cum = np.concatenate([np.zeros((c.shape[0], 1)), np.cumsum(self.generators, axis=1)], axis=1)
        self._ad, self._c, self._x0 = ad, c, x0
        self._at_rest = bool(np.allclose(ad @ x0, x0, rtol=0.0, atol=1e-12 * max(1.0, np.max(np.abs(x0)))))
        self._free0 = c @ x0

    def free_response(self, n: int) -> np.ndarray:
        """C_T Ad^n x0 - c sum_j g_j: the terminal rows at step n under u = 0."""
        base = self._free0 if self._at_rest else self._c @ (np.linalg.matrix_power(self._ad, n) @ self._x0)
        return base - self.offset_v * self._cum[:, n]

    def states(self, u_eff: np.ndarray) -> np.ndarray | None:
        """(N + 1, n) model states under the effective inputs (a convolution with Ad^j Bd);
        None unless the start is a rest state."""
        if not self._at_rest:
            return None
        n = u_eff.size
        xs = np.empty((n + 1, self._x0.size))
        xs[0] = self._x0
        for i, row in enumerate(self.impulse[:, :n]):
            xs[1:, i] = self._x0[i] + np.convolve(row, u_eff)[:n]
        return xs

    def g(self, n: int) -> np.ndarray:
        """G_N in natural time order: column k multiplies u_k."""
        return self.generators[:, :n][:, ::-1]

    def rhs(self, n: int, y_target: np.ndarray) -> np.ndarray:
        """r_N = y_T - f_N: G_N u = r_N."""
        return y_target - self.free_response(n)

    def required_peak_v(self, n: int, y_target: np.ndarray) -> float:
        """The least ||u||_inf meeting the q and qdot rows in ``n`` steps (inf if none does).

        By LP duality 1 / min_{lambda' r = 1} ||G' lambda||_1; on that line (one free
        scalar s) the dual objective is sum_j |a_j + s b_j|, minimized by a weighted median.
        """
        r = y_target[:2] - self.free_response(n)[:2]
        rr = float(r @ r)
        if rr == 0.0:
            return 0.0
        if n == 0:
            return math.inf
        gen = self.generators[:2, :n]
        r_perp = np.array([-r[1], r[0]]) / math.sqrt(rr)
        a = (r @ gen) / rr
        b = r_perp @ gen
        big = np.abs(b) > 1e-13 * max(float(np.max(np.abs(b))), 1e-300)
        const = float(np.sum(np.abs(a[~big])))
        if not np.any(big):
            dual = const
        else:
            t = -a[big] / b[big]
            w = np.abs(b[big])
            order = np.argsort(t)
            cw = np.cumsum(w[order])
            k = int(np.searchsorted(cw, 0.5 * cw[-1]))
            s = t[order[min(k, t.size - 1)]]
            dual = float(np.sum(np.abs(a + s * b)))
        return math.inf if dual <= 0.0 else 1.0 / dual


#: The dual's round-off, relative (``energy_box_solve(flat_steps=True)``): sums of a few
#: hundred terms, n eps ~ 5e-14.
FLAT_REL = 1e-13


def energy_box_solve(
    g_n: np.ndarray,
    r_n: np.ndarray,
    limit_v: float,
    max_iter: int = 100,
    lam0: np.ndarray | None = None,
    *,
    flat_steps: bool = False,
) -> tuple[BoxStatus, np.ndarray | None, np.ndarray | None]:
    """min sum u^2 s.t. G_N u = r_N, |u| <= u_max, exactly, through its dual (m rows).

    The minimizer is u(lambda) = clip(G_N' lambda, -u_max, u_max), lambda the maximizer of
    the concave, piecewise-quadratic dual D(lambda) = lambda' r - sum_j phi(g_j' lambda),
    phi(z) = z^2 / 2 for |z| <= u_max, u_max |z| - u_max^2 / 2 beyond: semi-smooth Newton
    steps on the m x m generalized Hessian with backtracking. Any lambda with
    lambda' r > u_max ||G' lambda||_1 proves infeasibility (weak duality: for a feasible u,
    lambda' r = (G' lambda)' u <= u_max ||G' lambda||_1). Returns (status, u, lambda):
    ("feasible", u, lambda), ("infeasible", None, None) or ("unknown", None, None) when
    neither is reached. ``lam0`` warm-starts the multipliers (e.g. from a neighbouring
    horizon: the columns of G in time-to-go order do not depend on N).

    ``flat_steps`` (the MPC's choice): near the optimum a warm-started Newton step can change
    D by less than its round-off, and the backtracking then halves the step on noise until
    the iterations run out ("unknown", where the residual was ~1e-10). With it a step is
    accepted when D falls by no more than ``FLAT_REL`` (|D| + 2 |lambda' r|), a bound on
    D's round-off (phi >= 0); convergence is still decided on the residual G u - r alone.
    """

    def dual(lam: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        z = lam @ g_n
        zc = np.minimum(np.maximum(z, -limit_v), limit_v)  # u(lambda); phi(z) = zc (z - zc / 2)
        return float(lam @ r_n) - float(zc @ (z - 0.5 * zc)), z, zc

    def certifies(lam: np.ndarray, z: np.ndarray) -> bool:
        return float(lam @ r_n) > limit_v * float(np.abs(z).sum()) * (1.0 + 1e-9) + 1e-300

    m = g_n.shape[0]
    scale = np.abs(r_n) + limit_v * np.abs(g_n).sum(axis=1)
    gram = g_n @ g_n.T
    ridge = 1e-12 * np.trace(gram)  # on the diagonal (added in place: 4 x 4, every period of the MPC)
    diag = np.diag_indices(m)
    if lam0 is not None and lam0.shape == (m,) and np.all(np.isfinite(lam0)):
        lam = lam0.copy()
    else:
        try:
            g_ridge = gram.copy()
            g_ridge[diag] += ridge
            lam = np.linalg.solve(g_ridge, r_n)  # the unconstrained minimum-norm multiplier
        except np.linalg.LinAlgError:
            return "unknown", None, None
    val, z, u = dual(lam)
    prev_free = None
    for _ in range(max_iter):
        grad = r_n - g_n @ u
        err = np.abs(grad)
        free = u == z  # unsaturated samples
        # converged, or a full Newton step on an unchanged active set (exact up to round-off)
        if (err <= 1e-11 * scale).all() or (
            prev_free is not None and (err <= 1e-8 * scale).all() and (free == prev_free).all()
        ):
            return "feasible", u, lam
        if certifies(lam, z):
            return "infeasible", None, None
        hess = (g_n * free) @ g_n.T if free.any() else 1e-6 * gram
        hess[diag] += ridge
        _, step, info = dposv(hess, grad)  # the 2 x 2 .. m x m Newton system (SPD)
        if info != 0:
            return "unknown", None, None
        t, slope = 1.0, 1e-4 * float(grad @ step)
        flat = FLAT_REL * (abs(val) + 2.0 * abs(float(lam @ r_n))) if flat_steps else 0.0
        while t > 1e-12:
            new = lam + t * step
            new_val, new_z, new_u = dual(new)
            if new_val >= val + t * slope - flat:
                break
            t *= 0.5
        else:
            return "unknown", None, None
        prev_free = free if t == 1.0 else None
        lam, val, z, u = new, new_val, new_z, new_u
    return ("infeasible", None, None) if certifies(lam, z) else ("unknown", None, None)


def energy_smoothing_dual(
    g_n: np.ndarray, r_n: np.ndarray, limit_v: float, max_iter: int = 100
) -> np.ndarray | None:
    """The energy-smoothed profile of :func:`energy_box_solve`, or None if not found."""
    status, u, _ = energy_box_solve(g_n, r_n, limit_v, max_iter)
    return u if status == "feasible" else None


#: The window over which a model's acceleration per volt is averaged (resonances average out).
ACCEL_WINDOW_S = 0.2


def mean_acceleration_per_volt(model: LtiModel) -> float | None:
    """qdot after ACCEL_WINDOW_S of a unit step from rest, divided by the window: the mean
    acceleration per volt, rad/s^2/V (the double integrator's k exactly). None when the
    response overflows (an unstable model)."""
    try:
        _, bd = discretize_zoh(model, ACCEL_WINDOW_S)
    except ControlError:
        return None
    qdot = float(model.c[1] @ bd[:, 0] + model.d[1, 0])
    return qdot / ACCEL_WINDOW_S if math.isfinite(qdot) else None


#: The plausible range of a model's acceleration at full drive voltage, rad/s^2 (the twin: 47).
PLAUSIBLE_ACCEL_RAD_S2 = (1.0, 1e4)


#: The drive voltage at which a model's acceleration is judged plausible (the twin's limit).
NOMINAL_DRIVE_LIMIT_V = 0.2


def warn_implausible_gain(model: LtiModel, drive_limit_v: float = NOMINAL_DRIVE_LIMIT_V) -> float | None:
    """One stderr warning when the model's acceleration at full voltage (the mean over the
    first :data:`ACCEL_WINDOW_S` from rest) is outside
    :data:`PLAUSIBLE_ACCEL_RAD_S2`: a unit mistake (mrad, ms, mV) in a model file. Returns
    the acceleration (None when the model has no finite steady acceleration)."""
    accel = mean_acceleration_per_volt(model)
    if accel is None:
        return None
    a = abs(accel) * drive_limit_v
    lo, hi = PLAUSIBLE_ACCEL_RAD_S2
    if not lo <= a <= hi:
        _log.warning(
            f"the model accelerates the hit axis by {a:.3g} rad/s^2 at the full "
            f"{drive_limit_v:g} V, outside the plausible {lo:g} to {hi:g} rad/s^2 (check the model's units)"
        )
    return accel
