"""The compiled parts of the package: the shuttle's aerodynamics as a MuJoCo plugin, the
MPC's remaining problem, and the calibration's replay loop.

Everything else is in ``pyproject.toml``. The plugin (``twin/step/plugin.c``) is built
against the headers and library of the ``mujoco`` package in the build environment; it is
optional: where it cannot be built (no C compiler, a platform whose MuJoCo library is named
differently), the package installs without it and the twin applies the same force law from
Python (``badminton_twin.twin.step.plugin``). The MPC's solve (``control/mpc_solve.c``)
needs only Python's headers; it is optional too (without it the MPC solves with numpy,
``badminton_twin.control.mpc_solver``). The replay loop (``twin/step/replay_loop.c``) links MuJoCo
as the plugin does and is optional as well (without it the loop runs in Python,
``badminton_twin.twin.replay``).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildMujocoPlugin(build_ext):
    """Points the plugin at the build environment's MuJoCo (imported only when building)."""

    def build_extensions(self) -> None:
        import mujoco

        root = Path(mujoco.__file__).resolve().parent
        library = f"libmujoco.so.{mujoco.__version__}"
        aero = [ext for ext in self.extensions if ext.name.endswith(("_shuttle_aero", "_replay_loop"))]
        if sys.platform.startswith("linux") and (root / library).is_file():
            for ext in aero:
                ext.include_dirs.append(str(root / "include"))
                ext.library_dirs.append(str(root))
                ext.extra_link_args.append(f"-l:{library}")
        else:  # optional: a warning, and the pure-Python force law
            self.extensions = [ext for ext in self.extensions if ext not in aero]
            warnings.warn(
                f"no {library} in {root}: the aerodynamics plugin and the replay loop are not built",
                stacklevel=1,
            )
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "badminton_twin.twin.step._shuttle_aero",
            sources=[
                "twin/step/plugin.c",
                "twin/step/stepper.c",
                "twin/step/serve_loops.c",
                "twin/step/flight_loop.c",
            ],
            depends=["twin/step/stepper.h"],
            # no FMA contraction: the C guard decides as twin/step/stepper.py does, to the last bit
            extra_compile_args=["-O2", "-std=c11", "-ffp-contract=off"],
            optional=True,
        ),
        Extension(
            "badminton_twin.twin.step._replay_loop",
            sources=["twin/step/replay_loop.c"],
            # no FMA contraction: the loop's arithmetic is the Python loop's, to the last bit
            extra_compile_args=["-O2", "-std=c11", "-ffp-contract=off"],
            optional=True,
        ),
        Extension(
            "badminton_twin.control._mpc_solve",
            sources=["control/mpc_module.c", "control/mpc_solve.c", "control/mpc_filter.c"],
            depends=["control/mpc_native.h"],
            # the sums in a fixed order, no FMA: the same inputs on every build (to round-off of numpy's)
            extra_compile_args=["-O2", "-std=c11", "-ffp-contract=off"],
            optional=True,
        ),
    ],
    cmdclass={"build_ext": BuildMujocoPlugin},
)
