"""Whether subnormal floats are flushed to zero: torch has a setter (``set_flush_denormal``) and no getter."""

from __future__ import annotations

import torch as th


def flush_denormal_enabled() -> bool:
    """Whether this thread flushes subnormal floats to zero now (torch has a setter, no getter)."""
    return float((th.tensor([1e-39], dtype=th.float32) * 1.0).item()) == 0.0
