"""Every learner of ``badminton train`` as one row: its name (``--algo``), its config dataclass
(whose fields are its hyperparameter flags, their help the fields' ``#:`` docs and defaults,
read without importing the learner) and its default environment.

A new hyperparameter is one field of the learner's config dataclass; a new learner is one row
here (and its training loop in :mod:`badminton_twin.training`). Flags keep the spelling of the
field (``popsize`` -> ``--popsize``) unless :attr:`Learner.flags` says otherwise
(``lambda_`` -> ``--lambda``); a field shared by several learners is one flag. Standard library
only (``badminton --help`` reads it).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from badminton_twin.config_fields import config_fields

DEFAULT_ENV = "badminton_twin.twin:BadmintonHit-v0"
MIN_TIME_ENV = "badminton_twin.twin:BadmintonHitMinTime-v0"


@dataclass(frozen=True)
class Learner:
    name: str  #: ``--algo NAME``
    config: str  #: its hyperparameters' dataclass, ``"module:Class"``
    default_env: str  #: the environment it trains on when ``--env`` is not given
    flags: Mapping[str, str] = field(default_factory=dict)  #: field -> flag, when not ``--the-name``
    hidden: tuple[str, ...] = ()  #: fields that are no flags


_SHARED_FLAGS = {"lambda_": "--lambda", "epsilon_rad": "--epsilon"}
_HIDDEN = ("max_episode_steps",)

LEARNERS: dict[str, Learner] = {
    "mnac": Learner(
        "mnac", "badminton_twin.learn.mnac:MNACConfig", DEFAULT_ENV, _SHARED_FLAGS, (*_HIDDEN, "reset_trace")
    ),
    "enac": Learner("enac", "badminton_twin.learn.enac:ENACConfig", DEFAULT_ENV, _SHARED_FLAGS, _HIDDEN),
    "switching": Learner(
        "switching",
        "badminton_twin.learn.switching_config:SwitchingConfig",
        MIN_TIME_ENV,
        {
            "initial_accel_rad_s2": "--initial-accel",
            "initial_velocity_rad_s": "--initial-velocity",
            "initial_gain_per_rad_s": "--initial-gain",
            "velocity_noise_rad_s": "--velocity-noise",
        },
        (*_HIDDEN, "angle_index", "velocity_index"),
    ),
}
ALGORITHMS = tuple(LEARNERS)
#: The environment of each algorithm when none is given.
DEFAULT_ENVS = {name: row.default_env for name, row in LEARNERS.items()}


@dataclass(frozen=True)
class Hyperparameter:
    """One flag: the config field it sets, in the learners that take it."""

    flag: str
    name: str  #: the config field
    annotation: str
    default: str
    doc: str
    learners: tuple[str, ...]


def hyperparameters() -> dict[str, Hyperparameter]:
    """Every hyperparameter flag, by field name, in the order of the learners' fields."""
    out: dict[str, Hyperparameter] = {}
    for row in LEARNERS.values():
        for name, f in config_fields(row.config).items():
            if name in row.hidden:
                continue
            flag = row.flags.get(name, "--" + name.replace("_", "-"))
            if name in out:
                h = out[name]
                out[name] = Hyperparameter(
                    h.flag, name, h.annotation, h.default, h.doc or f.doc, (*h.learners, row.name)
                )
            else:
                out[name] = Hyperparameter(flag, name, f.annotation, f.default_text, f.doc, (row.name,))
    return out


def add_hyperparameter_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per hyperparameter, grouped by the learners that take it, help from the ``#:`` docs."""
    groups: dict[tuple[str, ...], Any] = {}
    for h in hyperparameters().values():
        if h.learners not in groups:
            who = " and ".join(h.learners) if len(h.learners) < len(LEARNERS) else "every learner"
            groups[h.learners] = parser.add_argument_group(f"hyperparameters of {who} (--algo)")
        default = (
            f" (default {h.default})" if h.default not in ("", "None") and "default" not in h.doc else ""
        )
        groups[h.learners].add_argument(
            h.flag,
            dest=f"hp_{h.name}",
            default=None,
            help=f"{h.doc or h.name}{default}",
            metavar=h.flag[2:].upper().replace("-", "_"),
        )


def parse_value(flag: str, annotation: str, raw: str) -> Any:
    """A flag's text as the field's type; ValueError naming the flag."""
    try:
        if annotation.startswith("tuple[int"):  # an RBF grid: 9x17
            parts = tuple(int(s) for s in raw.lower().replace(",", "x").split("x"))
            if not parts or any(n < 2 for n in parts):
                raise ValueError
            return parts
        if annotation.startswith("tuple[tuple[float"):  # triples: 0.18,0,0.4;0.18,0.1,0.4 (or empty)
            groups = tuple(tuple(float(v) for v in g.split(",")) for g in raw.split(";") if g.strip())
            if not all(math.isfinite(v) for g in groups for v in g):
                raise ValueError
            return groups
        if annotation.startswith("tuple[float"):  # a corner of the feature box: comma separated
            vals = tuple(float(s) for s in raw.split(","))
            if not all(math.isfinite(v) for v in vals):
                raise ValueError
            return vals
        if annotation == "bool":
            low = raw.strip().lower()
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return low in ("true", "1", "yes")
        if annotation == "float":
            v = float(raw)
            if not math.isfinite(v):
                raise ValueError
            return v
        return int(raw) if annotation == "int" else raw
    except ValueError:
        raise ValueError(f"{flag}: bad value {raw!r}") from None


def given_hyperparameters(args: argparse.Namespace) -> dict[str, Any]:
    """The hyperparameters given on the command line for ``args.algo``, as config fields;
    ValueError for a flag of another learner or a bad value."""
    out = {}
    for h in hyperparameters().values():
        raw = getattr(args, f"hp_{h.name}", None)
        if raw is None:
            continue
        if args.algo not in h.learners:
            raise ValueError(f"{h.flag} does not apply to --algo {args.algo}")
        out[h.name] = parse_value(h.flag, h.annotation, raw)
    return out


def import_cma() -> None:
    """Import pycma (the switching learner's CMA-ES) without scipy.stats.

    pycma imports scipy.stats at its own import only for ``kendalltau``, which only its
    surrogate models (lq-CMA-ES, ``cma.fitness_models``) use, and falls back to its own
    Kendall tau where scipy.stats cannot be imported. The switching learner asks and tells a
    plain ``CMAEvolutionStrategy``; importing scipy.stats costs about 0.6 CPU-s, a third of
    ``compare --quick``'s switching learner (docs/speed.md). A scipy.stats imported already
    stays in use, and any later ``import scipy.stats`` works as usual."""
    import importlib
    import sys

    block = "cma" not in sys.modules and "scipy.stats" not in sys.modules
    if block:
        sys.modules["scipy.stats"] = None  # type: ignore[assignment]  # (ImportError: pycma's fallback)
    try:
        importlib.import_module("cma")
    finally:
        if block and sys.modules.get("scipy.stats", 0) is None:
            del sys.modules["scipy.stats"]
