"""Studies: strict study files, seeded sampling, resume, crash recording, output files, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.study import (
    RunContext,
    StudyError,
    load_study,
    make_jobs,
    parse_study,
    read_parts,
    read_rows,
    run_jobs,
    run_study,
    scenarios,
)

SMALL = """
name = "t"
sampling = "random"
serves = 12
seed = 5
chunk_size = 4
controllers = ["bangbang"]
[parameters]
racket_inertia_scale = { min = 0.9, max = 1.1 }
start_delay_s = { mean = 0.0, std = 0.005 }
drive_delay_s = { values = [0.0, 0.001] }
angle_noise_std_rad = 0.0005
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _parse(text: str, tmp_path: Path):
    import tomllib

    return parse_study(tomllib.loads(text), tmp_path, text)


# ---------------------------------------------------------------- strict study files
@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (("seed = 5", "seed = 5\ncolour = 3"), "colour"),  # unknown top-level key
        (("[parameters]", "[parameters]\nracket_mass_scale = 1.1"), "parameters.racket_mass_scale"),
        (("serves = 12", 'serves = "12"'), "serves"),  # wrong type
        (("serves = 12", "serves = 0"), "serves"),
        (
            ("{ min = 0.9, max = 1.1 }", "{ min = 1.1, max = 0.9 }"),
            "parameters.racket_inertia_scale",
        ),  # min > max
        (
            ("{ min = 0.9, max = 1.1 }", "{ min = -0.1, max = 1.1 }"),
            "parameters.racket_inertia_scale.min",
        ),  # scale <= 0
        (("{ min = 0.9, max = 1.1 }", "{ min = 0.9, maxi = 1.1 }"), "parameters.racket_inertia_scale.maxi"),
        (("{ mean = 0.0, std = 0.005 }", "{ mean = 0.0, std = -1.0 }"), "parameters.start_delay_s.std"),
        (
            ("values = [0.0, 0.001]", "values = [0.0, -0.001]"),
            "parameters.drive_delay_s.values[1]",
        ),  # negative delay
        (("angle_noise_std_rad = 0.0005", 'angle_noise_std_rad = "small"'), "parameters.angle_noise_std_rad"),
        (('controllers = ["bangbang"]', 'controllers = ["pid"]'), "controllers[0].kind"),
        (('controllers = ["bangbang"]', 'controllers = [{ kind = "policy" }]'), "controllers[0].file"),
        (('sampling = "random"', 'sampling = "sobol"'), "sampling"),
        (
            (
                "angle_noise_std_rad = 0.0005",
                "angle_noise_std_rad = 0.0005\n[tolerances]\nmax_contact_offset_m = -0.01",
            ),
            "tolerances.max_contact_offset_m",
        ),
        (
            ("angle_noise_std_rad = 0.0005", 'angle_noise_std_rad = 0.0005\n[output]\nformat = "xlsx"'),
            "output.format",
        ),
        (
            (
                "angle_noise_std_rad = 0.0005",
                'angle_noise_std_rad = 0.0005\n[output]\nplot_x = "drive_gain_scale"',
            ),
            "output.plot_x",
        ),
    ],
)
def test_bad_study_file_names_the_key(tmp_path: Path, edit: tuple[str, str], key: str) -> None:
    text = SMALL.replace(*edit, 1)
    assert text != SMALL
    with pytest.raises(StudyError) as exc:
        _parse(text, tmp_path)
    assert str(exc.value).startswith(key), str(exc.value)


def test_grid_needs_num_and_refuses_serves(tmp_path: Path) -> None:
    base = 'name = "g"\nsampling = "grid"\ncontrollers = ["bangbang"]\n'
    with pytest.raises(StudyError, match=r"^parameters.drive_gain_scale.num"):
        _parse(base + "[parameters]\ndrive_gain_scale = { min = 0.9, max = 1.1 }\n", tmp_path)
    with pytest.raises(StudyError, match=r"^serves"):
        _parse(base.replace('"grid"\n', '"grid"\nserves = 3\n'), tmp_path)
    spec = _parse(
        base + "repeats = 2\n[parameters]\ndrive_gain_scale = { min = 0.9, max = 1.1, num = 3 }\n"
        "velocity_estimator = { values = ['ideal', 'backward_difference'] }\n",
        tmp_path,
    )
    assert spec.n_serves == 3 * 2 * 2
    sc = scenarios(spec)
    assert [s["drive_gain_scale"] for s in sc[::4]] == pytest.approx([0.9, 1.0, 1.1])


def test_cli_refuses_bad_file_before_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, SMALL.replace("seed = 5", "seed = 5\ncolour = 3"))
    out = tmp_path / "out"
    assert main(["study", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "colour" in err[0]
    assert "Traceback" not in err[0]
    assert not out.exists()
    assert main(["study", str(tmp_path / "missing.toml")]) == 2
    p.write_text("name = [unclosed")
    assert main(["study", str(p)]) == 2


# ---------------------------------------------------------------- sampling
def test_sampling_reproducible_and_independent_of_count(tmp_path: Path) -> None:
    a = scenarios(_parse(SMALL, tmp_path))
    b = scenarios(_parse(SMALL, tmp_path))
    assert a == b
    more = scenarios(_parse(SMALL.replace("serves = 12", "serves = 30"), tmp_path))
    assert more[:12] == a  # scenario i depends only on (seed, i)
    other = scenarios(_parse(SMALL.replace("seed = 5", "seed = 6"), tmp_path))
    assert [s["racket_inertia_scale"] for s in other] != [s["racket_inertia_scale"] for s in a]
    vals = np.array([s["racket_inertia_scale"] for s in more])
    assert vals.min() >= 0.9
    assert vals.max() <= 1.1
    assert len(set(vals)) == 30
    assert {s["drive_delay_s"] for s in more} == {0.0, 0.001}


def test_rows_do_not_depend_on_worker_count(tmp_path: Path) -> None:
    spec = _parse(SMALL, tmp_path)
    ctx = RunContext(spec.controllers, spec.task, spec.tolerances)
    jobs = make_jobs(spec)
    one = run_jobs(ctx, jobs, workers=1, chunk_size=5, progress=False)
    two = run_jobs(ctx, jobs, workers=2, chunk_size=3, progress=False)
    assert one == two
    assert [r["serve_id"] for r in one] == [f"{i}:bangbang" for i in range(12)]
    assert all(r["status"] == "ok" for r in one)
    # the parameters acted: different inertia, different hit
    assert len({r["hit_velocity_rad_s"] for r in one}) == 12


# ---------------------------------------------------------------- resume
COUNT = {"serves": 0}


class _Counting:
    """The bang-bang profile, counting the serves it runs (in this process)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.name = "counted"
        self.motion_time_s = inner.motion_time_s
        self.control_dt_s = inner.control_dt_s

    def reset(self) -> None:
        COUNT["serves"] += 1

    def voltage(self, k: int, q: float, qdot: float) -> float:
        return self.inner.voltage(k, q, qdot)


def make_counting(twin, task):
    from badminton_twin.controllers import build_controller

    return _Counting(build_controller("bangbang", twin, task))


def test_resume_skips_finished_serves(tmp_path: Path) -> None:
    spec = load_study(_write(tmp_path, SMALL))
    fac = {"bangbang": make_counting}
    COUNT["serves"] = 0
    part = run_study(spec, tmp_path / "o", workers=1, progress=False, factories=fac, max_chunks=2)
    assert (part.n_run, part.n_skipped) == (8, 0)
    assert COUNT["serves"] == 8
    assert not part.rows_path.exists()  # not finished: no combined file yet
    assert sorted(read_parts(tmp_path / "o")) == [0, 1]
    with pytest.raises(StudyError, match="--resume"):
        run_study(spec, tmp_path / "o", workers=1, progress=False)
    COUNT["serves"] = 0
    rest = run_study(spec, tmp_path / "o", workers=1, progress=False, factories=fac, resume=True)
    assert (rest.n_run, rest.n_skipped) == (4, 8)
    assert COUNT["serves"] == 4  # only the unfinished chunk was served
    COUNT["serves"] = 0
    again = run_study(spec, tmp_path / "o", workers=1, progress=False, factories=fac, resume=True)
    assert (again.n_run, again.n_skipped, COUNT["serves"]) == (0, 12, 0)
    fresh = run_study(spec, tmp_path / "fresh", workers=1, progress=False, figures=False)
    assert read_rows(rest.rows_path) == read_rows(fresh.rows_path)
    # a comment or description does not change the study; a different seed does
    commented = load_study(
        _write(
            tmp_path, "# a note\n" + SMALL.replace('name = "t"', 'name = "t"\ndescription = "x"'), "c.toml"
        )
    )
    assert (
        run_study(commented, tmp_path / "o", workers=1, progress=False, resume=True, figures=False).n_run == 0
    )
    other = load_study(_write(tmp_path, SMALL.replace("seed = 5", "seed = 7"), "other.toml"))
    with pytest.raises(StudyError, match="different study"):
        run_study(other, tmp_path / "o", workers=1, progress=False, resume=True)


# ---------------------------------------------------------------- crashes
class _Bad:
    def __init__(self, mode: str) -> None:
        self.name, self.mode = mode, mode
        self.motion_time_s, self.control_dt_s = 0.21, 0.001

    def reset(self) -> None:
        pass

    def voltage(self, k: int, q: float, qdot: float) -> float:
        if k == 50:
            if self.mode == "raises":
                raise RuntimeError("controller fell over")
            return math.nan
        return 0.2


def make_raiser(twin, task):
    return _Bad("raises")


def make_nan(twin, task):
    return _Bad("nan")


def test_crashing_serves_are_recorded_and_the_study_goes_on(tmp_path: Path) -> None:
    text = SMALL.replace(
        'controllers = ["bangbang"]',
        'controllers = [{ kind = "bangbang", name = "raises" }, "bangbang",\n'
        '  { kind = "bangbang", name = "nan" }]',
    )
    spec = load_study(_write(tmp_path, text))
    res = run_study(
        spec, tmp_path / "o", workers=2, progress=False, factories={"raises": make_raiser, "nan": make_nan}
    )
    rows = read_rows(res.rows_path)
    assert len(rows) == 36
    by = {c: [r for r in rows if r["controller"] == c] for c in ("raises", "bangbang", "nan")}
    assert all(r["status"] == "crash" and "fell over" in r["error"] for r in by["raises"])
    assert all(r["status"] == "error" and "non-finite" in r["error"] for r in by["nan"])
    assert all(r["status"] == "ok" and r["motion_time_s"] > 0 for r in by["bangbang"])
    assert not any(r["success"] for r in by["raises"] + by["nan"])
    # crashed rows still carry every parameter
    assert all(r["racket_inertia_scale"] is not None for r in by["raises"])


def test_unbuildable_controller_refused_before_running(tmp_path: Path) -> None:
    def broken(twin, task):
        raise RuntimeError("no such plan")

    spec = load_study(_write(tmp_path, SMALL))
    with pytest.raises(StudyError, match="controller bangbang"):
        run_study(spec, tmp_path / "o", workers=1, progress=False, factories={"bangbang": broken})
    assert not (tmp_path / "o" / "parts").exists()


# ---------------------------------------------------------------- output and CLI
def test_cli_runs_resumes_and_writes_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(
        tmp_path,
        SMALL.replace(
            "angle_noise_std_rad = 0.0005",
            'angle_noise_std_rad = 0.0005\n[output]\nplot_x = "racket_inertia_scale"',
        ),
    )
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--workers", "1", "--no-progress", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["n_serves"], s["n_run"]) == (12, 12)
    for f in s["figures"]:
        assert Path(f).stat().st_size > 10_000
    assert main(["study", str(p), "--out", str(out), "--no-progress"]) == 2  # exists, no --resume
    assert main(["study", str(p), "--out", str(out), "--no-progress", "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_run"] == 0
    assert main(["study", str(p), "--out", str(tmp_path / "r"), "--backend", "ray"]) == 2
    assert main(["study", str(p), "--out", str(tmp_path / "w"), "--workers", "0"]) == 2


def test_parquet_output_matches_csv(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    a = run_study(
        load_study(_write(tmp_path, SMALL)), tmp_path / "c", workers=1, progress=False, figures=False
    )
    text = SMALL.replace(
        "angle_noise_std_rad = 0.0005", 'angle_noise_std_rad = 0.0005\n[output]\nformat = "parquet"'
    )
    b = run_study(
        load_study(_write(tmp_path, text, "p.toml")), tmp_path / "p", workers=1, progress=False, figures=False
    )
    assert b.rows_path.suffix == ".parquet"
    assert read_rows(a.rows_path) == read_rows(b.rows_path)


def test_example_study_files_parse() -> None:
    root = Path(__file__).resolve().parents[1] / "studies"
    files = sorted(root.glob("*.toml"))
    assert len(files) >= 3
    sizes = {}
    for f in files:
        try:
            sizes[f.stem] = load_study(f).n_serves
        except StudyError as exc:  # needs a plan / policy made first (see the file's header)
            message = str(exc)
            assert "file: not found" in message, message
            assert "runs" in message, message
    assert "smoke" in sizes
    assert max(sizes.values()) >= 2000


class _Killer(_Bad):
    def voltage(self, k: int, q: float, qdot: float) -> float:
        if k == 10:
            import os

            os._exit(3)  # dies below Python, as a segfault in the physics would
        return 0.2


def make_killer(twin, task):
    return _Killer("killer")


def test_serve_that_kills_its_worker_is_recorded(tmp_path: Path) -> None:
    text = SMALL.replace("serves = 12", "serves = 4").replace(
        'controllers = ["bangbang"]', 'controllers = ["bangbang", { kind = "bangbang", name = "killer" }]'
    )
    spec = load_study(_write(tmp_path, text))
    res = run_study(
        spec, tmp_path / "o", workers=2, progress=False, figures=False, factories={"killer": make_killer}
    )
    rows = read_rows(res.rows_path)
    assert [r["status"] for r in rows] == ["ok", "crash"] * 4
    assert all("process died" in r["error"] for r in rows if r["controller"] == "killer")


def test_a_controller_that_cannot_serve_is_refused_before_the_study_runs(tmp_path: Path, capsys) -> None:
    slow = tmp_path / "slow.csv"  # 0.6 s of motion: longer than the shuttle's drop
    slow.write_text("k,t_s,u_v\n" + "".join(f"{k},{k * 0.001:.3f},0.01\n" for k in range(600)))
    study = tmp_path / "s.toml"
    study.write_text(f'name = "slow"\nserves = 4\ncontrollers = [{{ kind = "plan", file = "{slow}" }}]\n')
    out = tmp_path / "out"
    assert main(["study", str(study), "--out", str(out), "--workers", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "controllers.plan: cannot serve on the nominal twin" in err
    assert "exceeds" in err
    assert not (out / "parts").exists() or not any((out / "parts").iterdir())


@pytest.mark.parametrize(
    ("tolerances", "success"),
    [
        ("max_contact_offset_m = 0.0", False),
        (
            "max_contact_offset_m = 1.0\nmax_abs_contact_time_error_s = 1.0\nmax_abs_hit_velocity_error_rad_s = 10.0",
            True,
        ),
    ],
)
def test_figures_when_no_serve_or_every_serve_succeeds(
    tmp_path: Path, tolerances: str, success: bool
) -> None:
    """A Wilson bound at 0 or n successes carries round-off (1e-17 off 0 or 1): the error bar
    must still be drawn (3 and 10 serves are such counts)."""
    for n in (3, 10):
        text = f'name = "f{n}"\nserves = {n}\ncontrollers = ["bangbang"]\n[tolerances]\n{tolerances}\n'
        res = run_study(
            load_study(_write(tmp_path, text, f"f{n}.toml")), tmp_path / f"o{n}", workers=1, progress=False
        )
        assert [r["success"] for r in read_rows(res.rows_path)] == [success] * n
        assert sorted(p.name for p in res.figures) == ["distributions.png", "landing.png", "success_rate.png"]
        assert all(p.stat().st_size > 1000 for p in res.figures)
