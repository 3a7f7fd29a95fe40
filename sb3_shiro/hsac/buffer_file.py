"""The replay buffer file: only the filled rows of each buffer, written and read without a full-capacity copy.

A file is ``MAGIC``, the length of a JSON header (8 bytes, little-endian), the header, then for each buffer
in the header's order the raw bytes of the filled rows of each of its fields (``FIELDS``). The header
records, per buffer, its class, its constructor's sizes (``init_args``: the capacity and dims), its write
position and whether it has wrapped, and each field's dtype and row shape. A buffer that has not wrapped
holds rows ``[0, pos)``; one that has wrapped holds all its capacity, its next write at ``pos``. So a file
is as large as what the buffers hold, and it holds no pickle: reading it runs no code.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import BinaryIO

import numpy as np
import torch as th

from sb3_shiro.hsac.buffers import HighLevelBuffer, LowLevelBuffer, _RingBuffer

MAGIC = b"SB3-SHIRO REPLAY BUFFERS 1\n"
_CLASSES: dict[str, type[_RingBuffer]] = {cls.__name__: cls for cls in (LowLevelBuffer, HighLevelBuffer)}
_HEADER_LIMIT = 1 << 20


def _describe(buffer: _RingBuffer) -> dict:
    fields = {
        name: [str(getattr(buffer, name).dtype).removeprefix("torch."), list(getattr(buffer, name).shape[1:])]
        for name in buffer.FIELDS
    }
    return {
        "class": type(buffer).__name__,
        "args": buffer.init_args(),
        "pos": buffer.pos,
        "full": buffer.full,
        "fields": fields,
    }


def write_buffers(file: BinaryIO, buffers: dict[str, _RingBuffer]) -> None:
    """Write ``buffers`` (name -> buffer) to an open binary ``file``: the header, then the filled rows of each
    field straight from the buffer's memory (a view of those rows; a device other than the CPU copies only them)."""
    described = {name: _describe(b) for name, b in buffers.items()}
    header = json.dumps({"byteorder": sys.byteorder, "buffers": described}).encode()
    file.write(MAGIC)
    file.write(len(header).to_bytes(8, "little"))
    file.write(header)
    for buffer in buffers.values():
        n = buffer.size()
        if n == 0:
            continue
        for name in buffer.FIELDS:
            rows = getattr(buffer, name)[:n].detach().cpu().numpy()
            file.write(memoryview(np.ascontiguousarray(rows)).cast("B"))


def is_buffer_file(start: bytes) -> bool:
    """Whether a file's first bytes are those of this format (otherwise: the pickled buffers of older versions)."""
    return start == MAGIC


class BufferFileError(ValueError):
    """A buffer file that is cut off, too long, or not of this format (the message says where)."""


def read_buffers(
    file: BinaryIO,
    device: th.device | str,
    reuse: dict[str, _RingBuffer],
    check: Callable[[dict[str, _RingBuffer]], None] | None = None,
) -> dict[str, _RingBuffer]:
    """Read the buffers of a ``file`` positioned after ``MAGIC``: each into the buffer of ``reuse`` under its name
    where that one is empty and has the same class and sizes (no second full-capacity allocation), else into a
    new one on ``device``. ``check`` (e.g. that the spaces fit a model) sees the buffers before any row is read.
    ``BufferFileError`` says what is wrong with a file that is cut off, too long or not of this format; the
    reused buffers are then empty, as they were."""
    size = int.from_bytes(_read(file, 8, "the header's length"), "little")
    if size > _HEADER_LIMIT:
        raise BufferFileError(f"its header claims {size} bytes: not a buffer file of this format")
    try:
        header = json.loads(_read(file, size, "the header"))
        entries, byteorder = dict(header["buffers"]), header["byteorder"]
    except (ValueError, KeyError, TypeError) as err:
        raise BufferFileError(f"unreadable header ({type(err).__name__}: {err})") from None
    if byteorder != sys.byteorder:
        raise BufferFileError(f"written on a {byteorder}-endian machine, read on a {sys.byteorder}-endian one")
    buffers = {name: _buffer_for(name, entry, device, reuse.get(name)) for name, entry in entries.items()}
    if check is not None:
        check(buffers)
    try:
        for name, buffer in buffers.items():
            buffer.pos, buffer.full = int(entries[name]["pos"]), bool(entries[name]["full"])
            n = buffer.size()
            for field in buffer.FIELDS:
                _fill(file, getattr(buffer, field)[:n], f"{field!r} of the {name} buffer")
        if file.read(1):
            raise BufferFileError("it holds more bytes than its header describes")
    except BaseException:
        for buffer in buffers.values():  # a reused buffer was empty: it is again
            buffer.pos, buffer.full = 0, False
        raise
    return buffers


def _buffer_for(name: str, entry: dict, device: th.device | str, candidate: _RingBuffer | None) -> _RingBuffer:
    """The (empty) buffer a header entry describes: ``candidate`` where it fits, else a new one."""
    try:
        cls, args, pos = _CLASSES[entry["class"]], dict(entry["args"]), int(entry["pos"])
        bool(entry["full"])
    except (KeyError, TypeError, ValueError) as err:
        raise BufferFileError(f"the header's {name} buffer is not described ({type(err).__name__}: {err})") from None
    fits = type(candidate) is cls and candidate.size() == 0 and candidate.init_args() == args
    buffer = candidate if fits else cls(**args, device=device)
    if not 0 <= pos < buffer.buffer_size:
        raise BufferFileError(f"the {name} buffer's write position {pos} lies outside its capacity {buffer.buffer_size}")
    expected = _describe(buffer)["fields"]
    if entry.get("fields") != expected:
        raise BufferFileError(
            f"the {name} buffer's fields {entry.get('fields')} are not those of a {cls.__name__} ({expected})"
        )
    return buffer


def _read(file: BinaryIO, n: int, what: str) -> bytes:
    data = file.read(n)
    if len(data) != n:
        raise BufferFileError(f"cut off in {what}: {len(data)} of {n} bytes")
    return data


def _fill(file: BinaryIO, rows: th.Tensor, what: str) -> None:
    """Read ``rows`` (a slice of a buffer's tensor) from ``file`` straight into its memory on the CPU, through
    a staging array of those rows only elsewhere."""
    if rows.numel() == 0:
        return
    target = (
        rows.numpy()
        if rows.device.type == "cpu"
        else np.empty(tuple(rows.shape), dtype=str(rows.dtype).removeprefix("torch."))
    )
    view, got = memoryview(target).cast("B"), 0
    while got < view.nbytes:
        n = file.readinto(view[got:])
        if not n:
            raise BufferFileError(f"cut off in {what}: {got} of {view.nbytes} bytes")
        got += n
    if rows.device.type != "cpu":
        rows.copy_(th.from_numpy(target))
