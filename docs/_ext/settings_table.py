"""``{settings-table}``: the levels' settings of ``sb3_shiro.hsac.config.SETTINGS`` as a table (keyword, the
``LevelSpec`` field it sets, default, the level kinds that read it, what it sets), made from the table itself when
the site is built, so the page cannot drift from the code."""

from __future__ import annotations

from docutils import nodes
from docutils.parsers.rst import Directive

HEADER = ("keyword", "LevelSpec field", "default", "read by", "what it sets")


def default_text(setting) -> str:
    """A setting's default in words: a per-level one left at None takes the variant's preset, else the spec's."""
    from sb3_shiro.hsac.levels import VARIANTS
    from sb3_shiro.learners import LevelSpec

    if setting.default is None and setting.per_level:
        spec = repr(getattr(LevelSpec, setting.field))
        in_presets = any(k in preset for preset in VARIANTS.values() for k in setting.keywords)
        return f"the variant's, else {spec}" if in_presets else spec
    if setting.default is None:
        return "None"
    return repr(setting.default)


def rows() -> list[tuple[list[str], str, str, str, str]]:
    from sb3_shiro.hsac.config import SETTINGS

    return [
        (list(s.keywords), s.field, default_text(s), s.applies_to, s.help + (f"; one of {s.choices}" if s.choices else ""))
        for s in SETTINGS
    ]


def _cell(*children: nodes.Node) -> nodes.entry:
    return nodes.entry("", nodes.paragraph("", "", *children))


def _literals(names: list[str]) -> list[nodes.Node]:
    out: list[nodes.Node] = []
    for i, name in enumerate(names):
        if i:
            out.append(nodes.Text(", "))
        out.append(nodes.literal(name, name))
    return out


class SettingsTable(Directive):
    has_content = False

    def run(self):
        table = nodes.table()
        group = nodes.tgroup(cols=len(HEADER))
        table += group
        for width in (18, 14, 14, 24, 30):
            group += nodes.colspec(colwidth=width)
        head = nodes.thead()
        head += nodes.row("", *(_cell(nodes.Text(title)) for title in HEADER))
        group += head
        body = nodes.tbody()
        for keywords, field, default, applies_to, help_text in rows():
            body += nodes.row(
                "",
                _cell(*_literals(keywords)),
                _cell(nodes.literal(field, field)),
                _cell(nodes.literal(default, default) if not default.startswith("the ") else nodes.Text(default)),
                _cell(nodes.Text(applies_to)),
                _cell(nodes.Text(help_text)),
            )
        group += body
        return [table]


def setup(app):
    app.add_directive("settings-table", SettingsTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
