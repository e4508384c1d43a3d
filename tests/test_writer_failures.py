"""Every class of writer fails visibly: a file that cannot be written completely (the kernel
refuses the write) ends the command with one line and exit 2, and leaves neither the file nor
a temporary file behind.

The failure is real: the command runs in a child process whose file-size limit
(RLIMIT_FSIZE) is below the file's size, so the kernel fails the write with EFBIG, as a full
disk fails it with ENOSPC (Python ignores SIGXFSZ; ffmpeg, a grandchild, is killed by it). The
video writer (ffmpeg through imageio) has its own /dev/full tests in tests/test_video.py and
tests/test_compare.py. Every writer goes through ``badminton_twin.atomic`` (temp file, fsync,
rename; docs/files_and_safety_checks.md lists them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

resource = pytest.importorskip("resource", reason="RLIMIT_FSIZE is POSIX")

LIMIT = 4096  #: bytes: smaller than every file below
#: A double integrator with the twin's acceleration per volt (a model file plan reads).
DOUBLE_INTEGRATOR = {"A": [[0, 1], [0, 0]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}


def _limited(cwd: Path, argv: list[str], limit: int = LIMIT) -> tuple[int, list[str]]:
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    r = subprocess.run(
        argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300, preexec_fn=cap, check=False
    )
    return r.returncode, [ln for ln in r.stderr.splitlines() if ln.strip()]


def _everything(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


CLI = [sys.executable, "-m", "badminton_twin.cli"]
CASES = {  # writer class: a command whose output goes through it
    "json (atomic_open)": ([*CLI, "plan", "--model", "m.json", "--out", "p.json"], "p.json"),
    "csv (csv module, numpy.savetxt)": ([*CLI, "excite", "--experiment", "frf", "--out", "e.csv"], "e.csv"),
    "rerun recording (.rrd, in memory, then written)": ([*CLI, "serve", "--rrd", "s.rrd"], "s.rrd"),
    "numpy savez (checkpoint.npz)": ([*CLI, "train", "--episodes", "2", "--out", "t", "--no-progress"], "t"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_command_whose_file_cannot_be_written_exits_2_and_leaves_nothing(case, tmp_path) -> None:
    argv, name = CASES[case]
    (tmp_path / "m.json").write_text(json.dumps(DOUBLE_INTEGRATOR))  # plan's model (an input)
    rc, err = _limited(tmp_path, argv)
    assert rc == 2, err
    assert len(err) == 1, err
    assert err[0].startswith("badminton: error: File too large"), err
    assert name in err[0]
    assert _everything(tmp_path) == ["m.json"]  # no file, no temporary file, no half-made folder


LIBRARY_WRITERS = {  # the writers whose library writes into a file object we hand it
    "matplotlib savefig (save_figure)": (
        "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt\n"
        "from badminton_twin.atomic import save_figure\n"
        "fig, ax = plt.subplots(); ax.plot(range(100)); save_figure(fig, 'f.png', dpi=100)\n"
    ),
    "pyarrow parquet (study rows)": (
        "from badminton_twin.study.store import write_rows\n"
        "rows = [{'controller': 'bangbang', 'error': 'x' * 50} for i in range(200)]\n"
        "write_rows(__import__('pathlib').Path('serves.parquet'), rows)\n"
    ),
}


@pytest.mark.parametrize("case", list(LIBRARY_WRITERS))
def test_a_library_writer_raises_and_leaves_nothing(case, tmp_path) -> None:
    rc, err = _limited(tmp_path, [sys.executable, "-c", LIBRARY_WRITERS[case]])
    assert rc == 1
    assert err[-1].startswith("OSError: [Errno 27] File too large"), err
    assert _everything(tmp_path) == []
