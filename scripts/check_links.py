"""Check the built documentation's internal links: every ``href`` and ``src`` of every HTML page that points into
the site must name a file that exists there and, with a ``#fragment``, an element of that page with that id.

    python scripts/check_links.py build/docs/html

Links to other sites (``https:``, ``mailto:`` ...) are not followed. Exits 1 and lists every broken link (page,
link, why) if any is broken, else prints how many it checked.
"""

from __future__ import annotations

import argparse
import os
import sys
from html.parser import HTMLParser
from urllib.parse import unquote, urlsplit


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name in ("id", "name"):
                self.ids.add(value)
            elif name in ("href", "src") and not (tag == "link" and dict(attrs).get("rel") in ("canonical",)):
                self.links.append(value)


def read_page(path: str) -> _Page:
    page = _Page()
    with open(path, encoding="utf-8") as f:
        page.feed(f.read())
    return page


def broken_links(root: str) -> tuple[list[tuple[str, str, str]], int]:
    """``([(page, link, why), ...], number of links checked)`` for the HTML site under ``root``."""
    root = os.path.abspath(root)
    pages: dict[str, _Page] = {}
    for folder, _, files in os.walk(root):
        for name in files:
            if name.endswith(".html"):
                path = os.path.join(folder, name)
                pages[path] = read_page(path)
    broken, checked = [], 0
    for path, page in sorted(pages.items()):
        for link in page.links:
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "javascript:", "data:")):
                continue
            checked += 1
            target = os.path.normpath(os.path.join(os.path.dirname(path), unquote(parts.path))) if parts.path else path
            if os.path.isdir(target):
                target = os.path.join(target, "index.html")
            if not target.startswith(root + os.sep) and target != root:
                broken.append((os.path.relpath(path, root), link, "points outside the site"))
            elif not os.path.exists(target):
                broken.append((os.path.relpath(path, root), link, "no such file"))
            elif parts.fragment and target.endswith(".html"):
                ids = pages[target].ids if target in pages else read_page(target).ids
                if unquote(parts.fragment) not in ids:
                    broken.append(
                        (os.path.relpath(path, root), link, f"no id {parts.fragment!r} in {os.path.relpath(target, root)}")
                    )
    return broken, checked


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("site", help="the built HTML site (make docs writes build/docs/html)")
    args = parser.parse_args(argv)
    if not os.path.isfile(os.path.join(args.site, "index.html")):
        print(f"check_links: {args.site!r} holds no built site (no index.html): run make docs first", file=sys.stderr)
        return 2
    broken, checked = broken_links(args.site)
    for page, link, why in broken:
        print(f"{page}: {link}: {why}", file=sys.stderr)
    if broken:
        print(f"check_links: {len(broken)} of {checked} internal links broken", file=sys.stderr)
        return 1
    print(f"check_links: {checked} internal links, none broken")
    return 0


if __name__ == "__main__":
    sys.exit(main())
