"""The wheel carries the zoo configs: built from this checkout, installed into a fresh venv, it trains a tiny zoo run
from a folder with no checkout in it (``sb3-shiro zoo train``), on the ``hsac.yml`` it finds inside the installed
package.

No network: the wheel is built with this venv's setuptools (``--no-build-isolation``) and installed without its
dependencies, which the fresh venv reads from this one's site-packages. Skipped where that tooling is missing.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What the wheel is built from (the rest of the checkout is not in it).
SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE", "NOTICE", "sb3_shiro", "zoo_configs")


def _missing_tooling() -> str | None:
    """Why the wheel cannot be built and installed here without a network, or None."""
    try:
        setuptools = tuple(int(p) for p in importlib.metadata.version("setuptools").split(".")[:2])
    except importlib.metadata.PackageNotFoundError:
        return "setuptools is not installed"
    if setuptools < (70, 1):
        return "this setuptools has no bdist_wheel of its own (70.1 has)"
    if importlib.util.find_spec("rl_zoo3") is None:
        return "the zoo extra (rl_zoo3) is not installed"
    import pip

    if tuple(int(p) for p in pip.__version__.split(".")[:2]) < (22, 3):
        return f"pip {pip.__version__} has no --python (22.3 has)"
    return None


def _run(args: list, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args}\n--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}"
    return proc


@pytest.mark.skipif(_missing_tooling() is not None, reason=str(_missing_tooling()))
def test_the_installed_wheel_finds_its_zoo_configs(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(
            ROOT / name,
            source / name,
            **({"ignore": shutil.ignore_patterns("__pycache__")} if copy is shutil.copytree else {}),
        )
    wheels = tmp_path / "wheels"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q", "-w", wheels, source],
        tmp_path,
    )
    (wheel,) = wheels.glob("sb3_shiro-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    assert {f"sb3_shiro/zoo_configs/{algo}.yml" for algo in ("hsac", "sac", "tqc", "crossq")} <= names

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp_path)
    python = venv / "bin" / "python"
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).stdout.strip())
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # torch, SB3, rl_zoo3: this venv's
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "-q", wheel], tmp_path)

    away = tmp_path / "elsewhere"  # no checkout here, nor above it
    away.mkdir()
    located = _run([python, "-c", "import sb3_shiro.zoo as z; print(z.__file__); print(z.CONFIG_DIR)"], away).stdout.split()
    assert located == [str(site / "sb3_shiro" / "zoo.py"), str(site / "sb3_shiro" / "zoo_configs")]
    hyperparams = ["learning_starts:50", "buffer_size:500", "batch_size:16", "policy_kwargs:dict(net_arch=[8])"]
    args = ["zoo", "train", "--algo", "hsac", "--env", "ShiroPointMaze-v0", "-n", "120", "--seed", "0"]  # the wheel's script
    out = _run([venv / "bin" / "sb3-shiro", *args, "--hyperparams", *hyperparams, "--eval-freq", "-1", "-f", "logs"], away)
    assert f"using the shipped config {site / 'sb3_shiro' / 'zoo_configs' / 'hsac.yml'}" in out.stdout
    assert list((away / "logs" / "hsac").glob("ShiroPointMaze-v0_*/ShiroPointMaze-v0.zip")), out.stdout[-2000:]
