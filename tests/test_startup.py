"""Start-up: a command imports what it uses, not every package the project can use.

Each check runs the command in a fresh interpreter (``python -c``, the ``badminton`` entry
point's ``main``) and reads ``sys.modules`` after it finished: a heavy package imported at the
top of some module on the command's path (or by a package ``__init__`` that imports all of
its submodules) shows up there, and the test fails naming it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

#: Packages none of ``--help``, ``serve``, ``plan`` (with a cached model) needs; each costs
#: 0.1-1 s to import (cvxpy also probes its solvers).
HEAVY = (
    "cvxpy",
    "matplotlib",
    "rerun",
    "cma",
    "dask",
    "distributed",
    "torch",
    "scipy.signal",
    "scipy.stats",
    "pydantic",  # the study file's schema (study/file_model.py): only `badminton study` needs it
)

_PROBE = """
import json, sys
from badminton_twin.cli import main
code = main({argv!r})
print(json.dumps({{"code": code, "heavy": [m for m in {heavy!r} if m in sys.modules]}}))
"""


def _loaded_after(argv: list[str], cwd: Path) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(argv=argv, heavy=HEAVY)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], ["serve"], ["serve", "--json"]], ids=" ".join)
def test_command_imports_no_heavy_package(argv: list[str], tmp_path: Path) -> None:
    res = _loaded_after(argv, tmp_path)
    assert res["code"] in (0, 1), res  # the default serve is scored (it may be a fault: exit 1)
    assert res["heavy"] == [], f"`badminton {' '.join(argv)}` imported {res['heavy']}"


def test_identify_and_plan_import_what_they_use(tmp_path: Path) -> None:
    """``identify`` needs none of them (its Welch spectra and realizations are numpy's:
    control/signal_lite.py, not scipy.signal, which imports scipy.stats too); ``plan`` on
    that model neither (its default solver is not cvxpy)."""
    model = tmp_path / "model.json"
    res = _loaded_after(["identify", "--out", str(model)], tmp_path)
    assert res["code"] == 0, res
    assert res["heavy"] == [], f"`badminton identify` imported {res['heavy']}"
    res = _loaded_after(["plan", "--model", str(model), "--out", str(tmp_path / "plan.json")], tmp_path)
    assert res["code"] == 0, res
    assert res["heavy"] == [], f"`badminton plan --model` imported {res['heavy']}"


def test_an_option_that_needs_a_package_imports_it(tmp_path: Path) -> None:
    """The probe sees a heavy import when there is one: ``--rrd`` records with rerun."""
    res = _loaded_after(["serve", "--rrd", str(tmp_path / "serve.rrd")], tmp_path)
    assert res["heavy"] == ["rerun"], res
    assert (tmp_path / "serve.rrd").stat().st_size > 0


def test_cma_is_imported_without_scipy_stats() -> None:
    """The switching learner's CMA-ES (pycma) without scipy.stats, which pycma imports only
    for its surrogate models' Kendall tau (badminton/learners.py); scipy.stats still
    imports afterwards, and pycma's strategy runs."""
    probe = (
        "import json, sys\n"
        "from badminton_twin.learners import import_cma\n"
        "import_cma()\n"
        "loaded = {m: m in sys.modules for m in ('cma', 'scipy.stats')}\n"
        "import cma\n"
        "es = cma.CMAEvolutionStrategy([1.0, -1.0], 0.5, {'verbose': -9, 'seed': 1})\n"
        "es.optimize(lambda x: float(sum(v * v for v in x)), iterations=60)\n"
        "import scipy.stats\n"
        "print(json.dumps({**loaded, 'best': es.result.fbest, 'tau': scipy.stats.kendalltau([1, 2, 3], [1, 2, 3])[0]}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["cma"] is True
    assert res["scipy.stats"] is False
    assert res["best"] < 1e-6  # the sphere's minimum, 0
    assert res["tau"] == 1.0


def test_lazy_packages_keep_their_names() -> None:
    """``from badminton_twin.control import X`` works for every name the package lists, and
    an unknown name is an AttributeError (not a silent None)."""
    import badminton_twin.control as control
    import badminton_twin.learn as learn
    import badminton_twin.study as study

    for pkg in (control, learn, study):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, name
        with pytest.raises(AttributeError):
            _ = pkg.no_such_name
