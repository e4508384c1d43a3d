"""The ctypes binding of the compiled step: the contact-guarded physics step in C
(``twin/step/stepper.c``), what :meth:`ShuttleStepper.step
<badminton_twin.twin.step.stepper.ShuttleStepper.step>` does for a model with the compiled
aerodynamics and an Euler-type integrator, in one call per step; and the serve's loops
around it (``twin/step/serve_loops.c``): the motion of ``ServeRunner._motion`` for an
open-loop profile and the follow-through of ``_after_hit``, in one call until a step needs
Python (a contact to look at, the hit, a buffer), and the fall's recording.

The C code takes the same decisions in the same order from the same floating-point
operations (compiled without FMA contraction), so a serve is identical to the last bit
on either path (``tests/test_native.py``); the Python code stays the reference and the
fallback. A call returns non-zero when it logged something: only then is the struct read
back into the :class:`~badminton_twin.twin.contacts.ContactLog`.
"""

from __future__ import annotations

import ctypes
import importlib
import math
import warnings
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin.contacts import PARTS, ContactEvent, ContactLog, RacketContact
from badminton_twin.twin.errors import TwinWarning
from badminton_twin.twin.step.plugin import library

__all__ = ["NativeGuard", "native_guard_available"]

_I, _D = ctypes.c_int, ctypes.c_double
_MAX_CLOSED = 64  #: MAX_CLOSED of stepper.h


class _Guard(ctypes.Structure):
    """The C ``Guard`` struct, field for field."""

    _fields_ = [
        *((name, _I) for name in ("bed", "cork", "skirt", "hold", "sweet", "body", "vadr")),
        ("substeps", _I),
        ("feather_substeps", _I),
        ("bed_half", _D * 3),
        *((name, _D) for name in ("cork_c", "cork_r", "z0", "r0", "z1", "r1", "reach")),
        *((name, _D) for name in ("guard_m", "guard_steps", "far_m", "max_closing")),
        ("gap_prev_cork", _D),
        ("gap_prev_skirt", _D),
        *((name, _I) for name in ("skip", "since", "near", "fine_last")),
        *((name, _I) for name in ("touching", "noted", "substeps_taken", "coarse_contact_steps")),
        *((name, _I) for name in ("parts", "has_first", "first_part", "has_last")),
        ("first_time", _D),
        ("first_point", _D * 3),
        ("first_sweet", _D * 3),
        ("first_speed", _D),
        ("last_time", _D),
        ("dt", _D),
        ("error", _I),
        ("ev", _D * 12),
        ("ev_open", _D * 2),
        ("n_closed", _I),
        ("closed_lost", _I),
        ("closed", _D * (7 * _MAX_CLOSED)),
    ]


class _Motion(ctypes.Structure):
    """The C ``Motion`` struct (a phase of the serve: an open-loop motion, the after-hit), field for field."""

    _fields_ = [
        *((name, ctypes.c_void_p) for name in ("u", "r_qpos", "r_qd", "r_ucmd", "r_uapp", "delay")),
        *((name, _I) for name in ("nu", "i_start", "n_ctrl", "n_max", "act", "hq", "hv", "nq", "logging")),
        *((name, _I) for name in ("phase", "n_delay", "i_brake", "quantized", "settle_steps")),
        *((name, _I) for name in ("first_step", "watching", "want_first")),
        *((name, _D) for name in ("q_hit", "buffer_low", "buffer_high", "limit", "brake_gain")),
        *((name, _I) for name in ("i", "k", "delay_pos", "in_buffer_after", "touching")),
        *((name, _D) for name in ("u_cmd", "q_prev", "qd_prev", "t_prev")),
        ("reason", _I),
        ("changed", _I),
        ("shuttle_body", _I),
        ("spin_adr", _I),
        ("grid_tol", _D),
        ("first_seen", _I),
        ("settled_at", _I),
        *(
            (name, _D)
            for name in ("settle_v0", "settle_v1", "settle_v2", "settle_w0", "settle_w1", "settle_w2")
        ),
        *(
            (name, _I)
            for name in ("chain", "brake_delay_steps", "hit_step", "follow_steps", "hit_i", "hit_reason")
        ),
        *((name, _D) for name in ("hit_q", "hit_vel", "hit_time", "hit_q_prev", "hit_qd_prev", "hit_t_prev")),
    ]


class _Record(ctypes.Structure):
    """The C ``Record`` struct (the fall's recording), field for field."""

    _fields_ = [
        *((name, ctypes.c_void_p) for name in ("qpos", "qdot", "states", "counts")),
        *((name, _I) for name in ("nq", "hv", "nstate", "spec", "first", "last", "step_below")),
    ]


def _same_layout(lib: ctypes.CDLL, which: str, struct: type[ctypes.Structure]) -> bool:
    """Whether the C struct ``which`` (guard, motion, record) has the fields of ``struct`` at
    the same offsets and size."""
    names = [f[0] for f in struct._fields_]
    out = (_I * len(names))()
    count = int(getattr(lib, f"badminton_twin_{which}_layout")(out, len(names)))
    size = getattr(lib, f"badminton_twin_{which}_size")()
    offsets = [getattr(struct, name).offset for name in names]
    return count == len(names) and list(out) == offsets and int(size) == ctypes.sizeof(struct)


def _functions() -> tuple[Any, Any, Any, Any] | tuple[None, None, None, None]:
    lib = library()
    if lib is None or not hasattr(lib, "badminton_twin_serve_phase"):
        return None, None, None, None
    layouts = all(
        _same_layout(lib, *pair) for pair in (("guard", _Guard), ("motion", _Motion), ("record", _Record))
    )
    if not layouts or int(lib.badminton_twin_nwarning()) != int(mujoco.mjtWarning.mjNWARNING):
        warnings.warn(
            "the compiled library's step does not match this version of badminton_twin: the twin "
            "steps in Python (reinstall the package to rebuild it)",
            TwinWarning,
            stacklevel=2,
        )
        return None, None, None, None
    fn = lib.badminton_twin_guarded_step
    fn.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Guard), _I, _I)
    fn.restype = _I
    motion = lib.badminton_twin_serve_phase
    motion.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Guard), ctypes.POINTER(_Motion))
    motion.restype = _I
    message = lib.badminton_twin_error_message
    message.restype = ctypes.c_char_p
    record = lib.badminton_twin_record_steps
    record.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Guard), ctypes.POINTER(_Record))
    record.restype = _I
    return fn, motion, message, record


_FUNCTION, _MOTION, _MESSAGE, _RECORD = _functions()


def _module_function(name: str) -> Any:
    """The same C function through the library's Python module (an optional compiled module,
    so imported by name): a tenth of a ctypes call's cost; None for a build without it."""
    try:
        return getattr(importlib.import_module("badminton_twin.twin.step._shuttle_aero"), name)
    except (ImportError, AttributeError):
        return None


_fast_step: Callable[[int, int, int, int, int], int] | None = (
    _module_function("step") if _FUNCTION is not None else None
)
#: badminton_twin_serve_phase by addresses (model, data, guard, motion)
_fast_phase: Callable[[int, int, int, int], int] | None = (
    _module_function("serve_phase") if _MOTION is not None else None
)


def _raise_mujoco_error() -> None:
    text = _MESSAGE().decode(errors="replace") if _MESSAGE is not None else "unknown error"
    raise mujoco.FatalError(text)


def _address(a: np.ndarray, ndim: int) -> int:
    """The data pointer of a C-contiguous float64 array (the C code writes into it)."""
    if a.dtype != np.float64 or not a.flags.c_contiguous or a.ndim != ndim:
        raise ValueError("the compiled motion needs C-contiguous float64 recordings")
    return int(a.ctypes.data)


def native_guard_available() -> bool:
    """Whether the installed library has the C step."""
    return _FUNCTION is not None and _MOTION is not None and _RECORD is not None


class NativeGuard:
    """The C step bound to one stepper's model, data and constants (read at construction)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, **constants: Any) -> None:
        """``constants``: the fields of the C struct's first block (ids, substeps, the
        shuttle's and the bed's extent, the guard's distances), from the stepper."""
        if _FUNCTION is None or _MOTION is None or _RECORD is None:
            raise RuntimeError("the compiled step is not installed")
        g = _Guard(**{k: (_D * 3)(*v) if k == "bed_half" else v for k, v in constants.items()})
        self._g = g
        self._generation: int | None = None  #: the ContactLog.generation the open contacts belong to
        self._model, self._data = model, data  # kept alive with the pointers
        self._addresses_of: dict[int, tuple[np.ndarray, int]] = {}
        self._bind()
        self.reset()

    def _bind(self) -> None:
        """The pointers of the model, the data and the struct (again after a copy)."""
        model, data, g = self._model, self._data, self._g
        self._args = (ctypes.c_void_p(model._address), ctypes.c_void_p(data._address), ctypes.byref(g))
        self._addresses = (int(model._address), int(data._address), ctypes.addressof(g))
        fn, motion, record = _FUNCTION, _MOTION, _RECORD
        if fn is None or motion is None or record is None:
            raise RuntimeError("the compiled step is not installed")
        self._fn, self._motion, self._record = fn, motion, record

    def __getstate__(self) -> dict[str, Any]:
        """Copies and in-memory pickles (``copy.deepcopy(env)``, vector envs): the model,
        the data and the struct's bytes; the pointers are bound again on the copy."""
        return {"model": self._model, "data": self._data, "guard": bytes(self._g)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._model, self._data = state["model"], state["data"]
        self._g = _Guard.from_buffer_copy(state["guard"])
        self._generation = None
        self._addresses_of = {}
        self._bind()

    def reset(self) -> None:
        g = self._g
        g.gap_prev_cork = g.gap_prev_skirt = math.inf
        g.skip, g.since, g.near, g.fine_last, g.touching = 0, 1, 1, 0, 0
        g.ev_open[0] = g.ev_open[1] = 0.0
        self._generation = None

    def _sync(self, log: ContactLog) -> None:
        """A cleared log (a new serve): the C step forgets the contacts it had going on."""
        if log.generation != self._generation:
            self._generation = log.generation
            g = self._g
            for p in (0, 1):
                o = log.open[p]
                g.ev_open[p] = 0.0 if o is None else 1.0
                if o is not None:
                    g.ev[6 * p : 6 * p + 6] = o

    def step(self, nstep: int, log: ContactLog | None) -> None:
        if log is not None:
            self._sync(log)
        if _fast_step is not None:
            m_address, d_address, g_address = self._addresses
            changed = _fast_step(m_address, d_address, g_address, nstep, log is not None)
        else:
            changed = self._fn(*self._args, nstep, log is not None)
        if changed and log is not None:
            if changed < 0:
                _raise_mujoco_error()
            self._read(log)
        elif changed < 0:
            _raise_mujoco_error()

    def serve_phase(
        self,
        voltages: np.ndarray,
        rec_arrays: tuple[np.ndarray, ...],
        delay: np.ndarray,
        **loop: Any,
    ) -> _Motion:
        """The struct of a phase of the serve in C (``phase`` 0: ``ServeRunner._motion``'s
        loop for an open-loop profile; 1: ``_after_hit``'s), checked against its arrays:
        run it with :meth:`run_phase`, again from where it handed back. ``rec_arrays``: the
        recording's (qpos, qdot, u_cmd, u_applied); ``delay``: the drive's delay line, a ring
        (float64, at least ``n_delay`` long); ``loop``: the struct's other inputs. The arrays
        must outlive the struct (the caller holds them)."""
        qpos, qd, ucmd, uapp = rec_arrays
        address = self._address
        mo = _Motion(
            u=address(voltages, 1),
            r_qpos=address(qpos, 2),
            r_qd=address(qd, 1),
            r_ucmd=address(ucmd, 1),
            r_uapp=address(uapp, 1),
            delay=address(delay, 1),
            nu=voltages.size,
            nq=qpos.shape[1],
            logging=1,
            **loop,
        )
        n_max = mo.n_max
        if qpos.shape[1] != self._model.nq:
            raise ValueError(
                f"the recording's rows have {qpos.shape[1]} values, the model's qpos {self._model.nq}"
            )
        if not 0 <= n_max < min(qpos.shape[0], qd.shape[0]) or n_max > min(ucmd.shape[0], uapp.shape[0]):
            raise ValueError("the recording is shorter than the motion's cap")
        if not max(mo.n_delay, 1) <= delay.size or mo.n_ctrl < 1:
            raise ValueError("the drive's delay line is shorter than its delay")
        return mo

    def run_phase(self, mo: _Motion, log: ContactLog) -> None:
        """Run the phase ``mo`` (:meth:`serve_phase`) from its step until q crosses ``q_hit``
        or enters a buffer (phase 0), a contact needs Python's look, the log's rows fill, or
        the cap ``n_max``; the call's contacts are read into ``log``, and ``mo`` holds the
        loop's state, the step and the reason it handed back."""
        if not 0 <= mo.i < mo.n_max or not 0 <= mo.delay_pos < max(mo.n_delay, 1):
            raise ValueError("the motion's step or its delay line's position is out of range")
        self._sync(log)
        if _fast_phase is not None:
            m_address, d_address, g_address = self._addresses
            out = _fast_phase(m_address, d_address, g_address, ctypes.addressof(mo))
        else:
            m, d, g = self._args
            out = self._motion(m, d, g, ctypes.byref(mo))
        if out < 0:
            _raise_mujoco_error()
        if mo.changed:
            self._read(log)

    def _address(self, a: np.ndarray, ndim: int) -> int:
        """:func:`_address` of ``a``, remembered for the arrays of the last calls (a serve's
        recording and profile go in at every phase; numpy's ``ctypes.data`` costs microseconds).
        The remembered arrays are kept alive, so their ids stay theirs; a recording is never
        resized."""
        memo = self._addresses_of
        hit = memo.get(id(a))
        if hit is not None and hit[0] is a:
            return hit[1]
        if len(memo) >= 16:
            memo.clear()
        out = _address(a, ndim)
        memo[id(a)] = (a, out)
        return out

    def record_steps(
        self, arrays: tuple[np.ndarray, ...], spec: int, hv: int, first: int, last: int, step_below: int
    ) -> None:
        """For i in [first, last]: record state i into ``arrays`` = (qpos (n, nq), qdot (n,),
        states (n, nstate) of MuJoCo's state ``spec``, warning counts (n, mjNWARNING) int64),
        then step if i < step_below (no contact log: the fall's is not kept)."""
        qpos, qdot, states, counts = arrays
        if not 0 <= first <= last < min(qpos.shape[0], qdot.shape[0], states.shape[0], counts.shape[0]):
            raise ValueError("the fall's recording is shorter than its steps")
        if qpos.shape[1] != self._model.nq or states.shape[1] != mujoco.mj_stateSize(self._model, spec):
            raise ValueError("the fall's recording does not fit the model")
        if (
            counts.dtype != np.int64
            or not counts.flags.c_contiguous
            or counts.shape[1] != len(self._data.warning)
        ):
            raise ValueError("the warning counts need a C-contiguous int64 array of mjNWARNING columns")
        r = _Record(
            qpos=_address(qpos, 2),
            qdot=_address(qdot, 1),
            states=_address(states, 2),
            counts=int(counts.ctypes.data),
            **dict(nq=qpos.shape[1], hv=hv, nstate=states.shape[1], spec=int(spec)),
            **dict(first=first, last=last, step_below=step_below),
        )
        m, d, g = self._args
        if self._record(m, d, g, ctypes.byref(r)) < 0:
            _raise_mujoco_error()

    def error_selftest(self) -> None:
        """Raise a MuJoCo error inside the C code as if in a substep (for the tests): it
        comes back as mujoco.FatalError, with the model's own step restored."""
        lib = library()
        assert lib is not None
        fn = lib.badminton_twin_error_selftest
        fn.argtypes = (ctypes.c_void_p, ctypes.POINTER(_Guard))
        fn.restype = _I
        if fn(self._args[0], self._args[2]) < 0:
            _raise_mujoco_error()

    def _read(self, log: ContactLog) -> None:
        """Add the call's log to ``log``, as ShuttleStepper._note would have written it."""
        g = self._g
        if g.noted:
            log.touching = bool(g.touching)
        log.substeps_taken += g.substeps_taken
        log.coarse_contact_steps += g.coarse_contact_steps
        if g.parts & 1:
            log.parts.add("cork")
        if g.parts & 2:
            log.parts.add("skirt")
        if g.has_last:
            log.last_time_s = g.last_time
        if g.has_first and log.first is None:
            log.first = self._first()
        if g.closed_lost:
            raise RuntimeError(f"the C step ended more than {_MAX_CLOSED} contacts in one call")
        n = g.n_closed
        if n:
            rows, closed = g.closed[: 7 * n], log.closed  # one list of the rows (a slice of ctypes')
            for r in range(0, 7 * n, 7):
                closed.append(
                    ContactEvent(
                        PARTS[int(rows[r])], rows[r + 1], rows[r + 2], (rows[r + 4], rows[r + 5], rows[r + 6])
                    )
                )
        ev, is_open = g.ev[:], g.ev_open[:]
        log.open = [ev[:6] if is_open[0] else None, ev[6:] if is_open[1] else None]

    def _first(self) -> RacketContact:
        g = self._g
        return RacketContact(
            time_s=g.first_time,
            point_m=np.array(g.first_point[:]),
            part="cork" if g.first_part == 0 else "skirt",
            sweet_spot_m=np.array(g.first_sweet[:]),
            racket_speed_m_s=g.first_speed,
        )
