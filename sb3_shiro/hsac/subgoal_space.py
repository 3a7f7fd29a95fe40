"""The subgoal space: which observation dims a subgoal moves, and the box its (relative) values lie in.

``SubgoalBox`` is the one definition the rollout, ``predict`` and the policy's tensors are built from;
``resolve_subgoal_space`` finds it from the keywords or the env's declaration, and ``SubgoalDimensionWatch``
warns when the chosen dims do not look like a position.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_shiro.common.checks import is_number
from sb3_shiro.hsac.env_subgoals import env_subgoal_declaration

#: Observation keys the subgoal dimensions can index into.
SUBGOAL_KEYS = ("observation", "achieved_goal")


def subgoal_transition(previous: Any, subgoal: Any, current: Any) -> Any:
    """h(s, g, s') = s + g - s': the relative subgoal that keeps targeting the same point after the subgoal dims moved
    from ``previous`` to ``current`` (numpy or torch, any shape); also the low level's reward's residual."""
    return previous + subgoal - current


def check_goal_observation_space(space: spaces.Space, subgoal_key: str = "observation") -> None:
    """Refuse an observation space that is not a Dict of 1-D Boxes with ``observation``, ``desired_goal`` and
    ``subgoal_key``: the hierarchy reads those."""
    if not isinstance(space, spaces.Dict):
        raise ValueError(
            f"HierarchicalSAC needs a Dict observation space with 'observation' and 'desired_goal' keys, got {space}"
        )
    for key in dict.fromkeys(("observation", "desired_goal", subgoal_key)):
        if key not in space.spaces:
            raise ValueError(f"the observation space has no {key!r} key (keys: {list(space.spaces)})")
        sub = space[key]
        if not isinstance(sub, spaces.Box) or len(sub.shape) != 1:
            raise ValueError(f"observation[{key!r}] must be a 1-D Box, got {sub}")


def model_subgoal_space(
    env: Any,
    space: spaces.Dict,
    subgoal_freq: int,
    key: str | None,
    indices: Any,
    limits: Any,
    low_zero_xy: bool = False,
) -> tuple[str, list[int], list[float], list[float]]:
    """A model's ``(subgoal_key, subgoal_indices, subgoal_low, subgoal_high)``: from its keywords, else the env's
    declaration or the one derived for it (``env_subgoals``: gymnasium-robotics' mazes and Fetch)."""
    declaration = env_subgoal_declaration(env, subgoal_freq)
    key = key or (declaration.key if declaration else "observation")
    check_goal_observation_space(space, key)
    if low_zero_xy and key == "achieved_goal":
        raise ValueError(
            "low_zero_xy hides the subgoal's x, y in the low level's observation; with "
            "subgoal_key='achieved_goal' they are not part of that observation (it sees no x, y already)"
        )
    if declaration is None:
        declared, box = None, None
        source = "the env declares no subgoal space (no subgoal_indices / subgoal_space) and none is derived for it"
    elif key in declaration.spaces:
        (declared, box), source = declaration.spaces[key], declaration.source
    else:
        declared, box = None, None
        source = (
            f"{declaration.source} is for {' and '.join(map(repr, declaration.spaces))} dims, not {key!r} ones "
            f"(leave subgoal_key to the env, {declaration.key!r}, or give --subgoal-key {declaration.key})"
        )
    return (key, *resolve_subgoal_space(key, space[key], indices, limits, declared, box, source))


def check_subgoal_key(key: str | None) -> None:
    """Refuse a ``subgoal_key`` that is not one of ``SUBGOAL_KEYS`` (None: the env's choice, see ``env_subgoals``)."""
    if key is not None and key not in SUBGOAL_KEYS:
        raise ValueError(f"subgoal_key {key!r} unknown; choose one of {SUBGOAL_KEYS}")


class SubgoalBox:
    """Subgoal dims ``indices`` of ``observation[key]`` and the box ``[low, high]`` of subgoals (float32).

    A subgoal ``g`` is relative: it targets ``values(obs) + g``.
    """

    def __init__(self, key: str, indices: Any, low: Any, high: Any) -> None:
        check_subgoal_key(key)
        self.key = key
        self.indices = np.asarray(indices, dtype=np.int64).ravel()
        self.low = np.asarray(low, dtype=np.float32).ravel()
        self.high = np.asarray(high, dtype=np.float32).ravel()
        if not len(self.indices) == len(self.low) == len(self.high):
            raise ValueError(
                f"subgoal box sizes differ: {len(self.indices)} indices, {len(self.low)} low, {len(self.high)} high bounds"
            )

    @property
    def dim(self) -> int:
        """Number of subgoal dims."""
        return len(self.indices)

    def values(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The subgoal dims' current values, ``observation[key][..., indices]`` (dtype kept)."""
        return np.asarray(observation[self.key])[..., self.indices]

    def sample(self, n: int) -> np.ndarray:
        """``n`` uniform random subgoals in the box (float32; NumPy's global generator, which SB3 seeds)."""
        return np.random.uniform(self.low, self.high, size=(n, self.dim)).astype(np.float32)


def integer_indices(indices: Any) -> list[int]:
    """``indices`` as a list of ints; floats, strings, bools and other non-integers are refused (not rounded)."""
    if isinstance(indices, (str, bytes)) or not hasattr(indices, "__iter__"):
        raise ValueError(f"subgoal_indices must be a list of integers, got {indices!r}")
    values = list(indices)
    bad = [v for v in values if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer))]
    if bad:
        raise ValueError(f"subgoal_indices must be integers, got {bad} in {values!r}")
    return [int(v) for v in values]


def real_limits(limits: Any) -> np.ndarray:
    """``subgoal_limits`` as float64 half-ranges: one number or a flat sequence (or 1-D array) of numbers; nested
    lists, bools, strings and other non-numbers are refused naming what was given (not flattened or converted)."""
    if is_number(limits):
        return np.array([limits], dtype=np.float64)
    if isinstance(limits, Sequence) and not isinstance(limits, (str, bytes)):
        bad = [v for v in limits if not is_number(v)]
        if bad:
            raise ValueError(
                f"subgoal_limits must be a flat list of numbers, one half-range per subgoal dim, got {limits!r}: "
                f"{bad!r} are not numbers (nested lists, bools and strings are refused, not flattened or converted)"
            )
        return np.asarray(limits, dtype=np.float64).ravel()
    if isinstance(limits, (str, bytes)) or not hasattr(limits, "__array__"):
        raise ValueError(
            f"subgoal_limits must be a number or a flat list of numbers, one half-range per subgoal dim, got {limits!r}"
        )
    array = np.asarray(limits)  # a numpy array, a tensor
    if array.ndim > 1 or array.dtype.kind not in ("i", "u", "f"):  # ints, unsigned ints, floats
        raise ValueError(
            "subgoal_limits must be a number or a flat list of numbers, one half-range per subgoal dim, got an array "
            f"of shape {array.shape} and dtype {array.dtype}: {array.tolist()!r}"
        )
    return np.asarray(array, dtype=np.float64).ravel()


def _check_float32_box(low: np.ndarray, high: np.ndarray, source: str) -> None:
    """Refuse a subgoal box whose bounds or widths overflow (or collapse) in float32, the precision of the box and
    the networks: an inf bound or width would surface as a NaN subgoal or a numpy error deep inside ``learn``."""
    with np.errstate(over="ignore"):
        low32, high32 = low.astype(np.float32), high.astype(np.float32)
        width = high32 - low32
    if not (np.all(np.isfinite(low32)) and np.all(np.isfinite(high32)) and np.all(np.isfinite(width)) and np.all(width > 0)):
        raise ValueError(
            f"subgoal limits from {source} do not fit float32, the precision of the subgoal box: each bound and the "
            f"width high - low must be finite there (at most {float(np.finfo(np.float32).max):.4g}) and above 0, got "
            f"low={low.tolist()} high={high.tolist()}"
        )


def resolve_subgoal_space(
    key: str,
    key_space: spaces.Box,
    indices: list[int] | None,
    limits: list[float] | None,
    declared: list[int] | None = None,
    declared_box: spaces.Box | None = None,
    source: str = "the env's subgoal_space",
) -> tuple[list[int], list[float], list[float]]:
    """Subgoal dims (of ``observation[key]``, whose space is ``key_space``) and box: from the keywords ``indices``
    and ``limits``, else the declaration for that key (``declared`` indices and ``declared_box``, from
    ``source``: the env's, or one derived from it), else all dims of the key. Errors say where each came from
    and, for missing limits, name the keyword and the command line's flag with a value to start from."""
    indices, index_source = _resolve_indices(key, key_space.shape[0], indices, declared)
    if limits is not None:
        high, source = real_limits(limits), "subgoal_limits"
        low = -high
    elif declared_box is not None and declared is not None and set(indices) <= set(declared):
        rows = [declared.index(i) for i in indices]  # the declared box's entries of these dims
        low = np.asarray(declared_box.low, np.float64).ravel()[rows]
        high = np.asarray(declared_box.high, np.float64).ravel()[rows]
    elif declared_box is not None and declared is not None:
        raise ValueError(
            f"subgoal_limits is missing: {source} covers {key} dims {declared}, not "
            f"{sorted(set(indices) - set(declared))} of subgoal_indices {indices}; {_limits_hint(key_space, indices)}"
        )
    else:
        raise ValueError(
            f"subgoal_limits is missing for subgoal_indices {_shown(indices)}"
            f"{'' if index_source == 'subgoal_indices' else f' ({index_source})'}: {source}; "
            f"{_limits_hint(key_space, indices)}"
        )
    if len(high) != len(indices):
        raise ValueError(
            f"subgoal limits from {source} have {len(high)} entries but subgoal_indices has {len(indices)} "
            f"({index_source}: {indices})"
        )
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(
            f"subgoal limits from {source} must be finite with high > low, got low={low.tolist()} high={high.tolist()}"
        )
    _check_float32_box(low, high, source)
    return indices, low.tolist(), high.tolist()


def _shown(indices: list[int]) -> str:
    """A list of indices for a message: in full, or its first ones and how many there are."""
    return str(indices) if len(indices) <= 12 else f"[{', '.join(map(str, indices[:8]))}, ...] ({len(indices)} dims)"


def _limits_hint(key_space: spaces.Box, indices: list[int]) -> str:
    """How to give the limits, in Python and on the command line, with a value to start from: the width of the
    key's space on each dim where it is bounded, else 1 (a guess to adjust: about the distance the agent covers
    in one high-level period)."""
    low, high = np.asarray([key_space.low, key_space.high], np.float64)[:, indices]  # float32's width may overflow
    width = high - low
    values = [float(f"{w:.3g}") if np.isfinite(w) and w > 0 else 1.0 for w in width]
    guess = "" if all(np.isfinite(width)) else " (about the distance the agent covers in one high-level period of c steps)"
    shown = values if len(values) <= 12 else f"[{values[0]}] * {len(values)}"
    flags = " ".join(f"{v:g}" for v in values[:12]) + (" ..." if len(values) > 12 else "")
    return (
        f"pass subgoal_limits (the half-range of each subgoal dim; on the command line --subgoal-limits), e.g. "
        f"subgoal_limits={shown}{guess}, --subgoal-limits {flags}"
    )


def _resolve_indices(key: str, key_dim: int, indices: list[int] | None, declared: list[int] | None) -> tuple[list[int], str]:
    """The subgoal dims and where they came from (the keyword, the env, or all dims of ``key``), checked."""
    if indices is not None:
        indices, source = integer_indices(indices), "subgoal_indices"
    elif declared is not None:
        indices, source = declared, "the env's subgoal_indices"
    else:
        indices, source = list(range(key_dim)), f"all dims of {key!r}"
    if not indices:
        raise ValueError("subgoal_indices is empty")
    bad = [i for i in indices if not 0 <= i < key_dim]
    if bad:
        raise ValueError(f"subgoal_indices {bad} out of range for observation[{key!r}] of {key_dim} dims")
    if len(set(indices)) != len(indices):
        raise ValueError(f"subgoal_indices has duplicates: {indices}")
    return indices, source


class SubgoalDimensionWatch:
    """Watches the subgoal dims of ``observation`` over the warm-up for signs that they are no position:
    a dim that is nearly constant (its range below ``CONSTANT_SHARE`` of the subgoal box's width), or no
    dim ever equal to a dim of ``achieved_goal`` (the env's position, e.g. gymnasium-robotics' AntMaze, whose
    ``observation`` starts with the torso's height and orientation)."""

    CONSTANT_SHARE = 0.01

    def __init__(self, indices: np.ndarray, widths: np.ndarray) -> None:
        self.indices, self.widths = [int(i) for i in indices], np.asarray(widths, np.float64)
        self.low = np.full(len(self.indices), np.inf)
        self.high = np.full(len(self.indices), -np.inf)
        self.matches: np.ndarray | None = None  # (k, achieved dims): equal on every step so far

    def add(self, sub: np.ndarray, achieved: np.ndarray | None) -> None:
        """One step's subgoal-dim values ``(n_envs, k)`` and achieved goals ``(n_envs, a)`` (None: the env has none)."""
        self.low, self.high = np.minimum(self.low, sub.min(0)), np.maximum(self.high, sub.max(0))
        if achieved is not None:
            # (float32's rounding, 6e-8 relative, lies well within these tolerances: no cast needed)
            same = np.isclose(sub[:, :, None], np.asarray(achieved)[:, None, :], atol=1e-5).all(0)  # rtol: numpy's 1e-5
            self.matches = same if self.matches is None else self.matches & same

    def report(self) -> str | None:
        """The warning to give, or None when nothing looks wrong (or nothing was watched)."""
        if not np.all(np.isfinite(self.low)):
            return None
        problems = []
        flat = [i for i, r, w in zip(self.indices, self.high - self.low, self.widths) if r < self.CONSTANT_SHARE * w]
        if flat:
            problems.append(
                f"observation dims {flat} stayed nearly constant (range below {self.CONSTANT_SHARE:.0%} of the "
                "subgoal box) during the warm-up"
            )
        if self.matches is not None and not self.matches.any():
            problems.append("no subgoal dim ever equalled a dim of 'achieved_goal' (the env's position)")
        if not problems:
            return None
        return (
            f"subgoal_indices {self.indices} of 'observation' may not be a position: {'; '.join(problems)}. If the "
            "position lives in 'achieved_goal' (as in gymnasium-robotics' mazes), pass subgoal_key='achieved_goal'"
        )
