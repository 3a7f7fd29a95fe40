"""The documentation's Python code blocks run as tests: every ```python block of README.md and of the site's pages
(docs/), in order, one namespace per page, through Sybil. The blocks are written with the budgets a user would run;
a hidden set-up shrinks them for the tests (docs_budget.py says how, and docs/development.md repeats it).
"""

from __future__ import annotations

try:
    from sybil import Sybil
    from sybil.parsers.myst import PythonCodeBlockParser, SkipParser
except ImportError:  # the dev extra brings Sybil (Python 3.11+); without it the documentation is not run
    Sybil = None

if Sybil is not None:
    from tests.docs_budget import setup_page, teardown_page

    pytest_collect_file = Sybil(
        parsers=[PythonCodeBlockParser(), SkipParser()],
        patterns=[
            "README.md",
            "docs/*.md",
            "docs/guide/*.md",
            "docs/envs/*.md",
            "docs/studies/*.md",
            "docs/api/*.md",
        ],
        setup=setup_page,
        teardown=teardown_page,
        name="docs",
    ).pytest()
