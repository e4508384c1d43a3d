"""Which backend steps the twin: the rule, in one place (``docs/stepping.md``).

The serve scene's physics step (:meth:`ShuttleStepper.step
<badminton_twin.twin.step.stepper.ShuttleStepper.step>`) has two backends, the same
decisions from the same arithmetic: ``"python"`` (``twin/step/stepper.py``, the reference)
and ``"c"`` (``twin/step/stepper.c``, through :mod:`.native`). A stepper takes, in this
order:

1. the backend its caller asks for (``Twin(step=...)``, ``ShuttleStepper(step=...)``);
2. else the environment's ``BADMINTON_TWIN_STEP`` (``c`` or ``python``);
3. else (unset or empty) the automatic choice: ``"c"`` where the compiled library is
   installed and fits this MuJoCo, the model carries the compiled aerodynamics and its
   integrator is of Euler's kind; ``"python"`` otherwise.

Asking for ``"c"`` where it cannot run is a :class:`TwinError` that names the fix.
``BADMINTON_TWIN_STEP=python`` also keeps the compiled library from loading
(:func:`library_allowed`, read by :func:`.plugin.library`): no aerodynamics plugin, the
force law from Python -- exactly what an install without the library runs.
``BADMINTON_TWIN_REQUIRE_NATIVE=1`` (CI) keeps its meaning: the library must be installed
(``tests/test_native.py`` fails instead of skipping).

Whether a serve's motion phase runs in C as well is decided beside the C loop
(:func:`.serve_loops.motion_runs_in_c`); it needs the C step. The calibration's replay loop
(``twin/step/replay_loop.c``, :mod:`badminton_twin.twin.replay`) follows the same switch:
:func:`choose_replay`.
"""

from __future__ import annotations

import os
from typing import Literal

from badminton_twin.twin.errors import TwinError

__all__ = [
    "BACKENDS",
    "STEP_ENV",
    "StepBackend",
    "choose_replay",
    "choose_step",
    "library_allowed",
    "requested_step",
]

#: The environment switch of the step's backend.
STEP_ENV = "BADMINTON_TWIN_STEP"
StepBackend = Literal["c", "python"]
BACKENDS: tuple[StepBackend, ...] = ("c", "python")
#: What to do where the C step was asked for and the library is missing.
_FIX = "reinstall badminton-twin with a C compiler (pip install -e .), or unset " + STEP_ENV


def _raw() -> str:
    return os.environ.get(STEP_ENV, "").strip().lower()


def requested_step() -> StepBackend | None:
    """The backend ``BADMINTON_TWIN_STEP`` asks for; None where it is unset or empty."""
    raw = _raw()
    if not raw:
        return None
    if raw not in BACKENDS:
        raise TwinError(f"{STEP_ENV}={raw!r}: expected 'c' or 'python' (or unset: automatic)")
    return raw


def library_allowed() -> bool:
    """False under ``BADMINTON_TWIN_STEP=python``: the compiled library is not loaded."""
    return _raw() != "python"


def choose_step(
    asked: StepBackend | None, *, library: bool, compiled_aero: bool, euler_type: bool
) -> StepBackend:
    """The backend of one stepper by the rule above. ``library``: the compiled step is
    installed and fits; ``compiled_aero``: the model carries the aerodynamics plugin;
    ``euler_type``: its integrator is Euler, implicit or implicitfast."""
    if asked is not None and asked not in BACKENDS:
        raise TwinError(f"step backend {asked!r}: expected 'c' or 'python'")
    wanted = asked if asked is not None else requested_step()
    possible = library and compiled_aero and euler_type
    if wanted == "c" and not possible:
        where = f"{STEP_ENV}=c" if asked is None else "step='c'"
        if not library:
            raise TwinError(f"{where}: the compiled step is not installed: {_FIX}")
        why = "carries no compiled aerodynamics" if not compiled_aero else "has no Euler-type integrator"
        raise TwinError(f"{where}: the C step cannot run this model (it {why}): use 'python'")
    if wanted is not None:
        return wanted
    return "c" if possible else "python"


def choose_replay(compiled: bool) -> StepBackend:
    """The backend of the calibration's replay loop (:mod:`badminton_twin.twin.replay`): what
    ``BADMINTON_TWIN_STEP`` asks for, else ``"c"`` where its compiled loop is installed
    (``compiled``: ``twin/step/replay_loop.c`` imports and fits this MuJoCo)."""
    wanted = requested_step()
    if wanted == "c" and not compiled:
        raise TwinError(f"{STEP_ENV}=c: the compiled replay loop is not installed: {_FIX}")
    if wanted is not None:
        return wanted
    return "c" if compiled else "python"
