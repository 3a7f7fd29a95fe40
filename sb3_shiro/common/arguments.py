"""argparse types for the command lines (``sb3-shiro`` and the benchmark scripts): a value that cannot work is
refused by the parser, which names the flag and exits with status 2, before anything runs or is written."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Iterable

from sb3_shiro.common.checks import MAX_SEED


def given(parser: argparse.ArgumentParser, args: argparse.Namespace, dests: Iterable[str]) -> list[str]:
    """The flags of ``dests`` whose parsed values differ from their defaults: for refusing options a mode ignores."""
    return [f"--{dest.replace('_', '-')}" for dest in dests if getattr(args, dest) != parser.get_default(dest)]


def at_least(minimum: int) -> Callable[[str], int]:
    """An integer option of at least ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def random_seed(text: str) -> int:
    """A seed: an integer from 0 to ``MAX_SEED`` (a larger one would fail only once the model is built)."""
    value = at_least(0)(text)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be <= 2**32 - 1 = {MAX_SEED} (numpy's seeds are 32-bit), got {value}")
    return value


def finite(text: str) -> float:
    """A finite float option (argparse's ``float`` takes 'nan' and 'inf')."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def existing_dir(text: str) -> str:
    """A folder that exists (a mistyped one would otherwise read as "no runs")."""
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a folder")
    return text


def folder_to_write(text: str) -> str:
    """A folder to write into: absent (it is made) or a folder, not a file, nor below one (it could not be made)."""
    if os.path.exists(text) and not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    above = os.path.dirname(os.path.normpath(text))
    while above and not os.path.exists(above):  # the nearest part of the path that exists ('': the working folder)
        above = os.path.dirname(above)
    if above and not os.path.isdir(above):
        raise argparse.ArgumentTypeError(f"{text!r} cannot be made: {above!r} is a file, not a folder")
    return text


def file_to_write(text: str) -> str:
    """A file to write: not a folder."""
    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    return text


def existing_file(text: str) -> str:
    """A file that exists, checked before any work that would come before reading it."""
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a file")
    return text


def env_id(text: str) -> str:
    """A Gymnasium id ``gym.make`` finds: registered, or ``module:Id`` whose module registers it."""
    from sb3_shiro.common.env_checks import find_env_id

    try:
        find_env_id(text)
    except (ImportError, ValueError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def torch_device(text: str) -> str:
    """A torch device that exists here, or ``auto``: SB3 would run an unavailable ``cuda`` on the CPU instead."""
    if text == "auto":
        return text
    import torch as th

    try:
        device = th.device(text)
    except RuntimeError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is no torch device ({err})") from None
    available = {"cpu": True, "cuda": th.cuda.is_available(), "mps": th.backends.mps.is_available()}
    if not available.get(device.type, False):
        raise argparse.ArgumentTypeError(f"{text!r}: no such device on this machine (auto picks what there is)")
    if device.type == "cuda" and device.index is not None and device.index >= th.cuda.device_count():
        raise argparse.ArgumentTypeError(f"{text!r}: this machine has {th.cuda.device_count()} CUDA device(s)")
    return text
