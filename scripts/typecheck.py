"""Run mypy (strict, as configured in pyproject.toml) over the core layers.

The repository keeps its top-level folders (``twin/``, ``control/``, ``learn/``,
``badminton/``) while the installed package is ``badminton_twin`` (a setuptools
``package-dir`` mapping), which mypy cannot follow from the source tree. This script lays
the mapping out as a tree of symbolic links in a temporary folder and checks the packages
from there, so it works the same on an editable install, a plain install and in CI:

    python scripts/typecheck.py            # the strict core: twin, control, learn
    python scripts/typecheck.py --all      # the edge too (not strict-clean yet)

Exit status: mypy's (0 clean, 1 type errors, 2 usage).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = ("badminton_twin.twin", "badminton_twin.control", "badminton_twin.learn")


def shadow_tree(dest: Path) -> Path:
    """``dest/badminton_twin``: links to the edge's files and to the layer folders."""
    pkg = dest / "badminton_twin"
    pkg.mkdir()
    for entry in (ROOT / "badminton").iterdir():
        if entry.name != "__pycache__":
            (pkg / entry.name).symlink_to(entry)
    for layer in ("twin", "control", "learn"):
        (pkg / layer).symlink_to(ROOT / layer)
    return dest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="check the edge package too")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="badminton-mypy-") as tmp:
        shadow_tree(Path(tmp))
        targets = ["badminton_twin"] if args.all else list(CORE)
        cmd = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml")]
        for t in targets:
            cmd += ["-p", t]
        env = dict(os.environ, MYPYPATH=tmp)
        return subprocess.run(cmd, cwd=tmp, env=env, check=False).returncode


if __name__ == "__main__":
    sys.exit(main())
