"""The documentation's shell blocks, checked where it is cheap.

- Every ``sb3-shiro ...`` / ``python -m sb3_shiro ...`` line of a bash block in README.md and the site's pages parses
  with the real command-line parser (its options, their values and choices), and so does every line that runs a
  benchmark script (``python benchmarks/X.py``, ``python -m benchmarks.X``) or the rl-zoo3 bridge
  (``python -m sb3_shiro.zoo``; in a subprocess, since importing rl_zoo3 replaces Gymnasium's TimeLimit). Nothing
  is run: the parse stops before the command starts, and the types that look at files (a folder that must exist)
  take any path. Lines with placeholders (``...``, ``RUN``, ``MODEL.zip``) are left out.
- The quick start's two commands (train, then plot) run as written but for a tiny budget.
- ``sb3-shiro --help`` and ``sb3-shiro train --help`` work.
- The quick start's command is the one ``make demo`` runs.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import io
import json
import os
import re
import runpy
import shlex
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAGES = sorted(
    [os.path.join(ROOT, "README.md")]
    + [p for p in glob.glob(os.path.join(ROOT, "docs", "**", "*.md"), recursive=True) if os.sep + "results" + os.sep not in p]
)
#: A placeholder in a command line: an upper-case word (RUN, MODEL, LOG_DIR, ENV), "..." or a [optional part].
PLACEHOLDER = re.compile(r"(?<![\w-])[A-Z][A-Z0-9_]+(?![a-z])|\.\.\.|\[")


def shell_blocks(path: str) -> list[tuple[int, str]]:
    """``(line, text)`` of every ```bash / ```sh / ```console block of a page, and of its blocks with no language
    (the pages quote a command above its output there)."""
    blocks, lines = [], open(path, encoding="utf-8").read().split("\n")
    i = 0
    while i < len(lines):
        fence = re.match(r"^(\s*)```(\S*)", lines[i])
        if fence:  # every fence opens a block, which the next fence line closes
            indent, language, start, body = len(fence.group(1)), fence.group(2), i + 1, []
            i += 1
            while i < len(lines) and not lines[i].strip().startswith("```"):
                body.append(lines[i][indent:])
                i += 1
            if language in ("bash", "sh", "shell", "console", ""):
                blocks.append((start + 1, "\n".join(body)))
        i += 1
    return blocks


def command_lines() -> list[tuple[str, list[str]]]:
    """``(where, argv)`` of every command line of the pages' shell blocks, continuations joined, comments and
    environment assignments and ``nice`` dropped; argv[0] is the program (``sb3-shiro``, ``python``, ...)."""
    found = []
    for path in PAGES:
        for line_no, block in shell_blocks(path):
            text = re.sub(r"\\\n\s*", " ", block)
            for offset, line in enumerate(text.split("\n")):
                line = line.strip()
                if line.startswith("$ "):
                    line = line[2:]
                try:
                    argv = shlex.split(line, comments=True)
                except ValueError:
                    continue
                while argv and re.match(r"^[A-Z_]+=", argv[0]):
                    argv = argv[1:]
                if argv[:1] == ["nice"]:
                    argv = argv[3:] if argv[1:2] == ["-n"] else argv[1:]
                if argv:
                    found.append((f"{os.path.relpath(path, ROOT)}:{line_no + offset}", argv))
    return found


class _Parsed(Exception):
    pass


@contextlib.contextmanager
def parse_only():
    """While it is active, a parser's ``parse_args`` parses (with file-system types loosened) and raises _Parsed."""
    from sb3_shiro.common import arguments

    looks_at_files = {arguments.existing_dir, arguments.existing_file}
    original = argparse.ArgumentParser.parse_args

    def loosen(parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if action.type in looks_at_files:
                action.type = str
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    loosen(sub)

    def parse_args(self, args=None, namespace=None):
        loosen(self)
        original(self, args, namespace)
        raise _Parsed()

    argparse.ArgumentParser.parse_args = parse_args
    try:
        yield
    finally:
        argparse.ArgumentParser.parse_args = original


def parse(run) -> str | None:
    """None if ``run()`` reached a successful parse, else argparse's message."""
    err = io.StringIO()
    try:
        with parse_only(), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            run()
    except _Parsed:
        return None
    except SystemExit as exit_:  # argparse's usage error (2), or --help (0)
        return None if exit_.code == 0 else err.getvalue().strip() or f"exit {exit_.code}"
    return "the command ran without parsing its arguments"


def checked(kind: str) -> list[tuple[str, list[str]]]:
    out = []
    for where, argv in command_lines():
        if PLACEHOLDER.search(" ".join(argv)):
            continue
        if kind == "cli" and (argv[0] == "sb3-shiro" or argv[:3] == ["python", "-m", "sb3_shiro"]):
            out.append((where, argv[1:] if argv[0] == "sb3-shiro" else argv[3:]))
        elif kind == "zoo" and argv[:3] == ["python", "-m", "sb3_shiro.zoo"]:
            out.append((where, argv[3:]))
        elif kind == "bench" and argv[0] == "python" and len(argv) > 1:
            if argv[1].startswith(("benchmarks/", "scripts/")) and argv[1].endswith(".py"):
                out.append((where, argv[1:]))
            elif argv[1:2] == ["-m"] and argv[2].startswith("benchmarks."):
                out.append((where, argv[1:]))
    return out


def test_the_pages_have_commands_to_check():
    """The collector finds the pages' commands (a broken collector would check nothing and pass)."""
    assert len(checked("cli")) >= 20 and len(checked("bench")) >= 20 and len(checked("zoo")) >= 8


@pytest.mark.parametrize("where,argv", checked("cli"), ids=lambda v: v if isinstance(v, str) else None)
def test_sb3_shiro_command_parses(where, argv):
    from sb3_shiro.cli import main

    assert parse(lambda: main(argv)) is None, f"{where}: sb3-shiro {shlex.join(argv)}"


@pytest.mark.parametrize("where,argv", checked("bench"), ids=lambda v: v if isinstance(v, str) else None)
def test_benchmark_command_parses(where, argv, monkeypatch):
    monkeypatch.chdir(ROOT)
    module = argv[0] == "-m"
    monkeypatch.setattr(sys, "argv", argv[1:] if module else argv)
    if module:
        monkeypatch.delitem(sys.modules, argv[1], raising=False)  # run as __main__, not the module imported before
        message = parse(lambda: runpy.run_module(argv[1], run_name="__main__", alter_sys=False))
    else:
        message = parse(lambda: runpy.run_path(os.path.join(ROOT, argv[0]), run_name="__main__"))
    assert message is None, f"{where}: python {shlex.join(argv)}\n{message}"


_ZOO_CHECK = r"""
import argparse, contextlib, io, json, sys
class Parsed(Exception):
    pass
original = argparse.ArgumentParser.parse_args
def parse_args(self, args=None, namespace=None):
    original(self, args, namespace)
    raise Parsed()
argparse.ArgumentParser.parse_args = parse_args
from sb3_shiro.zoo import main
out = []
for argv in json.load(sys.stdin):
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            main(argv)
        out.append("ran without parsing")
    except Parsed:
        out.append(None)
    except SystemExit as e:
        out.append(err.getvalue().strip() or str(e.code))
print(json.dumps(out))
"""


def test_zoo_commands_parse():
    """rl_zoo3's own parser reads every zoo line (after the bridge's --variant handling), in one subprocess."""
    lines = checked("zoo")
    result = subprocess.run(
        [sys.executable, "-c", _ZOO_CHECK],
        input=json.dumps([argv for _, argv in lines]),
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    messages = json.loads(result.stdout.strip().splitlines()[-1])
    bad = [f"{where}: python -m sb3_shiro.zoo {shlex.join(argv)}: {m}" for (where, argv), m in zip(lines, messages) if m]
    assert not bad, "\n".join(bad)


def test_help_works(capsys):
    from sb3_shiro.cli import main

    for argv in (["--help"], ["train", "--help"]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 0
        assert "usage: sb3-shiro" in capsys.readouterr().out


def _quickstart_commands() -> list[list[str]]:
    page = os.path.join(ROOT, "docs", "quickstart.md")
    for _, block in shell_blocks(page):
        block = re.sub(r"\\\n\s*", " ", block)
        argvs = [shlex.split(line) for line in block.split("\n") if line.startswith("sb3-shiro ")]
        if len(argvs) == 2:
            return argvs
    raise AssertionError("the quick start has no block with its train and plot commands")


def test_quickstart_commands_run_on_a_tiny_budget(tmp_path, monkeypatch):
    """The quick start's train and plot, with --timesteps 300 (and the warm-up and evaluation to fit)."""
    from sb3_shiro.cli import main

    monkeypatch.chdir(tmp_path)
    train, plot = _quickstart_commands()
    assert train[1] == "train" and plot[1] == "plot"
    argv = train[1:]
    for flag, value in (("--timesteps", "300"), ("--eval-freq", "100")):
        argv[argv.index(flag) + 1] = value
    assert main([*argv, "--learning-starts", "100", "--eval-episodes", "1"]) == 0
    assert main(plot[1:]) == 0
    log_dir = argv[argv.index("--log-dir") + 1]
    assert os.path.exists(os.path.join(log_dir, "success_rate.png"))


def test_quickstart_command_is_make_demo():
    """The command the quick start shows by hand is the one the Makefile's demo target runs."""
    makefile = open(os.path.join(ROOT, "Makefile")).read()
    values = dict(re.findall(r"^(DEMO_\w+) \?= (\S+)$", makefile, re.M))
    recipe = re.search(r"^demo:.*\n((?:\t.*\n)+)", makefile, re.M).group(1)
    recipe = re.sub(r"\\\n\s*", " ", recipe).replace("$(VENV)/bin/", "")
    recipe = re.sub(r"\$\((DEMO_\w+)\)", lambda m: values[m.group(1)], recipe)
    made = [shlex.split(line) for line in recipe.strip().split("\n")]
    assert made == _quickstart_commands()
