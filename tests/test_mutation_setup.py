"""The mutation testing set-up (``make mutate``, not run by CI) stays runnable: ``[tool.mutmut]`` is the union of
the per-module selections, every mapped file exists, and ``scripts/mutate.py`` writes a scratch ``pyproject.toml``
whose ``[tool.mutmut]`` names one module and its tests, the rest of the project's file kept."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: pytest's tomli
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.fspath(ROOT / "scripts"))

import mutate  # noqa: E402

PYPROJECT_TEXT = (ROOT / "pyproject.toml").read_text()
PYPROJECT = tomllib.loads(PYPROJECT_TEXT)
MAPPING = mutate.mapping(PYPROJECT)


def test_the_plain_mutmut_table_is_the_union_of_the_modules_selections():
    table = PYPROJECT["tool"]["mutmut"]
    assert table["only_mutate"] == list(MAPPING)
    union = list(dict.fromkeys(test for tests in MAPPING.values() for test in tests))
    assert table["pytest_add_cli_args_test_selection"] == union


@pytest.mark.parametrize("module", list(MAPPING))
def test_each_mapped_module_and_test_file_exists(module):
    assert (ROOT / module).is_file()
    assert MAPPING[module], f"{module} has no test files"
    for test in MAPPING[module]:
        assert (ROOT / test).is_file(), test


def test_the_scratch_pyproject_names_one_module_and_its_tests():
    module = "sb3_shiro/learners/td3.py"
    table = mutate.module_table(PYPROJECT, module)
    text = mutate.without_table(PYPROJECT_TEXT, "tool.mutmut").rstrip("\n") + "\n\n" + mutate.toml_table("tool.mutmut", table)
    scratch = tomllib.loads(text)
    assert scratch["tool"]["mutmut"]["only_mutate"] == [module]
    assert scratch["tool"]["mutmut"]["pytest_add_cli_args_test_selection"] == MAPPING[module]
    # the project's other mutmut settings, and its other tables, are kept
    for key in ("source_paths", "pytest_add_cli_args", "process_isolation"):
        assert scratch["tool"]["mutmut"][key] == PYPROJECT["tool"]["mutmut"][key]
    assert scratch["project"] == PYPROJECT["project"]
    assert scratch["tool"]["sb3-shiro"] == PYPROJECT["tool"]["sb3-shiro"]
    assert PYPROJECT_TEXT.count("[tool.mutmut]") == 1 and text.count("[tool.mutmut]") == 1


def test_an_unmapped_module_is_refused_with_the_mapped_ones(capsys):
    with pytest.raises(SystemExit) as exit_info:
        mutate.main(["sb3_shiro/hsac/hsac.py"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "'sb3_shiro/hsac/hsac.py' has no tests in [tool.sb3-shiro.mutation-tests]; mapped: " in err
    assert "sb3_shiro/hsac/segments.py" in err
