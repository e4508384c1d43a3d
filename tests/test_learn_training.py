"""``badminton_twin.training.run_training`` as a library call: the run folder, the same result as
``badminton train``, resume, the training twin's fingerprint in the policy file and the warning
when a policy serves on other physics, environment ids of earlier releases."""

from __future__ import annotations

import json
import math
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

from badminton_twin.cli import main
from badminton_twin.controllers.policy import policy_controller
from badminton_twin.learn import (
    GaussianPolicy,
    LearnError,
    NormalizedRBF,
    load_checkpoint,
    load_policy,
    save_checkpoint,
    save_policy,
)
from badminton_twin.training import TrainingRun, canonical_env_id, run_training
from badminton_twin.twin import ModelVariation, ServeTask, Twin, TwinWarning

#: theta_0 = 0.1 V: a constant push that reaches the hit angle, so the policy can serve.
HYPER = {"theta_init": 0.1}
#: Keys of the summary that name files or measure wall time.
VOLATILE = {"wall_s", "policy_file", "checkpoint_file", "learning_curve_png", "rrd"}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    run = TrainingRun(
        episodes=4, seed=1, out_dir=tmp_path_factory.mktemp("train") / "run", hyperparameters=HYPER
    )
    return run, run_training(run, progress=False)


def test_run_training_writes_the_run_folder_and_returns_it(short_run) -> None:
    run, res = short_run
    out = Path(run.out_dir)
    assert res.policy_file == out / "policy.json"
    assert res.checkpoint_file == out / "checkpoint.npz"
    assert res.learning_curve_png == out / "learning_curve.png"
    assert res.hit_motion_png == out / "hit_motion.png"
    assert res.rrd is None
    assert json.loads((out / "summary.json").read_text()) == res.summary
    assert res.train.state.episode == 4 == res.summary["episodes"]
    np.testing.assert_array_equal(load_policy(res.policy_file).policy.theta, res.train.policy.theta)
    assert load_checkpoint(res.checkpoint_file)[0].episode == 4
    assert res.summary["final_total_reward"] == res.final_episode.total_reward


def test_the_command_gives_the_library_result(short_run, tmp_path: Path, capsys) -> None:
    _, res = short_run
    argv = [
        "train",
        "--episodes",
        "4",
        "--seed",
        "1",
        "--theta-init",
        "0.1",
        "--out",
        str(tmp_path),
        "--json",
    ]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    strip = lambda s: {k: v for k, v in s.items() if k not in VOLATILE}  # noqa: E731
    assert strip(printed) == strip(res.summary)
    np.testing.assert_array_equal(load_policy(tmp_path / "policy.json").policy.theta, res.train.policy.theta)


def test_resume_of_an_earlier_env_id_equals_the_uninterrupted_run(short_run, tmp_path: Path) -> None:
    _, res = short_run
    state, meta = load_checkpoint(res.checkpoint_file)
    meta["env_id"] = "twin:BadmintonHit-v0"  # written before the package had one import name
    save_checkpoint(tmp_path / "resumed" / "checkpoint.npz", state, **meta)
    resumed = run_training(
        TrainingRun(episodes=6, seed=999, out_dir=tmp_path / "resumed", resume=True, hyperparameters=HYPER)
    )
    full = run_training(TrainingRun(episodes=6, seed=1, out_dir=tmp_path / "full", hyperparameters=HYPER))
    np.testing.assert_array_equal(resumed.train.state.theta, full.train.state.theta)
    np.testing.assert_array_equal(resumed.train.state.A, full.train.state.A)
    assert resumed.summary["seed"] == 1
    assert resumed.summary["env"] == canonical_env_id("twin:BadmintonHit-v0")


def test_policy_file_records_the_training_twin(short_run) -> None:
    _, res = short_run
    assert load_policy(res.policy_file).meta["twin_fingerprint"] == Twin().physics_fingerprint()


def test_serving_on_other_physics_warns_once(short_run) -> None:
    _, res = short_run
    with warnings.catch_warnings():
        warnings.simplefilter("error", TwinWarning)  # the same physics: no warning
        policy_controller(Twin(), ServeTask(), policy_file=res.policy_file)
    other = Twin(variation=ModelVariation(bearing_friction_scale=1.2))
    assert other.physics_fingerprint() != Twin().physics_fingerprint()
    with pytest.warns(TwinWarning) as caught:
        policy_controller(other, ServeTask(), policy_file=res.policy_file)
    assert len(caught) == 1
    assert str(caught[0].message).startswith(f"{res.policy_file} was trained on a twin with other physics (")


def test_the_cli_prints_a_warning_as_one_line(short_run, tmp_path: Path, capsys) -> None:
    _, res = short_run
    doc = json.loads(Path(res.policy_file).read_text())
    doc["twin_fingerprint"] = "0123456789abcdef"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(doc))
    assert main(["serve", "--controller", "policy", "--policy", str(other), "--json"]) == 0
    err = capsys.readouterr().err
    assert err == (
        f"badminton: warning: {other} was trained on a twin with other physics "
        f"(fingerprint 0123456789abcdef, this twin {Twin().physics_fingerprint()})\n"
    )


def test_policy_files_of_earlier_releases_serve_after_one_warning(tmp_path: Path, capsys) -> None:
    """A file without the task it was trained for (written before policy files recorded it) is
    served; its start and target cannot be checked, which one warning line says."""
    feats = NormalizedRBF([-math.pi / 2, -5 * math.pi], [math.pi / 4, 5 * math.pi], (3, 3))
    path = save_policy(
        tmp_path / "old.json",
        GaussianPolicy(feats, np.full(9, 0.1), 0.0, 0.02, 0.0667),
        algorithm="mnac",
        env_id="twin:BadmintonHit-v0",  # no twin_fingerprint either
        control_dt_s=0.01,
    )
    assert main(["serve", "--controller", "policy", "--policy", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["intercepted"] is True
    assert captured.err == (
        f"badminton: warning: policy file {path} records no task (written before policy files "
        "recorded theirs): its start and target are not checked against the serve's\n"
    )


def test_training_run_refuses_bad_settings(tmp_path: Path) -> None:
    with pytest.raises(LearnError, match="episodes"):
        TrainingRun(episodes=0)
    with pytest.raises(LearnError, match="checkpoint-every"):
        TrainingRun(checkpoint_every=0)
    with pytest.raises(LearnError, match="algorithm"):
        TrainingRun(algo="ppo")
    with pytest.raises(LearnError, match="does not apply"):
        run_training(TrainingRun(algo="enac", out_dir=tmp_path, hyperparameters={"lambda_": 0.5}))


def test_run_training_outside_the_main_thread(tmp_path: Path) -> None:
    """Signal handlers can only be set in the main thread: a run in a worker thread still works."""
    box: dict = {}

    def work() -> None:
        try:
            box["res"] = run_training(TrainingRun(episodes=2, out_dir=tmp_path, hyperparameters=HYPER))
        except Exception as exc:  # pragma: no cover - reported below
            box["exc"] = exc

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert "exc" not in box
    assert box["res"].summary["episodes"] == 2
