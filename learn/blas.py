"""Run with one OpenBLAS thread: the critic's systems (~300 x 300) are 3-5x slower when two
OpenBLAS threads contend on a 2-core machine, and the benchmark target is one core.

``OPENBLAS_NUM_THREADS=1`` only works before numpy is imported; this sets the thread count
of the already loaded OpenBLAS libraries of numpy and scipy through their C API, and
restores it afterwards. A no-op where those libraries or symbols are not found.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_SYMBOLS = (  # (set, get) pairs of the OpenBLAS builds numpy and scipy wheels ship
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


def _libraries() -> list[tuple[Any, Any]]:  # (set, get) ctypes functions
    import numpy
    import scipy

    found = []
    for pkg in (numpy, scipy):
        libdir = Path(str(pkg.__file__)).parent.parent / f"{pkg.__name__}.libs"
        for path in sorted(libdir.glob("*openblas*.so*")):
            try:
                lib = ctypes.CDLL(str(path))  # a path-like name needs Python 3.12
            except OSError:
                continue
            for set_name, get_name in _SYMBOLS:
                if hasattr(lib, set_name) and hasattr(lib, get_name):
                    found.append((getattr(lib, set_name), getattr(lib, get_name)))
                    break
    return found


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Within the block, numpy's and scipy's OpenBLAS use one thread."""
    libs = []
    try:
        libs = _libraries()
    except Exception:  # pragma: no cover - best effort only
        libs = []
    saved = []
    for set_fn, get_fn in libs:
        saved.append((set_fn, int(get_fn())))
        set_fn(1)
    try:
        yield
    finally:
        for set_fn, n in saved:
            set_fn(n)
