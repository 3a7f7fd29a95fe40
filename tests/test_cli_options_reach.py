"""Options of ``sb3-shiro train`` reach what they set: the trained model's attributes, and the lines printed
(the refusals of bad values are in ``test_cli_option_checks``)."""

from __future__ import annotations

import json

import numpy as np
import torch as th
from test_cli import TINY

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro import runs
from sb3_shiro.cli import main
from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)
POINT = "ShiroPointMaze-v0"


def train(tmp_path, *flags: str) -> str:
    run = tmp_path / "run"
    assert main(["train", "--env", POINT, "--variant", "shiro-bl-learned", *TINY, *flags, "--log-dir", str(run)]) == 0
    return run


def test_model_options_reach_the_trained_model(tmp_path, monkeypatch):
    built = []
    monkeypatch.setattr(runs, "StatusLineCallback", lambda *args, **kwargs: built.append(args))
    run = train(
        tmp_path,
        *("--low-kl-coef", "0.5", "--subgoal-indices", "0", "1", "--subgoal-limits", "5", "2.5"),
        *("--device", "cpu", "--status-every", "0"),
    )
    assert built == [], "--status-every 0: no status line callback (a short run prints none at any setting)"
    model = HierarchicalSAC.load(run / "model.zip", device="cpu")
    constraint = model.policy.low.kl_constraint
    assert constraint.coef == 0.5 and constraint.target is None, "the soft constraint, not the hard one"
    assert model.policy.high.kl_constraint is None, "the constraint is the low level's alone"
    assert list(model.subgoal_indices) == [0, 1]
    np.testing.assert_array_equal(model.subgoal_high, [5.0, 2.5])
    np.testing.assert_array_equal(model.subgoal_low, [-5.0, -2.5])
    assert model.device.type == "cpu"
    config = json.loads((run / "config.json").read_text())
    assert config["low_kl_coef"] == 0.5 and config["subgoal_indices"] == [0, 1] and config["device"] == "cpu"
    assert config["status_every"] == 0


def test_status_lines_and_the_verbose_table_are_printed_when_asked(tmp_path, capsys):
    train(tmp_path, "--status-every", "50", "--verbose")
    lines = capsys.readouterr().out.splitlines()
    status = [line for line in lines if line.startswith("steps ")]
    assert [line.split(" | ")[0] for line in status[:3]] == ["steps 50/150", "steps 100/150", "steps 150/150"]
    assert any(line.startswith("| time/") for line in lines), "--verbose prints SB3's log table"
