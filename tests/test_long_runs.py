"""benchmarks/long_runs.sh: what a lane does with each run folder, against a stand-in for the pinned ``sb3-shiro``.

The stand-in records every call and writes what a real run leaves (``config.json``, a checkpoint, ``done.json`` at
the steps asked for), so the lane's decisions (skip, resume, continue to a larger budget, start, restart a run lost
before its first checkpoint, stop the lane when a run ends short) are checked without training anything.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "long_runs.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("bash") is None or shutil.which("git") is None or sys.platform == "win32",
    reason="long_runs.sh needs bash and git",
)

# The stand-in: appends its arguments to CALLS, then plays a run that reaches --timesteps (or stops short of it
# when the run folder holds a file named stop_short).
FAKE_SB3_SHIRO = """#!/usr/bin/env bash
echo "$*" >>"$CALLS"
dir="" steps=""
while [ $# -gt 0 ]; do
    case $1 in
    --resume|--log-dir) dir=$2; shift ;;
    --timesteps) steps=$2; shift ;;
    esac
    shift
done
mkdir -p "$dir/checkpoints/step_$steps"
[ -e "$dir/config.json" ] || echo '{}' >"$dir/config.json"
[ -e "$dir/stop_short" ] || echo "{\\"timesteps\\": $steps}" >"$dir/done.json"
"""


@pytest.fixture()
def bench(tmp_path: Path) -> Path:
    """A BENCH folder whose pinned code (CODE) is a one-commit git repository with the stand-in as its sb3-shiro."""
    code = tmp_path / "code"
    (code / ".venv" / "bin").mkdir(parents=True)
    fake = code / ".venv" / "bin" / "sb3-shiro"
    fake.write_text(FAKE_SB3_SHIRO)
    fake.chmod(0o755)
    git = ["git", "-C", str(code), "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "-A"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "pin"], check=True)
    return tmp_path


def run_folder(bench: Path, variant: str, seed: int) -> Path:
    return bench / "runs" / "study" / "Env-v0" / variant / f"seed_{seed}"


def make_run(bench: Path, variant: str, seed: int, checkpoint: int | None = None, done: int | None = None) -> Path:
    """A run folder as a real run leaves it: config.json, optionally a checkpoint and done.json."""
    folder = run_folder(bench, variant, seed)
    folder.mkdir(parents=True)
    (folder / "config.json").write_text("{}")
    if checkpoint is not None:
        (folder / "checkpoints" / f"step_{checkpoint}").mkdir(parents=True)
    if done is not None:
        (folder / "done.json").write_text(json.dumps({"timesteps": done}))
    return folder


def long_runs(bench: Path, lanes: str, *args: str) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "BENCH": str(bench),
        "CODE": str(bench / "code"),
        "LANES": lanes,
        "CALLS": str(bench / "calls.txt"),
    }
    return subprocess.run(["bash", str(SCRIPT), "push_fall", *args], env=env, capture_output=True, text=True, timeout=60)


def calls(bench: Path) -> list[str]:
    path = bench / "calls.txt"
    return path.read_text().splitlines() if path.exists() else []


def log_lines(bench: Path) -> list[str]:
    """The lanes' log without its time stamps."""
    return [line.split(" ", 1)[1] for line in (bench / "lanes.log").read_text().splitlines()]


def test_lane_skips_resumes_continues_and_starts(bench: Path) -> None:
    make_run(bench, "a", 0, checkpoint=300, done=300)  # finished at its budget: left alone
    b = make_run(bench, "b", 0, checkpoint=100, done=100)  # finished, budget now larger: continued
    c = make_run(bench, "c", 0, checkpoint=50)  # interrupted: resumed
    lanes = "study:Env-v0:a:0:300 study:Env-v0:b:0:300 study:Env-v0:c:0:300 study:Env-v0:d:3:300"
    result = long_runs(bench, lanes, "lane", "0")
    assert result.returncode == 0, result.stderr
    d = run_folder(bench, "d", 3)
    pin = subprocess.run(["git", "-C", str(bench / "code"), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    assert calls(bench) == [
        f"train --resume {b} --timesteps 300",
        f"train --resume {c} --timesteps 300",
        f"train --env Env-v0 --variant d --seed 3 --timesteps 300 --threads 1 --checkpoint-every 25000 "
        f"--eval-freq 50000 --eval-episodes 10 --log-dir {d}",
    ]
    assert log_lines(bench) == [
        "study Env-v0 b seed 0: continue from 100 to 300 steps",
        "study Env-v0 b seed 0: done",
        "study Env-v0 c seed 0: resume",
        "study Env-v0 c seed 0: done",
        f"study Env-v0 d seed 3: start ({pin.stdout.strip()})",
        "study Env-v0 d seed 3: done",
    ]
    for folder in (b, c, d):
        assert json.loads((folder / "done.json").read_text()) == {"timesteps": 300}


def test_run_lost_before_its_first_checkpoint_restarts_from_zero(bench: Path) -> None:
    lost = make_run(bench, "a", 0)  # config.json, no checkpoint
    (lost / "stdout.log").write_text("killed\n")
    result = long_runs(bench, "study:Env-v0:a:0:200", "lane", "0")
    assert result.returncode == 0, result.stderr
    assert len(calls(bench)) == 1 and calls(bench)[0].startswith("train --env Env-v0 --variant a --seed 0 --timesteps 200")
    kept = [p for p in lost.parent.iterdir() if p.name.startswith("seed_0.lost_")]
    assert len(kept) == 1 and (kept[0] / "stdout.log").read_text() == "killed\n"
    assert "study Env-v0 a seed 0: no checkpoint, restarted from step 0" in log_lines(bench)


def test_lane_stops_when_a_run_ends_short_of_its_budget(bench: Path) -> None:
    a = make_run(bench, "a", 0, checkpoint=100, done=100)
    (a / "stop_short").write_text("")  # the stand-in then leaves done.json at 100
    result = long_runs(bench, "study:Env-v0:a:0:300 study:Env-v0:b:0:300", "lane", "0")
    assert result.returncode == 1
    assert calls(bench) == [f"train --resume {a} --timesteps 300"]  # the lane's next run is not started
    assert log_lines(bench)[-1] == "study Env-v0 a seed 0: stopped short of 300 steps, lane ends"


def test_status_tells_a_run_to_continue_from_a_finished_one(bench: Path) -> None:
    make_run(bench, "a", 0, checkpoint=300, done=300)
    make_run(bench, "b", 0, checkpoint=100, done=100)
    make_run(bench, "c", 0, checkpoint=50)
    lanes = "study:Env-v0:a:0:300 study:Env-v0:b:0:300;study:Env-v0:c:0:300 study:Env-v0:d:0:300"
    result = long_runs(bench, lanes, "status")
    assert result.returncode == 0, result.stderr
    states = [line.split(": ", 1)[1].split(", no log yet")[0] for line in result.stdout.splitlines()]
    assert states == [
        "finished",
        "finished at 100, short of 300 (its lane continues it)",
        "stopped",
        "not started",
    ]
    assert calls(bench) == []


@pytest.mark.parametrize("args", [(), ("push_fall", "bogus"), ("no_such_plan", "status")])
def test_usage_prints_the_whole_header(args: tuple[str, ...]) -> None:
    """A call the script cannot read prints its header, every line of it, and exits 2."""
    result = subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True, timeout=60)
    header = []
    for line in SCRIPT.read_text().splitlines()[1:]:
        if not line.startswith("#"):
            break
        header.append(line)
    assert result.returncode == 2
    assert result.stdout.splitlines() == header
    assert "grid" in result.stdout and "seed_N" in header[-1]


def test_finished_run_without_a_checkpoint_is_not_redone_when_its_budget_is_raised(bench: Path) -> None:
    a = make_run(bench, "a", 0, done=100)  # finished, no checkpoint to continue from
    result = long_runs(bench, "study:Env-v0:a:0:300 study:Env-v0:b:0:300", "lane", "0")
    assert result.returncode == 1
    assert calls(bench) == []  # neither restarted from step 0 nor the next run started
    assert json.loads((a / "done.json").read_text()) == {"timesteps": 100}
    assert [p.name for p in a.parent.iterdir()] == ["seed_0"]  # not set aside
    assert log_lines(bench) == [
        "study Env-v0 a seed 0: finished at 100 steps without a checkpoint, cannot continue to 300, lane ends"
    ]


def test_status_and_resume_see_a_run_alive_in_either_command_line(bench: Path) -> None:
    """A run is alive whether its folder ends the command line (a start's ``--log-dir DIR``) or is followed by more
    (a resume's ``--resume DIR --timesteps N``); a process on seed_10 is not one on seed_1, and a variant's + is
    matched as written."""
    resumed = make_run(bench, "a+low=crossq", 1, checkpoint=50)
    started = make_run(bench, "b", 1, checkpoint=50)
    make_run(bench, "c", 1, checkpoint=50)  # nothing on it: stopped
    decoy = make_run(bench, "c", 10, checkpoint=50)
    sleep = [sys.executable, "-c", "import time; time.sleep(60)", "train"]
    procs = [
        subprocess.Popen([*sleep, "--resume", str(resumed), "--timesteps", "300"]),
        subprocess.Popen([*sleep, "--timesteps", "300", "--log-dir", str(started)]),
        subprocess.Popen([*sleep, "--resume", str(decoy), "--timesteps", "300"]),
    ]
    try:
        lanes = "study:Env-v0:a+low=crossq:1:300;study:Env-v0:b:1:300;study:Env-v0:c:1:300"
        result = long_runs(bench, lanes, "status")
        assert result.returncode == 0, result.stderr
        states = [line.split(": ", 1)[1].split(", no log yet")[0] for line in result.stdout.splitlines()]
        assert states == ["running", "running", "stopped"]
        # resume starts no second writer on a live run (the third lane, c seed 1, is free and is started)
        (bench / "code" / ".venv" / "bin" / "sb3-shiro").write_text("#!/usr/bin/env bash\nexit 0\n")
        result = long_runs(bench, lanes, "resume")
        assert result.returncode == 0, result.stderr
        out = result.stdout.splitlines()
        assert out[0] == f"lane 0: already running (a process on {resumed})"
        assert out[1] == f"lane 1: already running (a process on {started})"
        assert out[2].startswith("lane 2: pid ")
    finally:
        for p in procs:
            p.kill()
            p.wait()
