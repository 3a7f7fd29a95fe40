"""``{cli-help} train``: the help text ``sb3-shiro train --help`` prints, rendered at build time from the parser,
so the command-line page cannot drift from the options."""

from __future__ import annotations

import argparse
import contextlib
import io
import os

from docutils import nodes
from docutils.parsers.rst import Directive


def help_text(command: str) -> str:
    from sb3_shiro.cli import build_parser

    parser = build_parser()
    if command:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[command]
    out = io.StringIO()
    # a fixed width, so the text does not depend on the terminal the build runs in
    with contextlib.redirect_stdout(out), _columns(100):
        parser.print_help()
    return out.getvalue().rstrip()


@contextlib.contextmanager
def _columns(width: int):
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width)
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


class CliHelp(Directive):
    optional_arguments = 1
    has_content = False

    def run(self):
        command = self.arguments[0] if self.arguments else ""
        text = help_text(command)
        prompt = f"$ sb3-shiro {command} --help".replace("  ", " ")
        block = nodes.literal_block(text=f"{prompt}\n{text}", language="text")
        return [block]


def setup(app):
    app.add_directive("cli-help", CliHelp)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
