"""Every numeric option of every command has a finite range from one source, or a stated reason.

The walk is argparse introspection of ``badminton``'s parser: a new numeric option fails
:func:`test_every_numeric_option_states_its_range` until its range is written down here
(``registry:KEY``: the study parameter registry; ``config:...``: the dataclass that owns it;
``rule:...``: the check that bounds it). The list of options without a range before issue 28
is in docs/files_and_safety_checks.md ("Options that had no range").
"""

from __future__ import annotations

import argparse
import math

import pytest

from badminton_twin import cli
from badminton_twin.cli import main
from badminton_twin.study.parameters import PARAMETERS

SEED = "rule: cli_types.seed: an integer in [0, 2**63)"
ENCODER = {
    "--counts-per-rev": "registry:encoder_counts_per_rev",
    "--angle-noise": "registry:angle_noise_std_rad",
    "--velocity-noise": "registry:velocity_noise_std_rad_s",
}
MPC = {"--margin": "config: MpcConfig.margin", "--replan-period": "config: MpcConfig.replan_period_s"}
EXPERIMENT = {
    "--period": "rule: period x periods <= 3600 s of simulation",
    "--periods": "rule: >= 2 and period x periods <= 3600 s",
    "--amplitude": "rule: the excitation must keep the nominal twin inside the joint range",
    "--band": "rule: 0 < LO < HI (identify: fit band; excite: <= 500 Hz)",
}
RANGES: dict[str, dict[str, str]] = {
    "serve": {
        **MPC,
        **ENCODER,
        "--seed": SEED,
        "--fps": "config: VideoConfig.fps in [1, 240]",
        "--latency": "registry:sensor_latency_error_s",  # about the nominal latency
        "--start-angle": "rule: ServeTask (between the lower buffer and the hit angle)",
        "--hit-angle": "registry:target_hit_angle_rad",
        "--hit-velocity": "registry:target_hit_velocity_rad_s",
        "--drop-height": "registry:drop_height_m",
        "--robot-x": "registry:robot_x_m",
        "--robot-y": "registry:robot_y_m",
        "--robot-yaw": "registry:robot_yaw_deg",
        "--robot-height": "registry:robot_base_height_m",
    },
    "identify": {
        **EXPERIMENT,
        **ENCODER,
        "--order": "config: IdentifyConfig.order in [2, 12]",
        "--seed": SEED,
        "--noise-seed": SEED,
    },
    "plan": {
        "--ts": "rule: PlanSpec ts_s <= 1 s, a multiple of the physics step",
        "--start-angle": "rule: PlanSpec inside the joint range",
        "--start-velocity": "rule: PlanSpec, a reachable start (feasibility within N_max)",
        "--hit-angle": "rule: PlanSpec inside the joint range",
        "--hit-velocity": "registry:target_hit_velocity_rad_s",
        "--bound": "rule: PlanSpec drive_limit_v > 0 (a model file without a scene has no twin bound)",
        "--max-time": "rule: PlanSpec max_motion_time_s / ts_s <= N_max",
    },
    "train": {
        "--episodes": "config: TrainingRun, [1, 1e6]",
        "--seed": SEED,
        "--checkpoint-every": "config: TrainingRun, [1, 1e6]",
    },
    "compare": {"--seed": SEED, "--episodes": "config: TrainingRun's [1, 1e6]"},
    "validate": {
        **MPC,
        "--serves": "rule: the validation's serves <= MAX_SERVES",
        "--seed": SEED,
        "--workers": "rule: [1, 64]",
    },
    "study": {"--workers": "rule: [1, 64]", "--dashboard": "rule: a port in [0, 65535] or off"},
    "excite": {**EXPERIMENT, **ENCODER, "--seed": SEED, "--noise-seed": SEED},
}


def _numeric_options() -> list[tuple[str, str]]:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = []
    for name, sp in sub.choices.items():
        for a in sp._actions:
            if not a.option_strings or a.nargs == 0 or a.type is None:
                continue
            if getattr(a.type, "__name__", "") in ("str", "Path"):
                continue
            found.append((name, a.option_strings[-1]))
    return found


def test_every_numeric_option_states_its_range() -> None:
    missing = [f"{c} {f}" for c, f in _numeric_options() if f not in RANGES.get(c, {})]
    assert not missing, f"numeric options without a stated range: {', '.join(missing)}"
    assert len(_numeric_options()) >= 50


def test_every_registry_range_is_finite() -> None:
    for cmd, flags in RANGES.items():
        for flag, source in flags.items():
            if source.startswith("registry:"):
                p = PARAMETERS[source.removeprefix("registry:")]
                assert p.minimum is not None, (cmd, flag)
                assert p.maximum is not None, (cmd, flag)
                assert math.isfinite(p.minimum), (cmd, flag)
                assert math.isfinite(p.maximum), (cmd, flag)


SERVE_REGISTRY = [f for f, s in RANGES["serve"].items() if s.startswith("registry:")]


@pytest.mark.parametrize("flag", SERVE_REGISTRY)
def test_serve_refuses_a_value_beyond_the_registry_range(flag, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    key = RANGES["serve"][flag].removeprefix("registry:")
    too_big = PARAMETERS[key].maximum * 10 + 1e3
    value = str(int(too_big)) if PARAMETERS[key].kind is int else repr(too_big)
    assert main(["serve", flag, value, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [err[0]]
    assert err[0].startswith(f"badminton: error: {flag}")
