"""The command line as a newcomer meets it: help in plain text that lists the presets and every level setting with the
kinds that take it, a usage error in two lines, a folder of its own for each run, and a second identical command that
continues the run or says it is finished."""

from __future__ import annotations

import contextlib
import io
import json

import pytest
import torch as th
from test_cli import TINY

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.cli import build_parser, main
from sb3_shiro.hsac import VARIANTS, HierarchicalSAC
from sb3_shiro.hsac.config import SETTINGS

th.set_num_threads(1)


def help_text(*command: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        build_parser().parse_args([*command, "--help"])
    return out.getvalue()


@pytest.mark.parametrize("command", [(), ("train",), ("flat-sac",), ("ablate",), ("plot",)])
def test_help_is_plain_text(command):
    assert "``" not in help_text(*command), "reStructuredText markup in the help"


def test_train_help_lists_the_presets_and_every_level_setting_with_its_kinds():
    text = " ".join(help_text("train").split()).replace("- ", "-")  # argparse wraps the lines, at hyphens too
    for preset in VARIANTS:
        assert preset in text
    assert "--high-ent-coef ALPHA" in text and "--low-ent-coef ALPHA" in text
    for setting in SETTINGS:
        for keyword in setting.keywords:
            assert f"--{keyword.replace('_', '-')}" in text
        assert f"for {setting.applies_to}" in text, setting.field
    assert "--high-learner-kwargs KEY=VALUE" in text and "--low-learner-kwargs KEY=VALUE" in text


def test_a_usage_error_is_the_error_and_one_hint(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--variant", "shiro-bl", "--policy-delay", "zero"])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        "sb3-shiro train: error: argument --policy-delay: expected an integer, got 'zero'",
        "  see: sb3-shiro train --help",
    ]


def test_a_level_setting_no_level_reads_is_refused_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--variant", "shiro-bl", "--policy-delay", "3", *TINY, "--log-dir", str(tmp_path / "run")])
    assert exit_.value.code == 2
    assert "policy_delay=3 applies to a TD3 level" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_each_run_has_its_folder_and_a_second_command_finds_it_finished(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = [
        "train",
        "--variant",
        "shiro-hl",
        "--high-ent-coef",
        "0.5",
        "--seed",
        "3",
        "--low-learner-kwargs",
        "n_critics=3",
        *TINY,
    ]
    assert main(argv) == 0
    run = tmp_path / "runs" / "ShiroPointMaze-v0" / "shiro-hl" / "seed_3"
    config = json.loads((run / "config.json").read_text())
    assert config["high_ent_coef"] == 0.5 and config["low_learner_kwargs"] == {"n_critics": 3}
    assert config["log_dir"] == "runs/ShiroPointMaze-v0/shiro-hl/seed_3"
    model = HierarchicalSAC.load(run / "model.zip", device="cpu")
    assert model.policy.high.temperature == pytest.approx(0.5) and not model.policy.high.learn_ent_coef
    assert model.policy.low.spec.n_critics == 3 and model.policy.high.spec.n_critics == 2
    capsys.readouterr()
    assert main(argv) == 0, "the same command again: the run is there, finished"
    assert "is finished" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="was started with other options; refused: --high-ent-coef 0.25"):
        main([*argv[:4], "0.25", *argv[5:]])
