"""Mutation testing of one module against its own tests: ``make mutate MODULE=sb3_shiro/hsac/segments.py``.

mutmut reads one selection from ``[tool.mutmut]`` of the pyproject.toml in its working directory: the modules
it mutates (``only_mutate``) and the tests it runs (``pytest_add_cli_args_test_selection``). The project's
table holds every core module with the union of their tests; ``[tool.sb3-shiro.mutation-tests]`` maps each
module to its own test files. This script runs mutmut for one module of that mapping in a scratch copy of
the tree (``build/mutate/<module>/``: sb3_shiro, tests and a pyproject.toml whose ``[tool.mutmut]`` names that
module and its tests), so a run neither touches the work tree nor mixes results with another module's, then
prints the module's score, killed / generated (survivors, "no tests" and timeouts count against it), and
the diff of every surviving mutant. See docs/development_mutation.md.

    python scripts/mutate.py sb3_shiro/hsac/segments.py [--max-children 1]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: pytest's tomli
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SCRATCH = ROOT / "build" / "mutate"
#: what the scratch tree holds besides its pyproject.toml (mutmut copies these into its mutants/ folder)
COPIED = ("sb3_shiro", "tests")


def mapping(pyproject: dict) -> dict[str, list[str]]:
    return pyproject["tool"]["sb3-shiro"]["mutation-tests"]


def module_table(pyproject: dict, module: str) -> dict:
    """The project's ``[tool.mutmut]`` with the module and its tests as the selection."""
    tests = mapping(pyproject)[module]
    table = dict(pyproject["tool"]["mutmut"])
    table["only_mutate"] = [module]
    table["pytest_add_cli_args_test_selection"] = list(tests)
    return table


def toml_table(name: str, table: dict) -> str:
    """A flat TOML table of strings, numbers, booleans and lists of them (JSON's spelling is TOML's there)."""
    lines = [f"[{name}]"]
    for key, value in table.items():
        lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


def without_table(text: str, name: str) -> str:
    """``text`` (a TOML file) without the table ``[name]`` (its header up to the next header)."""
    return re.sub(rf"(?ms)^\[{re.escape(name)}\]\n.*?(?=^\[|\Z)", "", text)


def sync(src: Path, dst: Path) -> None:
    """``dst`` a fresh copy of ``src``, without Python's caches."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


def results(workdir: Path, module: str, mutmut: str) -> dict[str, str]:
    """mutmut's verdict of every mutant of ``module`` (``mutmut results --all true``)."""
    out = subprocess.run([mutmut, "results", "--all", "true"], cwd=workdir, check=True, capture_output=True, text=True)
    prefix = module.removesuffix(".py").replace("/", ".") + "."
    verdicts = {}
    for line in out.stdout.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep and name.startswith(prefix):
            verdicts[name] = status
    return verdicts


#: ``mutmut show`` for many mutants in one process (a process per mutant costs seconds each)
SHOW = """
import sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
path, *pairs = sys.argv[1:]
for name, status in zip(pairs[::2], pairs[1::2]):
    print(f"# {name}: {status}")
    print(get_diff_for_mutant(name, path=path).rstrip())
"""


def print_diffs(workdir: Path, module: str, verdicts: dict[str, str], mutmut: str) -> None:
    """Each mutant's diff against the module, as ``mutmut show`` prints it."""
    pairs = [item for pair in verdicts.items() for item in pair]
    shown = subprocess.run([sys.executable, "-c", SHOW, module, *pairs], cwd=workdir, capture_output=True, text=True)
    if shown.returncode == 0:
        print(shown.stdout.rstrip())
        return
    for name in verdicts:  # mutmut's own command, one at a time
        print(subprocess.run([mutmut, "show", name], cwd=workdir, capture_output=True, text=True).stdout.rstrip())


def pragma_lines(module: str) -> list[str]:
    return [
        f"{i}: {line.strip()}"
        for i, line in enumerate((ROOT / module).read_text().splitlines(), 1)
        if "# pragma: no mutate" in line
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("module", help="a module of [tool.sb3-shiro.mutation-tests], e.g. sb3_shiro/hsac/segments.py")
    parser.add_argument("--max-children", type=int, default=1, help="mutmut's workers (default 1)")
    args = parser.parse_args(argv)
    pyproject_text = (ROOT / "pyproject.toml").read_text()
    pyproject = tomllib.loads(pyproject_text)
    modules = mapping(pyproject)
    if args.module not in modules:
        parser.error(f"{args.module!r} has no tests in [tool.sb3-shiro.mutation-tests]; mapped: {sorted(modules)}")
    mutmut = shutil.which("mutmut", path=str(Path(sys.executable).parent)) or shutil.which("mutmut")
    if mutmut is None:
        parser.error("mutmut is not installed: pip install -c constraints.txt -e '.[dev]'")

    workdir = SCRATCH / Path(args.module).stem
    if workdir.exists():  # a fresh run: mutmut's cached verdicts would outlive changed tests
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        sync(ROOT / name, workdir / name)
    text = without_table(pyproject_text, "tool.mutmut").rstrip("\n") + "\n\n"
    (workdir / "pyproject.toml").write_text(text + toml_table("tool.mutmut", module_table(pyproject, args.module)))
    env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
    run = subprocess.run([mutmut, "run", "--max-children", str(args.max_children)], cwd=workdir, env=env)
    if run.returncode != 0:
        print(f"mutmut run failed ({run.returncode}); its files are in {workdir}", file=sys.stderr)
        return run.returncode

    verdicts = results(workdir, args.module, mutmut)
    counts = Counter(verdicts.values())
    # the diff of each mutant that no test killed; those that no test reached, by name (their function's tests)
    survivors = sorted(name for name, status in verdicts.items() if status not in ("killed", "no tests"))
    if survivors:
        print_diffs(workdir, args.module, {name: verdicts[name] for name in survivors}, mutmut)
    unreached = sorted(name for name, status in verdicts.items() if status == "no tests")
    if unreached:
        print(f"reached by no test of the selection ({len(unreached)}):")
        print("\n".join(f"    {name}" for name in unreached))
    generated, killed = len(verdicts), counts["killed"]
    marked = pragma_lines(args.module)
    print()
    print(f"{args.module} against {' '.join(modules[args.module])}")
    print("  " + ", ".join(f"{status}: {n}" for status, n in sorted(counts.items())))
    print(f"  marked lines (# pragma: no mutate): {len(marked)}")
    for line in marked:
        print(f"    {line}")
    score = killed / generated if generated else float("nan")
    print(f"  score: {killed} / {generated} killed = {score:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
