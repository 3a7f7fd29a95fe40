"""Writing files so that a failure says where: atomic JSON files, and OSErrors that name their path.

A failed ``write()`` or ``flush()`` (a full disk, a folder made read-only or removed mid-run) raises an
``OSError`` that names no file; ``naming(path)`` re-raises it naming the file being written, so that the
message a user sees says where.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from typing import Any

#: The suffix of the temporary a file is written to before it is renamed over the file (``replacing``).
TMP_SUFFIX = ".tmp"


@contextlib.contextmanager
def naming(path: str) -> Iterator[None]:
    """Re-raise an ``OSError`` without a file name (as a failed write raises) as the same error naming ``path``."""
    try:
        yield
    except OSError as err:
        if err.filename is None and err.errno is not None:
            raise OSError(err.errno, err.strerror, path) from err
        raise


def read_json(path: str) -> dict[str, Any] | None:
    """The JSON file at ``path``, or None where there is none."""
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def temporary(path: str) -> str:
    """The temporary ``path`` is written to (``replacing``'s default): what a writer killed mid-write leaves."""
    return path + TMP_SUFFIX


@contextlib.contextmanager
def replacing(path: str, tmp: str | None = None) -> Iterator[str]:
    """Yield ``tmp`` (default ``temporary(path)``) to write, then rename it over ``path``: a kill leaves the old file
    or the new one, a failure leaves no temporary and raises an ``OSError`` naming ``path``."""
    tmp = temporary(path) if tmp is None else tmp
    try:
        with naming(path):
            yield tmp
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def write_json(path: str, data: dict[str, Any]) -> None:
    """Write ``data`` atomically (``replacing``), fsynced."""
    with replacing(path) as tmp, open(tmp, "w") as f:
        json.dump(data, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
