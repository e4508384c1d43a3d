"""The MPC's remaining problem, solved every control period: in numpy or in C.

Every period the MPC (:class:`badminton_twin.control.mpc.MpcController`) solves, from its
estimate ``x`` with ``n`` samples to go, G_n u = r_n (the terminal rows) with |u| <= u_max
at least sum u^2, or its soft fallback (``control/mpc.py``'s module docstring). Two solvers
do the same, chosen once per controller:

* ``"python"``, :class:`PythonSolver`: the reference, numpy (:func:`energy_box_solve` and
  :func:`soft_box_solve`, through LAPACK's ``dposv``);
* ``"c"``, :class:`NativeSolver`: the mirror in C (``control/mpc_solve.c``, the module
  ``badminton_twin.control._mpc_solve``), the same steps, branches, tolerances and
  iteration limits in one call per period (about a tenth of the numpy solve's time); with
  it the Kalman filter's predict and update run in C as well (:class:`NativeFilter`,
  ``control/mpc_filter.c``).

They agree to round-off, not to the bit: numpy's BLAS sums in its own order, the C code in
a fixed one. ``tests/test_mpc_solver.py`` holds them together on random problems (inputs to
1e-9 V and the same exact / soft choice) and on whole serves (the same hit to 1e-6).

The choice, in this order: the ``solver`` a controller is built with; else the environment's
``BADMINTON_MPC_SOLVER`` (``c`` or ``python``); else ``"c"`` where the compiled module is
installed and the problem has at most its ``MAX_ROWS`` terminal rows. It does not follow
the twin's step backend (``BADMINTON_TWIN_STEP``): a seed gives the same MPC serve on
either step backend, as it gives the same open-loop serve.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from badminton_twin.control.errors import ControlError
from badminton_twin.control.kalman import KalmanFilter
from badminton_twin.control.mpc_problem import soft_box_solve
from badminton_twin.control.planner_fast import energy_box_solve

__all__ = [
    "SOLVERS",
    "SOLVER_ENV",
    "NativeFilter",
    "NativeSolver",
    "PythonSolver",
    "choose_solver",
    "filter_class",
    "native_rows",
    "solver_class",
]

#: The environment switch of the MPC's solver.
SOLVER_ENV = "BADMINTON_MPC_SOLVER"
Solver = Literal["c", "python"]
SOLVERS: tuple[Solver, ...] = ("c", "python")
#: Codes of the C solve: the tail kept, the exact solution, the soft one, a failure.
_KEPT, _EXACT, _SOFT = 0, 1, 2


def _native() -> tuple[Callable[..., int], int, Callable[..., None], Callable[..., None]] | None:
    """(solve, MAX_ROWS, predict, update) of the compiled module; None where it is not installed."""
    try:
        mod = importlib.import_module("badminton_twin.control._mpc_solve")
        return mod.solve, int(mod.MAX_ROWS), mod.predict, mod.update
    except (ImportError, AttributeError):
        return None


_NATIVE = _native()


def native_rows() -> int:
    """The most terminal rows the compiled solve takes; 0 where it is not installed."""
    return 0 if _NATIVE is None else _NATIVE[1]


def choose_solver(asked: str | None, rows: int) -> Solver:
    """The solver of an MPC with ``rows`` terminal rows, by the rule above."""
    raw = asked if asked is not None else (os.environ.get(SOLVER_ENV, "").strip().lower() or None)
    where = f"{SOLVER_ENV}={raw!r}" if asked is None else f"solver={raw!r}"
    if raw is not None and raw not in SOLVERS:
        raise ControlError(f"{where}: expected 'c' or 'python' (or unset: automatic)")
    possible = rows <= native_rows()
    if raw == "c" and not possible:
        why = (
            "the compiled MPC solve is not installed (reinstall badminton-twin with a C compiler)"
            if _NATIVE is None
            else f"the problem has {rows} terminal rows, the compiled solve takes at most {native_rows()}"
        )
        raise ControlError(f"{where}: {why}; use 'python'")
    if raw is not None:
        return "c" if raw == "c" else "python"
    return "c" if possible else "python"


class NativeFilter(KalmanFilter):
    """The Kalman filter of an MPC whose solver is ``"c"``: predict and update in C
    (``control/mpc_filter.c``), the same operations as :class:`KalmanFilter`'s (to round-off).
    The estimate is a new array after every step, as in numpy."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if _NATIVE is None:
            raise ControlError("the compiled MPC solve is not installed")
        super().__init__(*args, **kwargs)
        _, _, self._c_predict, self._c_update = _NATIVE
        # filt = [limit, coulomb, stick, Ad, Bd, C, L] (the layout of mpc_native.h)
        head = [self.drive_limit_v, self.coulomb_v, float(self.config.stick_velocity_rad_s)]
        parts = [np.array(head), self.ad, self.bd, self.c, self.gain]
        self._filt = np.ascontiguousarray(np.concatenate([np.ravel(p) for p in parts]), dtype=np.float64)

    def predict(self, u_v: float) -> None:
        out = np.empty(self.x.size)
        self._c_predict(self._filt, self.x, float(u_v), out)
        self.x = out

    def update(self, q_rad: float, qdot_rad_s: float) -> np.ndarray:
        out = np.empty(self.x.size)
        self._c_update(self._filt, self.x, float(q_rad), float(qdot_rad_s), out)
        self.x = out
        return out


def filter_class(solver: Solver) -> type[KalmanFilter]:
    """The Kalman filter that goes with ``solver``: in C with the C solve, else numpy's."""
    return NativeFilter if solver == "c" else KalmanFilter


class PythonSolver:
    """The remaining problem in numpy (the reference). ``gen_rev``: (m, n_max), column
    n_max - 1 - j the generator g_j; ``free``: (n_max + 1, m, ns), C_T Ad^n; ``cum``:
    (m, n_max + 1), sum_{j<n} g_j; the rows G_n u = r_n with r_n = y_T - C_T Ad^n x + c cum_n."""

    name: Solver = "python"

    def __init__(
        self,
        gen_rev: np.ndarray,
        free: np.ndarray,
        cum: np.ndarray,
        y_t: np.ndarray,
        soft: np.ndarray,
        *,
        limit_v: float,
        offset_v: float,
        hard_max_iter: int,
        soft_max_iter: int,
    ) -> None:
        self.gen_rev, self.free, self.cum, self.y_t, self.soft = gen_rev, free, cum, y_t, soft
        self.limit_v, self.offset_v = float(limit_v), float(offset_v)
        self.hard_max_iter, self.soft_max_iter = hard_max_iter, soft_max_iter
        self.n_max = gen_rev.shape[1]
        self._prepare()
        self.reset()

    def _prepare(self) -> None:
        """What the solver needs beyond the problem's arrays (none in numpy)."""

    def set_target(self, y_t: np.ndarray) -> None:
        """A new target y_T of the terminal rows (the vision MPC turns the hit angle)."""
        y = np.array(y_t, dtype=float)
        if y.shape != self.y_t.shape:
            raise ControlError(f"the target must have {self.y_t.size} rows, got shape {y.shape}")
        self.y_t = y

    def reset(self) -> None:
        """A new serve: no warm start, the exact problem first."""
        self._lam: np.ndarray | None = None
        self._lam_soft: np.ndarray | None = None
        self._soft_mode = False

    def remaining(self, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(G_n, r_n): G_n u = r_n meets the terminal rows (columns in natural time order)."""
        if not 1 <= n <= self.n_max:
            raise ControlError(f"remaining horizon {n} outside [1, {self.n_max}]")
        g = self.gen_rev[:, self.n_max - n :]
        r = self.y_t - self.free[n] @ x + self.offset_v * self.cum[:, n]
        return g, r

    def solve(self, x: np.ndarray, n: int, tail: np.ndarray | None) -> tuple[np.ndarray, bool]:
        """(u, soft): the inputs from ``x`` with ``n`` to go and whether the soft problem gave
        them (see :meth:`MpcController.solve <badminton_twin.control.mpc.MpcController.solve>`)."""
        g, r = self.remaining(x, n)
        m = g.shape[0]
        if n < m and tail is not None and tail.size == n:
            tol = 1e-9 * (np.abs(r) + self.limit_v * np.abs(g).sum(axis=1))
            if np.all(np.abs(g @ tail - r) <= tol):
                return tail, False
        if not self._soft_mode and n >= m:
            status, u, lam = energy_box_solve(
                g, r, self.limit_v, self.hard_max_iter, lam0=self._lam, flat_steps=True
            )
            if status == "feasible" and u is not None:
                self._lam = lam
                return u, False
        u, lam = soft_box_solve(g, r, self.limit_v, self.soft, self._lam_soft, self.soft_max_iter)
        self._lam_soft = lam
        miss = np.abs(g @ u - r) / self.soft
        # in the fallback while the miss is large; near feasibility try the exact problem again
        self._soft_mode = bool(np.max(miss) > 1.0)
        return u, True


class NativeSolver(PythonSolver):
    """The same solve in C (``control/mpc_solve.c``): one call per period. Its state (the
    warm starts, the fallback's mode) lives in one float64 array the C code reads and writes."""

    name: Solver = "c"

    def _prepare(self) -> None:
        if _NATIVE is None or self.gen_rev.shape[0] > _NATIVE[1]:
            raise ControlError("the compiled MPC solve is not installed or does not take this problem")
        self._c_solve = _NATIVE[0]
        self._m, self._ns = self.gen_rev.shape[0], self.free.shape[2]
        # consts = [limit, offset, y_t, soft, gen_rev, cum, free] (the layout of mpc_solve.c)
        parts = [
            np.array([self.limit_v, self.offset_v]),
            self.y_t,
            self.soft,
            self.gen_rev,
            self.cum,
            self.free,
        ]
        self._consts = np.ascontiguousarray(np.concatenate([np.ravel(p) for p in parts]), dtype=np.float64)

    def set_target(self, y_t: np.ndarray) -> None:
        super().set_target(y_t)
        self._consts[2 : 2 + self.y_t.size] = self.y_t  # the layout of mpc_solve.c

    def reset(self) -> None:
        super().reset()
        # state = [has_lam, has_lam_soft, soft_mode, lam (m), lam_soft (m)]
        self._state = np.zeros(3 + 2 * self.gen_rev.shape[0])

    def solve(self, x: np.ndarray, n: int, tail: np.ndarray | None) -> tuple[np.ndarray, bool]:
        if not 1 <= n <= self.n_max:
            raise ControlError(f"remaining horizon {n} outside [1, {self.n_max}]")
        u = np.empty(n)
        tail_in = tail if tail is not None and tail.size == n else None
        code = self._c_solve(
            self._m,
            self._ns,
            self.n_max,
            self.hard_max_iter,
            self.soft_max_iter,
            self._consts,
            self._state,
            np.ascontiguousarray(x, dtype=np.float64),
            n,
            None if tail_in is None else np.ascontiguousarray(tail_in, dtype=np.float64),
            u,
        )
        if code == _KEPT and tail is not None:
            return tail, False
        if code not in (_EXACT, _SOFT):
            raise ControlError("the compiled MPC solve failed (a singular soft system)")
        return u, code == _SOFT


def solver_class(asked: str | None, rows: int) -> type[PythonSolver]:
    """The class of the solver the rule chooses (``asked``: ``"c"``, ``"python"`` or None)."""
    return NativeSolver if choose_solver(asked, rows) == "c" else PythonSolver
