"""The shuttle's free flight in C (``flight_loop.c`` beside this file): the loop of
:meth:`FreeFlight.fly <badminton_twin.twin.flight.FreeFlight.fly>` stepped and sampled in C
where the flight's model has the compiled aerodynamics (MuJoCo computes the wrench inside
the step, so the loop sets nothing between mj_step1 and mj_step2).

The C loop takes no decision of the flight's: it stops after the mj_step1 of every sample
where the Python loop's look may end the flight or note something it keeps (the first sample
past the net's plane; the first within the shuttle's reach of the floor whose lowest point
touches it, that z computed as :meth:`ShuttleShape.lowest_point
<badminton_twin.twin.shape.ShuttleShape.lowest_point>` computes it: at a sample within reach
that does not touch, the look ends nothing and keeps nothing), and the look is then taken
by the Python loop's own code (:meth:`badminton_twin.twin.flight.FlightWatch.look`), from the
same samples: the same flight to the last bit on either backend (the serves of
``tests/test_step_drift.py`` fly on both). Which backend flies is chosen once per
:class:`~badminton_twin.twin.flight.FreeFlight` (:func:`flight_backend`, by the rule of
:mod:`.backend`).
"""

from __future__ import annotations

import ctypes
import importlib
import math
from typing import Any, Protocol

import mujoco
import numpy as np

from badminton_twin.twin.step.backend import StepBackend, choose_step
from badminton_twin.twin.step.plugin import library

__all__ = ["FlightLoop", "flight_backend", "flight_loop_available"]


class FlightWatch(Protocol):
    """What the loop reads of :class:`badminton_twin.twin.flight.FlightWatch`: the court's
    frame, the shuttle's reach and the floor, and the look that decides."""

    sy: float
    cy: float
    ry: float
    reach: float
    floor: float
    prev_y: float
    shape: Any  #: the ShuttleShape (its cork and rims: the lowest point's z in C)

    @property
    def crossed(self) -> bool: ...

    def court_y(self, p: tuple[float, ...]) -> float: ...

    def look(self, k: int, p: Any, ax: Any, prev: Any) -> bool: ...


_I, _D = ctypes.c_int, ctypes.c_double


class _Flight(ctypes.Structure):
    """The C ``Flight`` struct, field for field."""

    _fields_ = [
        *((name, ctypes.c_void_p) for name in ("pos", "axes", "circles")),
        *((name, _I) for name in ("k", "k_end", "crossed", "reason", "error", "n_circles")),
        *((name, _D) for name in ("prev_y", "sy", "cy", "ry", "reach", "floor_z", "cork_c", "cork_r", "dt")),
    ]


def _function() -> Any:
    """The C loop, or None (no library, or one whose struct does not match this module)."""
    lib = library()
    if lib is None or not hasattr(lib, "badminton_twin_flight_steps"):
        return None
    struct = _Flight
    names = [f[0] for f in struct._fields_]
    out = (_I * len(names))()
    count = int(lib.badminton_twin_flight_layout(out, len(names)))
    offsets = [getattr(_Flight, name).offset for name in names]
    size = int(lib.badminton_twin_flight_size())
    if count != len(names) or list(out) != offsets or size != ctypes.sizeof(_Flight):
        return None
    fn = lib.badminton_twin_flight_steps
    fn.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Flight))
    fn.restype = _I
    message = lib.badminton_twin_error_message
    message.restype = ctypes.c_char_p
    return fn, message


_FUNCTION = _function()


def _module_flight() -> Any:
    """badminton_twin_flight_steps through the library's Python module, by addresses (model,
    data, struct): cheaper than the ctypes call; None for a build without it."""
    if _FUNCTION is None:
        return None
    try:
        return importlib.import_module("badminton_twin.twin.step._shuttle_aero").flight_steps
    except (ImportError, AttributeError):
        return None


_FAST = _module_flight()


def flight_loop_available() -> bool:
    """Whether the installed library has the flight's C loop."""
    return _FUNCTION is not None


def flight_backend(asked: StepBackend | None, compiled_aero: bool) -> StepBackend:
    """The backend of a flight: ``asked`` (the twin's step backend, from the serve), else C
    where it can run (the library and the compiled aerodynamics); under
    ``BADMINTON_TWIN_STEP=python`` no library is loaded, so Python."""
    possible = flight_loop_available() and compiled_aero
    wanted = asked if asked is not None else ("c" if possible else "python")
    return choose_step(wanted, library=flight_loop_available(), compiled_aero=compiled_aero, euler_type=True)


def _row(a: np.ndarray, k: int) -> tuple[float, float, float]:
    """Row k of a sample buffer as the Python loop samples it (Python floats)."""
    x, y, z = a[k].tolist()
    return (x, y, z)


class FlightLoop:
    """The C loop bound to one flight model and data, with its sample buffers."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if _FUNCTION is None:
            raise RuntimeError("the compiled flight loop is not installed")
        self._model, self._data = model, data
        self._pos = self._axes = np.empty((0, 3))
        self._f = _Flight()
        self._shape: tuple[Any, np.ndarray] | None = None  #: the shape set in the struct, its rims
        self._bind()

    def _set_shape(self, shape: Any) -> None:
        """The shape's cork and rims into the struct (once per shape; the rims' array is kept)."""
        if self._shape is None or self._shape[0] is not shape:
            circles = np.ascontiguousarray(np.array(shape.circles, dtype=float).reshape(-1, 2))
            self._shape = (shape, circles)
            f = self._f
            f.circles, f.n_circles = circles.ctypes.data, circles.shape[0]
            f.cork_c, f.cork_r = shape.cork_centre_m, shape.cork_radius_m

    def _bind(self) -> None:
        model, data = self._model, self._data
        self._args = (ctypes.c_void_p(model._address), ctypes.c_void_p(data._address), ctypes.byref(self._f))
        self._addresses = (int(model._address), int(data._address), ctypes.addressof(self._f))

    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles: the model and the data; the struct is made again."""
        return {"model": self._model, "data": self._data}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._model, self._data = state["model"], state["data"]
        self._pos = self._axes = np.empty((0, 3))
        self._f = _Flight()
        self._shape = None
        self._bind()

    def fly(self, watch: FlightWatch, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``n`` samples from the data's state, looked at by ``watch`` where it may
        decide: the samples (centres of mass, axes) up to the last one taken, copies."""
        pos, axes, f = self._pos, self._axes, self._f
        if pos.shape[0] < n:
            pos = self._pos = np.empty((n, 3))
            axes = self._axes = np.empty((n, 3))
            f.pos, f.axes = pos.ctypes.data, axes.ctypes.data
        f.k, f.k_end, f.prev_y, f.crossed = 0, n, math.nan, 0
        f.sy, f.cy, f.ry, f.reach, f.floor_z = watch.sy, watch.cy, watch.ry, watch.reach, watch.floor
        self._set_shape(watch.shape)
        assert _FUNCTION is not None
        fn, message = _FUNCTION
        fast, args, addresses = _FAST, self._args, self._addresses
        while True:
            if (fast(*addresses) if fast is not None else fn(*args)) < 0:
                raise mujoco.FatalError(message().decode(errors="replace"))
            k = f.k
            if f.reason == 0:  # no look ended it: timed out
                return pos[:k].copy(), axes[:k].copy()
            p, ax = _row(pos, k), _row(axes, k)
            prev = (_row(pos, k - 1), _row(axes, k - 1)) if k else None
            watch.prev_y = watch.court_y(prev[0]) if prev is not None else math.nan
            if watch.look(k, p, ax, prev):
                return pos[: k + 1].copy(), axes[: k + 1].copy()
            mujoco.mj_step2(self._model, self._data)
            f.k, f.prev_y, f.crossed = k + 1, watch.prev_y, int(watch.crossed)
