"""The dask distributed backend on a real local cluster gives the same rows as the local one."""

from __future__ import annotations

from pathlib import Path

import pytest

from badminton_twin.study import load_study, read_rows, run_study

distributed = pytest.importorskip("distributed")

STUDY = """
name = "d"
sampling = "grid"
seed = 3
chunk_size = 3
controllers = ["bangbang"]
[parameters]
drive_gain_scale = { min = 0.95, max = 1.05, num = 3 }
release_offset_y_m = { values = [-0.003, 0.0, 0.003] }
"""


def test_dask_backend_matches_local(tmp_path: Path) -> None:
    p = tmp_path / "d.toml"
    p.write_text(STUDY)
    spec = load_study(p)
    local = run_study(spec, tmp_path / "local", workers=1, progress=False, figures=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        res = run_study(
            spec,
            tmp_path / "dask",
            backend="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
            figures=False,
        )
    assert res.n_run == 9
    assert read_rows(res.rows_path) == read_rows(local.rows_path)
