"""A user's mistake or the machine's fault, through the real entry point (``python -m sb3_shiro``): one or two
lines naming what and where, no traceback (``--debug`` or ``SB3_SHIRO_DEBUG=1`` shows it), status 2 for a usage
error and 1 otherwise, nothing half-made left behind, and a run folder that resumes once the fault is gone."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from sb3_shiro.checkpoints import complete_checkpoints

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CLI = [sys.executable, "-m", "sb3_shiro"]
RUN = [
    *("--env", "ShiroPointMaze-v0", "--variant", "hiro", "--net-arch", "8", "--learning-starts", "100"),
    *("--eval-freq", "300", "--eval-episodes", "1", "--checkpoint-every", "200", "--log-interval", "1"),
]
ENV = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"}


def sb3_shiro(*args: str, env: dict | None = None, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], cwd=ROOT, env=env or ENV, capture_output=True, text=True, timeout=timeout)


def assert_clean_failure(out: subprocess.CompletedProcess, status: int, *expected: str) -> None:
    """Status ``status``, no traceback, one or two lines on stderr holding every ``expected`` text."""
    lines = out.stderr.strip().splitlines()
    assert out.returncode == status and "Traceback" not in out.stderr, out.stderr[-3000:]
    assert 1 <= len(lines) <= 2, out.stderr
    for text in expected:
        assert text in out.stderr, out.stderr


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--env", "Nope-v0"], "unknown env 'Nope-v0'"),
        (["--env", "Pendulum-v1"], "--env Pendulum-v1 is not a goal env: its observation space is Box("),
        (["--env", "AntMaze_UMaze-v5", "--subgoal-key", "observation"], "--subgoal-limits 1 1 1"),
        (["--timesteps", "100"], "--timesteps 100 is at or below --learning-starts 2500"),
        (["--resume", "nowhere"], "--resume 'nowhere': no config.json there"),
        (["--timesteps", "many"], "argument --timesteps: expected an integer, got 'many'"),
    ],
    ids=["unknown-env", "not-a-goal-env", "missing-limits", "no-update", "not-a-run", "argparse"],
)
def test_usage_errors_exit_2_in_one_line_leaving_nothing(tmp_path, args, expected):
    run = tmp_path / "run"
    out = sb3_shiro("train", *args, "--log-dir", str(run))
    if args[-1] == "many":  # argparse's own usage error: its usage line and the error
        assert out.returncode == 2 and expected in out.stderr and "Traceback" not in out.stderr
    else:
        assert_clean_failure(out, 2, expected)
    assert not run.exists(), "nothing half-made"


def test_the_installed_console_script_fails_the_same_way(tmp_path):
    """``sb3-shiro`` as pip installs it (``sb3_shiro.cli:main``), not only ``python -m sb3_shiro``."""
    script = os.path.join(os.path.dirname(sys.executable), "sb3-shiro")
    if not os.path.exists(script):
        pytest.skip(f"no console script beside {sys.executable} (the package is not installed in this env)")
    run = tmp_path / "run"
    out = subprocess.run(
        [script, "train", "--env", "Pendulum-v1", "--log-dir", str(run)], env=ENV, capture_output=True, text=True
    )
    assert_clean_failure(out, 2, "sb3-shiro train: --env Pendulum-v1 is not a goal env")
    assert not run.exists()


def test_debug_shows_the_traceback():
    for args, env in ((["--debug"], ENV), ([], {**ENV, "SB3_SHIRO_DEBUG": "1"})):
        out = sb3_shiro("train", "--env", "Nope-v0", *args, env=env)
        assert out.returncode == 1 and "Traceback" in out.stderr and "BadOptions: unknown env" in out.stderr


@contextlib.contextmanager
def small_disk(path, size: str = "2m"):
    """A tmpfs of ``size`` at ``path`` (root only: skipped elsewhere)."""
    path.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)


def fill(disk, leave: int) -> None:
    """Fill ``disk`` (a tmpfs) but ``leave`` bytes."""
    free = shutil.disk_usage(disk).free
    with open(disk / "filler", "wb") as f:
        f.write(b"\0" * max(free - leave, 0))


@pytest.mark.slow  # two short runs and a resume in subprocesses
def test_a_full_disk_says_where_and_the_run_resumes_once_there_is_room(tmp_path):
    with small_disk(tmp_path / "disk") as disk:
        fill(disk, leave=0)
        out = sb3_shiro("train", *RUN, "--timesteps", "1000", "--log-dir", str(disk / "first"))
        assert_clean_failure(out, 1, "no space left on the device: ", f"{disk / 'first'}")
        assert not (disk / "first").exists(), "a run that failed before its config.json leaves nothing"
        os.remove(disk / "filler")
        fill(disk, leave=200_000)  # room for the config, the logs and the first checkpoint or so
        run = disk / "run"
        out = sb3_shiro("train", *RUN, "--timesteps", "1000", "--log-dir", str(run))
        assert_clean_failure(out, 1, f"no space left on the device: {run}", f"sb3-shiro train --resume {run}")
        assert not [n for n in os.listdir(run / "checkpoints") if n.startswith(".tmp")], "no half-written checkpoint"
        os.remove(disk / "filler")
        out = sb3_shiro("train", "--resume", str(run))
        assert out.returncode == 0, out.stderr[-3000:]
        assert (run / "done.json").exists()


def make_immutable(path, on: bool) -> bool:
    """``chattr +i`` (root) or ``chmod a-w`` (others) on ``path``; whether writes into it now fail."""
    if os.geteuid() == 0:
        return subprocess.run(["chattr", "+i" if on else "-i", str(path)], capture_output=True).returncode == 0
    os.chmod(path, 0o555 if on else 0o755)
    return True


def test_a_read_only_folder_is_named(tmp_path):
    parent = tmp_path / "read_only"
    parent.mkdir()
    if not make_immutable(parent, True):
        pytest.skip("cannot make a folder read-only here")
    try:
        out = sb3_shiro("train", *RUN, "--timesteps", "1000", "--log-dir", str(parent / "run"))
    finally:
        make_immutable(parent, False)
    assert_clean_failure(out, 1, f"{parent / 'run'}")
    assert ("operation not permitted" in out.stderr) or ("permission denied" in out.stderr)
    assert os.listdir(parent) == []


def _default_sigint() -> None:
    """SIGINT's default in the child: a suite started in the background (``cmd &``, nohup) ignores SIGINT, the
    child would inherit that, and Python raises no KeyboardInterrupt for an ignored signal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(run, steps: str = "100000") -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, "train", *RUN, "--timesteps", steps, "--log-dir", str(run)],
        cwd=ROOT,
        env={**ENV, "PYTHONFAULTHANDLER": "1"},  # SIGABRT then shows where a process that does not end is
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )


def _wait_for_checkpoint(proc: subprocess.Popen, run, step: int = 200) -> None:
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        done = complete_checkpoints(str(run / "checkpoints"))
        if done and done[-1][0] >= step:
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"no checkpoint at {step} steps: {proc.communicate()[1][-2000:]}")


@pytest.mark.slow  # a run in a subprocess, made read-only mid-run, then resumed
def test_a_folder_made_immutable_mid_run_is_named_and_resumes(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("chattr +i needs root")
    run = tmp_path / "run"
    proc = _start(run, steps="1000")
    _wait_for_checkpoint(proc, run)
    if not make_immutable(run, True):
        proc.kill()
        pytest.skip("chattr +i does not work here")
    try:
        _, stderr = proc.communicate(timeout=240)
    finally:
        make_immutable(run, False)
    out = subprocess.CompletedProcess(proc.args, proc.returncode, "", stderr)
    assert_clean_failure(out, 1, "operation not permitted", f"{run}", f"sb3-shiro train --resume {run}")
    out = sb3_shiro("train", "--resume", str(run))
    assert out.returncode == 0 and (run / "done.json").exists(), out.stderr[-3000:]


@pytest.mark.slow  # a run in a subprocess whose folder is removed mid-run
def test_a_folder_removed_mid_run_is_named(tmp_path):
    run = tmp_path / "run"
    proc = _start(run)
    _wait_for_checkpoint(proc, run)
    shutil.rmtree(run)
    _, stderr = proc.communicate(timeout=240)
    out = subprocess.CompletedProcess(proc.args, proc.returncode, "", stderr)
    assert_clean_failure(out, 1, f"no such file or folder: {run}")


@pytest.mark.slow  # a run in a subprocess, interrupted
def test_an_interrupted_run_says_how_to_go_on(tmp_path):
    run = tmp_path / "run"
    proc = _start(run)
    _wait_for_checkpoint(proc, run)
    proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        pytest.fail(f"no exit after SIGINT; the process's threads:\n{proc.communicate()[1][-5000:]}")
    out = subprocess.CompletedProcess(proc.args, proc.returncode, "", stderr)
    assert_clean_failure(out, 130, "sb3-shiro train: interrupted", f"sb3-shiro train --resume {run}")
