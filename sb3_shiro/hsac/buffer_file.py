"""The replay buffer file: only the filled rows of each buffer, written and read without a full-capacity copy.

A file is ``MAGIC``, the length of a JSON header (8 bytes, little-endian), the header, then for each buffer
in the header's order the raw bytes of the filled rows of each of its fields (``FIELDS``). The header
records, per buffer, its class, its constructor's sizes (``init_args``: the capacity and dims), its write
position and whether it has wrapped, and each field's dtype and row shape. A buffer that has not wrapped
holds rows ``[0, pos)``; one that has wrapped holds all its capacity, its next write at ``pos``. So a file
is as large as what the buffers hold, and it holds no pickle: reading it runs no code.
"""

from __future__ import annotations

import functools
import io
import json
import pathlib
import pickle
import sys
from collections.abc import Callable
from typing import Any, BinaryIO

import numpy as np
import torch as th
from stable_baselines3.common.save_util import open_path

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


# ------------------------------------------------------------------------------------------------
# a model's two buffers, to and from a path or a stream (``HierarchicalSAC.save_replay_buffer`` / ``load_replay_buffer``)
def save_buffers(path: str | pathlib.Path | io.BufferedIOBase, low: LowLevelBuffer, high: HighLevelBuffer, verbose: int = 0):
    """Write both buffers to one file: their filled rows only; a path without a suffix gets ``.pkl``, as in SB3. A
    stream given is written and left open (SB3 closes it, which discards an ``io.BytesIO``'s contents)."""
    file = open_path(path, "w", verbose, suffix="pkl")
    try:
        write_buffers(file, {"low": low, "high": high})
    finally:
        if file is not path:
            file.close()
        else:
            file.flush()


def load_buffers(
    path: str | pathlib.Path | io.BufferedIOBase,
    low: LowLevelBuffer,
    high: HighLevelBuffer,
    device: th.device | str,
    verbose: int = 0,
) -> tuple[LowLevelBuffer, HighLevelBuffer]:
    """The buffers of a file that ``save_buffers`` wrote (read into ``low`` and ``high`` where they fit), or the
    pickled whole-capacity buffers of older versions; refused (``ValueError``) unless their spaces are those of
    ``low`` and ``high``, which are then left as they were."""
    name = "the replay buffer stream"
    if isinstance(path, (str, pathlib.Path)):
        name = repr(str(path))
        if not pathlib.Path(path).exists() and not pathlib.Path(f"{path}.pkl").exists():  # SB3 tries PATH.pkl too
            raise FileNotFoundError(f"no replay buffer file at {name}")
    file = open_path(path, "r", verbose, suffix="pkl")
    try:
        data = _read_any(file, name, low, high, device)
    finally:
        if file is not path:  # the caller's stream stays the caller's
            file.close()
    data["low"].to(device)
    data["high"].to(device)
    return data["low"], data["high"]


def _read_any(file: BinaryIO, name: str, low: LowLevelBuffer, high: HighLevelBuffer, device: th.device | str) -> dict:
    unreadable = f"{name} is not a readable replay buffer file: truncated or corrupt"
    offset = file.tell() if file.seekable() else None  # a caller's stream may start further in
    start = file.read(len(MAGIC))
    check = functools.partial(_check_spaces, low=low, high=high, name=name)
    if is_buffer_file(start):
        try:
            return read_buffers(file, device, {"low": low, "high": high}, check)
        except BufferFileError as err:
            raise ValueError(f"{unreadable} ({err})") from None
    try:
        if offset is not None:
            file.seek(offset)
            data = pickle.load(file)
        else:
            data = pickle.loads(start + file.read())
    except Exception as err:  # unpickling a damaged file raises almost anything (EOFError, MemoryError, ...)
        raise ValueError(f"{unreadable} ({type(err).__name__}: {err})") from None
    check(data)
    return data


def _check_spaces(data: Any, low: LowLevelBuffer, high: HighLevelBuffer, name: str) -> None:
    """``data`` is a low and a high buffer with the spaces of ``low`` and ``high`` (ValueError saying what differs)."""
    if not isinstance(data, dict) or set(data) != {"low", "high"}:
        raise ValueError(f"{name} is not a HierarchicalSAC replay buffer file (expected 'low' and 'high' buffers)")
    got_low, got_high = data["low"], data["high"]
    if not isinstance(got_low, LowLevelBuffer) or not isinstance(got_high, HighLevelBuffer):
        raise ValueError(f"{name} holds {type(got_low).__name__}/{type(got_high).__name__}, not HIRO buffers")
    expect = (_low_dims(low), _high_dims(high))
    got = (_low_dims(got_low), _high_dims(got_high))
    if got != expect:
        raise ValueError(
            f"replay buffer spaces do not match this model: low (input, action) dims {got[0]} vs {expect[0]}, "
            f"high (obs, goal, subgoal, action, c) {got[1]} vs {expect[1]}"
        )


def _low_dims(buffer: LowLevelBuffer) -> tuple[int, int]:
    return buffer.input_dim, buffer.action_dim


def _high_dims(buffer: HighLevelBuffer) -> tuple[int, ...]:
    return buffer.obs_dim, buffer.goal_dim, buffer.subgoal_dim, buffer.action_dim, buffer.segment_len
