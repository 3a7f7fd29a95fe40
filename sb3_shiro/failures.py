"""What the command line says when a command fails: one line naming what and where, a second with what to do,
and the exit status (2 for a usage error), instead of a traceback (``--debug`` or ``SB3_SHIRO_DEBUG=1`` shows it)."""

from __future__ import annotations

import contextlib
import errno
import os
import threading
from collections.abc import Iterator
from typing import NamedTuple

from sb3_shiro.common.run_files import CONFIG_FILE, DONE_FILE
from sb3_shiro.runs import BadOptions, RunRefused

#: The environment variable that, set to 1, makes the command line show the traceback of a failure.
DEBUG_VARIABLE = "SB3_SHIRO_DEBUG"
USAGE_STATUS, FAILURE_STATUS, INTERRUPTED_STATUS = 2, 1, 130
#: What an OSError's errno means for a run's files.
_OS_ERRORS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied (not writable?)",
    errno.EPERM: "operation not permitted (a read-only or immutable folder?)",
    errno.ENOENT: "no such file or folder",
    errno.ENOTDIR: "not a folder",
}


class Failure(NamedTuple):
    """A failed command as the user sees it: the message's lines and the exit status."""

    lines: list[str]
    status: int


def describe(err: BaseException, log_dir: str | None = None) -> Failure:
    """The message and exit status of a command that raised ``err`` (``log_dir``: the run folder it wrote, if
    one; a hint to resume it is given where it holds an unfinished run)."""
    if isinstance(err, BadOptions):
        return Failure([str(err)], USAGE_STATUS)
    if isinstance(err, RunRefused):
        return Failure([str(err)], FAILURE_STATUS)
    if isinstance(err, KeyboardInterrupt):
        return Failure(["interrupted", *_resume_hint(log_dir)], INTERRUPTED_STATUS)
    if isinstance(err, OSError) and err.errno is not None:
        what = _OS_ERRORS.get(err.errno, err.strerror)
        where = os.fsdecode(err.filename) if err.filename is not None else log_dir or "(no path given)"
        first = f"{what}: {where}" + ("" if what == err.strerror else f" ({err.strerror})")
        return Failure([first, *_resume_hint(log_dir)], FAILURE_STATUS)
    debug = f"(--debug or {DEBUG_VARIABLE}=1 shows the traceback)"
    hint = _resume_hint(log_dir)
    return Failure([f"{type(err).__name__}: {err}", f"{hint[0]} {debug}" if hint else debug], FAILURE_STATUS)


def _resume_hint(log_dir: str | None) -> list[str]:
    """How to go on with the run in ``log_dir``, where it holds one that has not finished."""
    if log_dir is None or not os.path.exists(os.path.join(log_dir, CONFIG_FILE)):
        return []
    if os.path.exists(os.path.join(log_dir, DONE_FILE)):
        return []
    return [f"the run folder is kept as its last checkpoint left it: continue with `sb3-shiro train --resume {log_dir}`"]


@contextlib.contextmanager
def quiet_threads(quiet: bool) -> Iterator[list[BaseException]]:
    """While it runs, a background thread's exception (TensorBoard's writer: it fails again in the main thread)
    is kept in the list it yields instead of printed with its traceback (``quiet``; else printed as usual)."""
    failed: list[BaseException] = []
    previous = threading.excepthook
    if quiet:
        threading.excepthook = lambda hook_args: failed.append(hook_args.exc_value)
    try:
        yield failed
    finally:
        threading.excepthook = previous


def debugging(flag: bool) -> bool:
    """Whether to show tracebacks: ``--debug``, or ``SB3_SHIRO_DEBUG`` set to 1."""
    return flag or os.environ.get(DEBUG_VARIABLE, "") == "1"
