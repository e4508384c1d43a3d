"""``train``'s hyperparameter flags are the learners' config fields (badminton_twin.learners):
read from the dataclasses' source, they must agree with the classes themselves, and a field
added to a config is a flag with its ``#:`` doc, without touching the command."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

import pytest

from badminton_twin import learners
from badminton_twin.cli import main
from badminton_twin.training import config_class


def test_flags_are_the_config_fields_with_their_defaults() -> None:
    flags = learners.hyperparameters()
    for row in learners.LEARNERS.values():
        fields = {f.name: f for f in dataclasses.fields(config_class(row.name))}
        mine = {h.name for h in flags.values() if row.name in h.learners}
        assert mine == set(fields) - set(row.hidden), row.name
        for name in mine:  # the default shown is the class's own
            default = fields[name].default
            shown = "x".join(map(str, default)) if isinstance(default, tuple) else str(default)
            if isinstance(default, tuple) and all(isinstance(v, tuple) for v in default):
                shown = ";".join(",".join(map(str, v)) for v in default)  # as --check-steps takes it
            assert flags[name].default == shown, name


def test_help_is_grouped_per_learner_with_the_docs(capsys) -> None:
    assert main(["train", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "hyperparameters of mnac and enac (--algo)" in text
    assert "hyperparameters of switching (--algo)" in text
    assert "--lambda LAMBDA eligibility discount lambda [paper] (default 0.85)" in text
    assert "--initial-accel INITIAL_ACCEL a_c at the start (default 20.0)" in text


@dataclass(frozen=True)
class ToyConfig:
    alpha: float = 0.5  #: shared with mnac and enac: one flag
    spread: float = 0.25  #: the toy's spread of something


def test_a_new_config_field_is_a_flag(monkeypatch, capsys) -> None:
    toy = learners.Learner("toy", f"{__name__}:ToyConfig", learners.DEFAULT_ENV)
    monkeypatch.setitem(learners.LEARNERS, "toy", toy)
    flags = learners.hyperparameters()
    assert flags["alpha"].learners == ("mnac", "enac", "toy")
    assert flags["spread"].doc == "the toy's spread of something"
    assert main(["train", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "hyperparameters of toy (--algo)" in text
    assert "--spread SPREAD the toy's spread of something (default 0.25)" in text
    given = learners.given_hyperparameters(argparse.Namespace(algo="toy", hp_spread="0.5", hp_alpha="1"))
    assert given == {"alpha": 1.0, "spread": 0.5}
    with pytest.raises(ValueError, match="--spread does not apply to --algo mnac"):
        learners.given_hyperparameters(argparse.Namespace(algo="mnac", hp_spread="0.5"))
