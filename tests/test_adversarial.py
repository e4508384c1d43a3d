"""Adversarial inputs to every command: each bad input is refused with exit status 2 and ONE
line ``badminton: error: ...`` naming the problem, no traceback, and no output file is
created or changed. Run in-process (``badminton_twin.cli.main``) so the suite stays fast.

The cases are built from families (malformed model, plan, policy, checkpoint, study and
settings files; nonsense numbers; output paths that must not be written) so that each
family's loader or check is exercised by many distinct inputs.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main

DI = {"A": [[0, 1], [0, 0]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}


def _json(obj) -> str:
    return json.dumps(obj)


def _deep(n: int) -> str:
    return "[" * n + "]" * n


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """Valid input files: a model, JSON and CSV plans, a trained policy and its checkpoint."""
    d = tmp_path_factory.mktemp("good")
    (d / "model.json").write_text(_json(DI))
    assert main(["plan", "--model", str(d / "model.json"), "--out", str(d / "plan.json"), "--json"]) == 0
    assert main(["plan", "--model", str(d / "model.json"), "--out", str(d / "plan.csv"), "--json"]) == 0
    assert main(["train", "--episodes", "2", "--out", str(d / "train"), "--json", "--no-progress"]) == 0
    return d


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for p in root.rglob("*"):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def _policy(good: Path) -> dict:
    return json.loads((good / "train" / "policy.json").read_text())


def _plan(good: Path) -> dict:
    return json.loads((good / "plan.json").read_text())


# --------------------------------------------------------------------------- case families
MODEL_CASES = {
    "not-json": "{A: 1",
    "list": "[1, 2]",
    "number": "3",
    "empty-object": "{}",
    "missing-D": _json({k: v for k, v in DI.items() if k != "D"}),
    "A-string": _json({**DI, "A": "identity"}),
    "A-ragged": _json({**DI, "A": [[0, 1], [0]]}),
    "A-not-square": _json({**DI, "A": [[0, 1, 0], [0, 0, 0]]}),
    "A-strings-inside": _json({**DI, "A": [["0", "1"], ["0", "0"]]}),
    "A-bools-inside": _json({**DI, "A": [[False, True], [False, False]]}),
    "B-bool": _json({**DI, "B": [[0], [True]]}),
    "B-wrong-shape": _json({**DI, "B": [[0, 1], [235, 0]]}),
    "C-one-row": _json({**DI, "C": [[1, 0]]}),
    "D-wrong-shape": _json({**DI, "D": [[0]]}),
    "nan": '{"A": [[0, 1], [0, NaN]], "B": [[0], [235]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}',
    "infinity": '{"A": [[0, 1], [0, 0]], "B": [[0], [Infinity]], "C": [[1, 0], [0, 1]], "D": [[0], [0]]}',
    "huge-number": _json({**DI, "B": [[0], [1e400]]}).replace("Infinity", "1e400"),
    "format-other": _json({**DI, "format": "badminton-twin/voltage-profile"}),
    "version-2": _json({**DI, "version": 2}),
    "time-unit-ms": _json({**DI, "time_unit": "ms"}),
    "outputs-wrong": _json({**DI, "outputs": [{"name": "qdot"}, {"name": "q"}]}),
    "input-string": _json({**DI, "input": "u"}),
    "friction-list": _json({**DI, "friction": [0.01]}),
    "friction-string": _json({**DI, "friction": {"coulomb_v": "0.01"}}),
    "friction-negative": _json({**DI, "friction": {"coulomb_v": -0.01}}),
    "friction-above-bound": _json({**DI, "friction": {"coulomb_v": 0.5}}),
    "too-many-states": _json(
        {
            "A": np.zeros((70, 70)).tolist(),
            "B": np.zeros((70, 1)).tolist(),
            "C": np.zeros((2, 70)).tolist(),
            "D": [[0], [0]],
        }
    ),
    "deep-nesting": '{"A": ' + _deep(100000) + "}",
    "binary": b"\x00\xff\xfe\x80garbage",
    "no-integrator": _json({**DI, "A": [[0, 1], [-4, -1]]}),
    "unobservable-C": _json({**DI, "C": [[0, 0], [0, 0]]}),
    "unstable-fast": _json({**DI, "A": [[0, 1], [0, 1e6]]}),
    "zero-gain": _json({**DI, "B": [[0], [0]]}),
}

PLAN_OPTION_CASES = {
    "ts-nan": ["--ts", "nan"],
    "ts-negative": ["--ts", "-0.001"],
    "ts-zero": ["--ts", "0"],
    "ts-huge": ["--ts", "10"],
    "ts-tiny": ["--ts", "1e-9"],
    "bound-zero": ["--bound", "0"],
    "bound-negative": ["--bound", "-0.2"],
    "bound-tiny": ["--bound", "1e-6"],
    "max-time-negative": ["--max-time", "-1"],
    "max-time-huge": ["--max-time", "1e9"],
    "start-velocity-50": ["--start-velocity", "50"],
    "hit-velocity-1e9": ["--hit-velocity", "1e9"],
    "hit-angle-outside": ["--hit-angle", "3"],
    "start-angle-outside": ["--start-angle", "-3"],
    "start-angle-inf": ["--start-angle", "inf"],
    "target-equals-start": ["--hit-angle", "-0.7853981633974483", "--hit-velocity", "0"],
    "method-unknown": ["--method", "magic"],
    "smoothing-unknown": ["--smoothing", "l3"],
    "friction-unknown": ["--friction", "maybe"],
    "head-unknown": ["--head", "wobbly"],
    "ts-not-a-number": ["--ts", "fast"],
}


def _policy_cases(good: Path) -> dict[str, object]:
    p = _policy(good)
    f = p["features"]
    return {
        "not-json": "{",
        "list": "[]",
        "binary": b"\x00\x01\x02\xff",
        "pickle": b"\x80\x04\x95garbage",
        "deep": _deep(100000),
        "format-other": _json({**p, "format": "badminton-twin/lti-model"}),
        "version-9": _json({**p, "version": 9}),
        "no-theta": _json({k: v for k, v in p.items() if k != "theta"}),
        "theta-string": _json({**p, "theta": "zeros"}),
        "theta-short": _json({**p, "theta": p["theta"][:-1]}),
        "theta-bools": _json({**p, "theta": [True] * len(p["theta"])}),
        "theta-nan": _json({**p, "theta": p["theta"][:-1]} | {}).replace("]", ", NaN]", 1)
        if False
        else json.dumps({**p, "theta": [*p["theta"][:-1], float("nan")]}),
        "features-list": _json({**p, "features": [1, 2]}),
        "n-centres-string": _json({**p, "features": {**f, "n_centres": "9x17"}}),
        "n-centres-strings": _json({**p, "features": {**f, "n_centres": ["9", "17"]}}),
        "n-centres-float": _json({**p, "features": {**f, "n_centres": [9.5, 17]}}),
        "n-centres-huge": _json({**p, "features": {**f, "n_centres": [100000, 300000]}}),
        "n-centres-zero": _json({**p, "features": {**f, "n_centres": [0, 17]}}),
        "low-string": _json({**p, "features": {**f, "low": "low"}}),
        "low-above-high": _json({**p, "features": {**f, "low": f["high"], "high": f["low"]}}),
        "low-wrong-length": _json({**p, "features": {**f, "low": f["low"][:1]}}),
        "width-string": _json({**p, "features": {**f, "width_factor": "wide"}}),
        "width-negative": _json({**p, "features": {**f, "width_factor": -1}}),
        "eta-string": _json({**p, "eta": "0"}),
        "sigma-min-bool": _json({**p, "sigma_min": True}),
        "sigma-min-above-max": _json({**p, "sigma_min": 0.5, "sigma_max": 0.1}),
        "motion-time-negative": _json({**p, "motion_time_s": -1}),
        "motion-time-string": _json({**p, "motion_time_s": "0.3"}),
        "control-dt-zero": _json({**p, "control_dt_s": 0}),
        "control-dt-huge": _json({**p, "control_dt_s": 1e9}),
        "config-list": _json({**p, "config": [1, 2]}),
        "learn-sigma-string": _json({**p, "learn_sigma": "no"}),
    }


def _plan_cases(good: Path) -> dict[str, object]:
    p = _plan(good)
    return {
        "not-json": "{",
        "binary": b"\xff\xfe\x00",
        "deep": _deep(100000),
        "format-other": _json({**p, "format": "badminton-twin/gaussian-rbf-policy"}),
        "voltages-string": _json({**p, "voltages_v": "bang"}),
        "voltages-empty": _json({**p, "voltages_v": []}),
        "voltages-nested": _json({**p, "voltages_v": [[0.2], [0.2]]}),
        "voltages-bools": _json({**p, "voltages_v": [True, False]}),
        "voltages-nan": json.dumps({**p, "voltages_v": [0.2, float("nan")]}),
        "ts-zero": _json({**p, "ts_s": 0}),
        "ts-string": _json({**p, "ts_s": "0.001"}),
        "ts-huge": _json({**p, "ts_s": 1e9}),
        "start-three": _json({**p, "start": [-0.785, 0, 0]}),
        "start-string": _json({**p, "start": "rest"}),
        "target-other": _json({**p, "target": [0, 5]}),
        "fingerprint-number": _json({**p, "twin_fingerprint": 12}),
        "too-long": _json({**p, "voltages_v": [0.0] * 3_000_001}),
        "csv-header": "a,b,c\n0,0,0.2\n1,0.001,0.2\n",
        "csv-one-row": "k,t_s,u_v\n0,0,0.2\n",
        "csv-text": "k,t_s,u_v\n0,zero,0.2\n1,0.001,0.2\n",
        "csv-uneven": "k,t_s,u_v\n0,0,0.2\n1,0.001,0.2\n2,0.005,0.2\n",
        "csv-nan": "k,t_s,u_v\n0,0,0.2\n1,0.001,nan\n",
        "csv-ragged": "k,t_s,u_v\n0,0,0.2,9\n1,0.001\n",
    }


STUDY_CASES = {
    "not-toml": "name = ",
    "binary": b"\xff\xfe\x00\x01",
    "no-name": 'controllers = ["bangbang"]\n',
    "name-number": "name = 3\n",
    "name-path": 'name = "../x"\n',
    "unknown-key": 'name = "s"\nbogus = 1\n',
    "serves-string": 'name = "s"\nserves = "many"\n',
    "serves-negative": 'name = "s"\nserves = -5\n',
    "serves-huge": 'name = "s"\nserves = 100000000\n',
    "chunk-zero": 'name = "s"\nchunk_size = 0\n',
    "sampling-unknown": 'name = "s"\nsampling = "sobol"\n',
    "controller-unknown": 'name = "s"\ncontrollers = ["magic"]\n',
    "controller-file-missing": 'name = "s"\n[[controllers]]\nkind = "plan"\nfile = "nope.json"\n',
    "param-unknown": 'name = "s"\n[parameters]\nmass = 1.0\n',
    "param-string": 'name = "s"\n[parameters]\nracket_inertia_scale = "heavy"\n',
    "param-bool": 'name = "s"\n[parameters]\nracket_inertia_scale = true\n',
    "param-min-above-max": 'name = "s"\n[parameters]\nracket_inertia_scale = { min = 1.1, max = 0.9 }\n',
    "inertia-near-zero": 'name = "s"\n[parameters]\nracket_inertia_scale = { min = 1e-9, max = 1.0 }\n',
    "rotor-near-zero": 'name = "s"\n[parameters]\nrotor_inertia_scale = 1e-6\n',
    "gain-huge": 'name = "s"\n[parameters]\ndrive_gain_scale = 1e6\n',
    "noise-negative": 'name = "s"\n[parameters]\nangle_noise_std_rad = -1.0\n',
    "noise-huge": 'name = "s"\n[parameters]\nvelocity_noise_std_rad_s = 1e300\n',
    "grid-huge": 'name = "s"\nsampling = "grid"\n[parameters]\n'
    "racket_inertia_scale = { min = 0.9, max = 1.1, num = 100000 }\n"
    "rotor_inertia_scale = { min = 0.9, max = 1.1, num = 100000 }\n",
    "latency-too-early": 'name = "s"\n[parameters]\nsensor_latency_error_s = -0.01\n',
    "estimator-unknown": 'name = "s"\n[parameters]\nvelocity_estimator = "kalman"\n',
    "task-string": 'name = "s"\n[task]\nhit_velocity_rad_s = "fast"\n',
    "format-unknown": 'name = "s"\n[output]\nformat = "xlsx"\n',
}

SETTINGS_CASES = {
    "not-toml": "[tolerances",
    "binary": b"\xff\xfe\x00",
    "unknown-table": "[bogus]\nx = 1\n",
    "tolerance-string": '[tolerances]\nmax_contact_offset_m = "small"\n',
    "tolerance-negative": "[tolerances]\nmax_contact_offset_m = -1\n",
    "serves-huge": "[random]\nserves = 100000000\n",
    "serves-zero": "[random]\nserves = 0\n",
    "sweep-huge": "[sweeps]\ndrive_gain_scale = { min = 0.8, max = 1.2, num = 10000000 }\n",
    "sweep-near-zero": "[sweeps]\nracket_inertia_scale = { min = 1e-9, max = 1.0, num = 3 }\n",
    "confidence-one": "[random]\nconfidence = 1.0\n",
    "rate-above-one": "[random]\nmin_success_rate = 1.5\n",
    "param-unknown": "[random.parameters]\nmass = { min = 0.9, max = 1.1 }\n",
}

CHECKPOINT_CASES = {
    "not-npz": b"PK\x03\x04garbage",
    "text": b"hello",
    "pickle": b"\x80\x04garbage",
}


def _checkpoint_meta_cases() -> dict[str, dict]:
    return {
        "rng-garbage": {"rng_state": {"bit_generator": "PCG64", "state": "zzz"}},
        "rng-unknown-generator": {"rng_state": {"bit_generator": "os.system", "state": {}}},
        "episode-string": {"episode": "2"},
        "config-list": {"config": [1, 2]},
        "config-string-count": {"config": {"policy_centres": ["a", "b"]}},
        "config-number-string": {"config": {"alpha": "0.002"}},  # issue 28, class 6
        "config-number-bool": {"config": {"gamma": True}},
        "features-huge": {"features": {"low": [-1, -1], "high": [1, 1], "n_centres": [200000, 150000]}},
        "algo-other": {"algo": "enac"},
        "env-other": {"env_id": "CartPole-v1"},
        "events-string": {"events": "none"},
        "seed-string": {"seed": "zero"},
    }


SERVE_OPTION_CASES = {
    "hit-velocity-1e9": ["--hit-velocity", "1e9"],
    "hit-velocity-nan": ["--hit-velocity", "nan"],
    "hit-angle-outside": ["--hit-angle", "2"],
    "start-angle-outside": ["--start-angle", "-2"],
    "start-angle-inf": ["--start-angle", "-inf"],
    "latency-negative": ["--latency", "-1"],
    "latency-huge": ["--latency", "1e9"],
    "latency-nan": ["--latency", "nan"],
    "counts-negative": ["--counts-per-rev", "-5"],
    "counts-huge": ["--counts-per-rev", "10000000000000"],
    "angle-noise-negative": ["--angle-noise", "-1"],
    "angle-noise-nan": ["--angle-noise", "nan"],
    "angle-noise-huge": ["--angle-noise", "1e300"],
    "velocity-noise-inf": ["--velocity-noise", "inf"],
    "seed-negative": ["--seed", "-1"],
    "seed-text": ["--seed", "x"],
    "controller-unknown": ["--controller", "magic"],
    "policy-without-file": ["--controller", "policy"],
    "scene-missing": ["--scene", "nope.xml"],
    "scene-folder": ["--scene", "."],
    "plan-missing": ["--controller", "plan", "--plan", "nope.json"],
    "plan-folder": ["--controller", "plan", "--plan", "."],
    "policy-missing": ["--controller", "policy", "--policy", "nope.json"],
}

TRAIN_OPTION_CASES = {
    "episodes-zero": ["--episodes", "0"],
    "episodes-huge": ["--episodes", "10000000000"],
    "checkpoint-every-zero": ["--checkpoint-every", "0"],
    "alpha-nan": ["--alpha", "nan"],
    "alpha-text": ["--alpha", "fast"],
    "gamma-above-one": ["--gamma", "2"],
    "theta-init-1e300": ["--theta-init", "1e300"],
    "sigma-min-negative": ["--sigma-min", "-1"],
    "sigma-rule-unknown": ["--sigma-rule", "magic"],
    "centres-huge": ["--policy-centres", "100000x100000"],
    "centres-one": ["--policy-centres", "1x17"],
    "centres-text": ["--policy-centres", "axb"],
    "obs-low-text": ["--obs-low", "a,b"],
    "obs-low-wrong-length": ["--obs-low", "0,0,0"],
    "width-negative": ["--width-factor", "-1"],
    "lambda-enac": ["--algo", "enac", "--lambda", "0.5"],
    "env-unknown": ["--env", "NoSuchEnv-v0"],
    "env-module-missing": ["--env", "no_such_module:Env-v0"],
    "resume-nothing": ["--resume"],
}

VALIDATE_OPTION_CASES = {
    "serves-huge": ["--serves", "100000000"],
    "serves-zero": ["--serves", "0"],
    "serves-negative": ["--serves", "-1"],
    "workers-zero": ["--workers", "0"],
    "workers-huge": ["--workers", "100000"],
    "controller-unknown": ["--controller", "magic"],
    "config-missing": ["--config", "nope.toml"],
    "policy-missing": ["--controller", "policy", "--policy", "nope.json"],
    "policy-no-file": ["--controller", "policy"],
    "scene-missing": ["--scene", "nope.xml"],
}

STUDY_OPTION_CASES = {
    "file-missing": ["nope.toml"],
    "file-folder": ["."],
    "workers-zero": ["SMOKE", "--workers", "0"],
    "backend-unknown": ["SMOKE", "--backend", "spark"],
    "backend-ray": ["SMOKE", "--backend", "ray"],
    "scheduler-without-dask": ["SMOKE", "--scheduler", "tcp://x:1"],
}

COMPARE_OPTION_CASES = {
    "episodes-zero": ["--episodes", "0"],
    "quick-and-episodes": ["--quick", "--episodes", "5"],
    "policy-missing": ["--policy", "nope.json"],
    "policy-folder": ["--policy", "."],
}

IDENTIFY_OPTION_CASES = {
    "order-one": ["--order", "1"],
    "order-huge": ["--order", "1000"],
    "period-negative": ["--period", "-1"],
    "period-huge": ["--period", "1e9"],
    "periods-one": ["--periods", "1"],
    "periods-huge": ["--periods", "1000000000"],
    "amplitude-zero": ["--amplitude", "0"],
    "amplitude-huge": ["--amplitude", "1e9"],
    "band-reversed": ["--band", "50", "0.5"],
    "band-nan": ["--band", "nan", "50"],
    "out-txt": ["--out", "model.txt"],
    "png-jpg": ["--png", "x.jpg"],
    "scene-missing": ["--scene", "nope.xml"],
}


def _output_cases(good: Path, work: Path) -> dict[str, list[str]]:
    """Output paths that must be refused before any work (each names the option)."""
    model, plan, policy = good / "model.json", good / "plan.json", good / "train" / "policy.json"
    (work / "mine.json").write_text(model.read_text())
    (work / "notes.json").write_text('{"my": "notes"}')
    (work / "notes.txt").write_text("my notes")
    (work / "afile").write_text("x")
    (work / "full").mkdir()
    (work / "full" / "thesis.tex").write_text("years of work")
    (work / "plan_as.csv").write_text(plan.read_text())
    finished = work / "finished"
    finished.mkdir()
    for f in (good / "train").iterdir():
        (finished / f.name).write_bytes(f.read_bytes())
    m = str(work / "mine.json")
    (work / "tm").mkdir()
    (work / "tm" / "summary.json").write_text(model.read_text())  # a model where train writes its summary
    return {
        "plan-out-is-model": ["plan", "--model", m, "--out", m],
        "plan-out-is-policy": ["plan", "--model", str(model), "--out", str(policy)],
        "plan-out-is-notes": ["plan", "--model", str(model), "--out", str(work / "notes.json")],
        "plan-csv-holds-json": ["plan", "--model", str(model), "--out", str(work / "plan_as.csv")],
        "plan-png-is-model": ["plan", "--model", str(model), "--png", m],
        "plan-out-folder": ["plan", "--model", str(model), "--out", str(work / "full")],
        "plan-out-under-file": ["plan", "--model", str(model), "--out", str(work / "afile" / "p.json")],
        "plan-out-device": ["plan", "--model", str(model), "--out", "/dev/full"],
        "plan-png-same-as-out": [
            "plan",
            "--model",
            str(model),
            "--out",
            str(work / "p.png"),
            "--png",
            str(work / "p.png"),
        ],
        "identify-out-is-plan": ["identify", "--out", str(plan)],
        "identify-out-is-policy": ["identify", "--out", str(policy)],
        "identify-out-is-notes": ["identify", "--out", str(work / "notes.json")],
        "identify-png-is-text": ["identify", "--png", str(work / "notes.txt"), "--out", str(work / "i.json")],
        "serve-rrd-is-json": ["serve", "--rrd", str(work / "notes.json")],
        "serve-rrd-is-model": ["serve", "--rrd", m],
        "serve-rrd-is-plan-input": ["serve", "--controller", "plan", "--plan", str(plan), "--rrd", str(plan)],
        "serve-rrd-folder": ["serve", "--rrd", str(work / "full")],
        "serve-rrd-device": ["serve", "--rrd", "/dev/full"],
        "serve-rrd-under-file": ["serve", "--rrd", str(work / "afile" / "x.rrd")],
        "train-out-finished": ["train", "--episodes", "2", "--out", str(finished), "--no-progress"],
        "train-out-file": ["train", "--episodes", "2", "--out", str(work / "afile"), "--no-progress"],
        "train-rrd-is-json": [
            "train",
            "--episodes",
            "2",
            "--out",
            str(work / "t"),
            "--rrd",
            str(work / "notes.json"),
        ],
        "train-out-summary-is-model": [
            "train",
            "--episodes",
            "2",
            "--out",
            str(work / "tm"),
            "--no-progress",
        ],
        "validate-export-foreign": ["validate", "--export", str(work / "full"), "--no-rrd"],
        "validate-export-file": ["validate", "--export", str(work / "afile"), "--no-rrd"],
        "validate-rrd-is-json": ["validate", "--rrd", str(work / "notes.json")],
        "validate-rrd-is-policy-input": [
            "validate",
            "--controller",
            "policy",
            "--policy",
            str(policy),
            "--rrd",
            str(policy),
        ],
        "compare-out-foreign": ["compare", "--quick", "--out", str(work / "full")],
        "compare-out-file": ["compare", "--quick", "--out", str(work / "afile")],
        "compare-policy-inside-out": [
            "compare",
            "--policy",
            str(finished / "policy.json"),
            "--out",
            str(finished),
        ],
        "compare-policy-bad": ["compare", "--policy", str(work / "notes.json"), "--out", str(work / "c")],
        "study-out-file": [
            "study",
            str(Path(__file__).resolve().parents[1] / "studies" / "smoke.toml"),
            "--out",
            str(work / "afile"),
        ],
        "study-out-training": [
            "study",
            str(Path(__file__).resolve().parents[1] / "studies" / "smoke.toml"),
            "--out",
            str(finished),
        ],
    }


_OUTPUT_KEYS = [
    "plan-out-is-model", "plan-out-is-policy", "plan-out-is-notes", "plan-csv-holds-json",
    "plan-png-is-model", "plan-out-folder", "plan-out-under-file", "plan-out-device",
    "plan-png-same-as-out", "identify-out-is-plan", "identify-out-is-policy", "identify-out-is-notes",
    "identify-png-is-text", "serve-rrd-is-json", "serve-rrd-is-model", "serve-rrd-is-plan-input",
    "serve-rrd-folder", "serve-rrd-device", "serve-rrd-under-file", "train-out-finished",
    "train-out-file", "train-rrd-is-json", "train-out-summary-is-model", "validate-export-foreign",
    "validate-export-file", "validate-rrd-is-json", "validate-rrd-is-policy-input",
    "compare-out-foreign", "compare-out-file", "compare-policy-inside-out", "compare-policy-bad",
    "study-out-file", "study-out-training",
]  # fmt: skip


@pytest.mark.parametrize("key", _OUTPUT_KEYS)
def test_output_path_refused_before_any_work(key, good, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cases = _output_cases(good, work)
    assert sorted(cases) == sorted(_OUTPUT_KEYS)
    good_before = _snapshot(good)
    assert_refused(capsys, cases[key], work)
    assert _snapshot(good) == good_before


def test_force_replaces_a_file_of_another_kind(good, tmp_path, capsys) -> None:
    notes = tmp_path / "notes.json"
    notes.write_text('{"my": "notes"}')
    argv = ["plan", "--model", str(good / "model.json"), "--out", str(notes), "--json"]
    assert main(argv) == 2
    assert main([*argv, "--force"]) == 0
    assert json.loads(notes.read_text())["format"] == "badminton-twin/voltage-profile"


def test_rerun_onto_own_output_is_allowed(good, tmp_path) -> None:
    out = tmp_path / "p.json"
    argv = ["plan", "--model", str(good / "model.json"), "--out", str(out), "--json"]
    assert main(argv) == 0
    assert main(argv) == 0


def _write(path: Path, content: object) -> Path:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(str(content))
    return path


def _case_ids() -> list[tuple[str, str]]:
    ids = [("model", k) for k in MODEL_CASES]
    ids += [("plan-option", k) for k in PLAN_OPTION_CASES]
    ids += [("policy-serve", k) for k in _POLICY_KEYS]
    ids += [("policy-validate", k) for k in _POLICY_KEYS[:8]]
    ids += [("plan-file", k) for k in _PLAN_KEYS]
    ids += [("study", k) for k in STUDY_CASES]
    ids += [("settings", k) for k in SETTINGS_CASES]
    ids += [("checkpoint", k) for k in CHECKPOINT_CASES]
    ids += [("checkpoint-meta", k) for k in _checkpoint_meta_cases()]
    ids += [("serve-option", k) for k in SERVE_OPTION_CASES]
    ids += [("train-option", k) for k in TRAIN_OPTION_CASES]
    ids += [("validate-option", k) for k in VALIDATE_OPTION_CASES]
    ids += [("study-option", k) for k in STUDY_OPTION_CASES]
    ids += [("compare-option", k) for k in COMPARE_OPTION_CASES]
    ids += [("identify-option", k) for k in IDENTIFY_OPTION_CASES]
    return ids


# the keys of the families built from the good files (fixed lists so ids are known at collection)
_POLICY_KEYS = [
    "not-json", "list", "binary", "pickle", "deep", "format-other", "version-9", "no-theta",
    "theta-string", "theta-short", "theta-bools", "theta-nan", "features-list", "n-centres-string",
    "n-centres-strings", "n-centres-float", "n-centres-huge", "n-centres-zero", "low-string",
    "low-above-high", "low-wrong-length", "width-string", "width-negative", "eta-string",
    "sigma-min-bool", "sigma-min-above-max", "motion-time-negative", "motion-time-string",
    "control-dt-zero", "control-dt-huge", "config-list", "learn-sigma-string",
]  # fmt: skip
_PLAN_KEYS = [
    "not-json", "binary", "deep", "format-other", "voltages-string", "voltages-empty",
    "voltages-nested", "voltages-bools", "voltages-nan", "ts-zero", "ts-string", "ts-huge",
    "start-three", "start-string", "target-other", "fingerprint-number", "too-long", "csv-header",
    "csv-one-row", "csv-text", "csv-uneven", "csv-nan", "csv-ragged",
]  # fmt: skip


def _checkpoint_with(good: Path, dest: Path, meta_change: dict) -> None:
    """``good``'s checkpoint with its meta JSON changed (arrays as they are)."""
    import io

    with np.load(good / "train" / "checkpoint.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"]))
    for k, v in meta_change.items():
        if k == "config" and isinstance(v, dict):
            meta["config"] = {**meta["config"], **v}
        else:
            meta[k] = v
    arrays["meta"] = np.array(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    dest.write_bytes(buf.getvalue())


def _argv(family: str, key: str, good: Path, work: Path) -> list[str]:
    if family == "model":
        m = _write(work / "bad_model.json", MODEL_CASES[key])
        return ["plan", "--model", str(m), "--out", str(work / "out.json")]
    if family == "plan-option":
        return [
            "plan",
            "--model",
            str(good / "model.json"),
            *PLAN_OPTION_CASES[key],
            "--out",
            str(work / "out.json"),
        ]
    if family in ("policy-serve", "policy-validate"):
        pol = _write(work / "bad_policy.json", _policy_cases(good)[key])
        if family == "policy-serve":
            return ["serve", "--controller", "policy", "--policy", str(pol), "--rrd", str(work / "s.rrd")]
        return ["validate", "--controller", "policy", "--policy", str(pol), "--rrd", str(work / "v.rrd")]
    if family == "plan-file":
        content = _plan_cases(good)[key]
        name = "bad_plan.csv" if key.startswith("csv") else "bad_plan.json"
        plan = _write(work / name, content)
        return ["serve", "--controller", "plan", "--plan", str(plan), "--rrd", str(work / "s.rrd")]
    if family == "study":
        f = _write(work / "bad_study.toml", STUDY_CASES[key])
        return ["study", str(f), "--out", str(work / "study_out"), "--no-progress"]
    if family == "settings":
        f = _write(work / "bad_settings.toml", SETTINGS_CASES[key])
        return ["validate", "--config", str(f), "--rrd", str(work / "v.rrd"), "--export", str(work / "exp")]
    if family == "checkpoint":
        run = work / "run"
        run.mkdir()
        _write(run / "checkpoint.npz", CHECKPOINT_CASES[key])
        return ["train", "--resume", "--out", str(run), "--episodes", "3", "--no-progress"]
    if family == "checkpoint-meta":
        run = work / "run"
        run.mkdir()
        _checkpoint_with(good, run / "checkpoint.npz", _checkpoint_meta_cases()[key])
        return ["train", "--resume", "--out", str(run), "--episodes", "3", "--no-progress"]
    return _option_argv(family, key, work)


def _option_argv(family: str, key: str, work: Path) -> list[str]:
    if family == "serve-option":
        return ["serve", *SERVE_OPTION_CASES[key], "--rrd", str(work / "s.rrd")]
    if family == "train-option":
        return ["train", *TRAIN_OPTION_CASES[key], "--out", str(work / "t"), "--no-progress"]
    if family == "validate-option":
        return ["validate", *VALIDATE_OPTION_CASES[key], "--rrd", str(work / "v.rrd")]
    if family == "study-option":
        smoke = str(Path(__file__).resolve().parents[1] / "studies" / "smoke.toml")
        opts = [smoke if a == "SMOKE" else a for a in STUDY_OPTION_CASES[key]]
        return ["study", *opts, "--out", str(work / "so"), "--no-progress"]
    if family == "compare-option":
        return ["compare", *COMPARE_OPTION_CASES[key], "--out", str(work / "cmp")]
    if family == "identify-option":
        opts = IDENTIFY_OPTION_CASES[key]
        out = [] if "--out" in opts else ["--out", str(work / "ident.json")]
        return ["identify", *opts, *out]
    raise AssertionError(family)


def assert_refused(capsys, argv: list[str], work: Path, code: int = 2) -> str:
    """Run ``argv``; exit ``code``, one line on stderr, no traceback, ``work`` unchanged."""
    before = _snapshot(work)
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("badminton: warning")]
    assert "Traceback" not in err, err
    assert rc == code, f"exit {rc}, stderr: {err}"
    assert len(lines) == 1, err
    assert lines[0].startswith("badminton: error: "), err
    assert _snapshot(work) == before, f"outputs changed: {err}"
    return lines[0]


@pytest.mark.parametrize(("family", "key"), _case_ids(), ids=[f"{f}:{k}" for f, k in _case_ids()])
def test_bad_input_is_one_line_exit_2_nothing_written(family, key, good, tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    argv = _argv(family, key, good, work)
    assert_refused(capsys, argv, work)


def test_case_count() -> None:
    assert len(_case_ids()) + len(_OUTPUT_KEYS) >= 150
    assert len(set(_case_ids())) == len(_case_ids())


def test_debug_env_is_read(monkeypatch) -> None:
    from badminton_twin import cli

    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    assert cli._debug(None)
    monkeypatch.setenv(cli.DEBUG_ENV, "0")
    assert not cli._debug(None)
    assert os.environ[cli.DEBUG_ENV] == "0"


@pytest.mark.parametrize(
    ("exc", "code", "text"),
    [
        (RuntimeError("rerun: sink failed"), 3, "internal error: RuntimeError"),
        (np.linalg.LinAlgError("Singular matrix"), 3, "internal error: LinAlgError"),
        (RecursionError("maximum recursion depth"), 2, "nested too deeply"),
        (KeyboardInterrupt(), 130, "interrupted"),
        (OSError(28, "No space left on device", "x.json"), 2, "No space left on device: x.json"),
    ],
    ids=["runtime", "linalg", "recursion", "ctrl-c", "enospc"],
)
def test_last_resort_handler_one_line(exc, code, text, monkeypatch, capsys) -> None:
    import badminton_twin.commands.plan as plan_cmd

    def boom(args):
        raise exc

    monkeypatch.setattr(plan_cmd, "run", boom)
    monkeypatch.delenv("BADMINTON_DEBUG", raising=False)
    assert main(["plan"]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert text in err
    if code == 3:
        assert "BADMINTON_DEBUG=1" in err
        monkeypatch.setenv("BADMINTON_DEBUG", "1")
        assert main(["plan"]) == 3
        assert "Traceback" in capsys.readouterr().err
        monkeypatch.delenv("BADMINTON_DEBUG")
        assert main(["plan", "--debug"]) == 3
        assert "Traceback" in capsys.readouterr().err


def test_finished_train_and_study_need_resume_or_force(tmp_path, capsys) -> None:
    train = ["train", "--episodes", "2", "--out", str(tmp_path / "t"), "--no-progress", "--json"]
    assert main(train) == 0
    policy = (tmp_path / "t" / "policy.json").read_bytes()
    assert main(train) == 2
    assert "--resume" in capsys.readouterr().err
    assert (tmp_path / "t" / "policy.json").read_bytes() == policy  # untouched
    assert main([*train, "--resume"]) == 0
    assert main([*train, "--force"]) == 0
    smoke = str(Path(__file__).resolve().parents[1] / "studies" / "smoke.toml")
    study = ["study", smoke, "--out", str(tmp_path / "s"), "--workers", "1", "--no-progress", "--json"]
    assert main(study) == 0
    assert main(study) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*study, "--force"]) == 0
    assert len(list((tmp_path / "s" / "parts").glob("part-*.json"))) >= 1
