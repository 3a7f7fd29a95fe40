"""The link checker that make docs runs on the built site (scripts/check_links.py) catches broken internal links."""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts"))

import check_links  # noqa: E402


def _site(root, pages: dict[str, str]) -> str:
    for name, body in pages.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"<html><body>{body}</body></html>")
    return str(root)


def test_a_whole_site_passes(tmp_path, capsys):
    site = _site(
        tmp_path,
        {
            "index.html": '<a href="guide/kl.html#soft">soft</a> <a href="https://example.org/x">out</a> <img src="img/a.png">',
            "guide/kl.html": '<h2 id="soft">Soft</h2><a href="../index.html">home</a><a href="#soft">here</a>',
            "img/a.png": "",
        },
    )
    assert check_links.main([site]) == 0
    assert "4 internal links, none broken" in capsys.readouterr().out


def test_broken_files_anchors_and_escapes_are_reported(tmp_path, capsys):
    site = _site(
        tmp_path / "html",
        {
            "index.html": '<a href="guide/missing.html">a</a> <a href="guide/kl.html#nowhere">b</a> <img src="../../x.png">',
            "guide/kl.html": '<h2 id="soft">Soft</h2><a href="#hard">c</a>',
        },
    )
    assert check_links.main([site]) == 1
    err = capsys.readouterr().err
    assert "index.html: guide/missing.html: no such file" in err
    assert "index.html: guide/kl.html#nowhere: no id 'nowhere' in guide/kl.html" in err
    assert "index.html: ../../x.png: points outside the site" in err
    assert "guide/kl.html: #hard: no id 'hard' in guide/kl.html" in err
    assert "4 of 4 internal links broken" in err


def test_no_site(tmp_path, capsys):
    assert check_links.main([str(tmp_path)]) == 2
    assert "run make docs first" in capsys.readouterr().err
