"""Movable blocks (AntPush, AntFall): when the position an episode left a block in counts as "out of the way".

The rules read an evaluation's final block positions (``evaluations.npz``'s ``final_block_xyz``) against the
block's start, so that "learned to move the block" can be told apart from "reached the goal", and the wrong move
(AntPush: the block pushed forward into the goal corridor, HIRO's greedy failure) apart from the right one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Info key of the movable blocks' world x, y, z (one block after the other), on every step of an env with blocks.
BLOCK_INFO_KEY = "block_xyz"


@dataclass(frozen=True)
class BlockRule:
    """A block counts as ``name`` when its displacement from the start along ``axis`` (0 x, 1 y, 2 z; None: the
    Euclidean norm of the whole displacement), signed by ``sign`` (0: its magnitude), is at least ``threshold``."""

    name: str
    axis: int | None
    sign: int
    threshold: float
    meaning: str

    def __post_init__(self) -> None:
        if self.axis not in (None, 0, 1, 2) or self.sign not in (-1, 0, 1) or (self.axis is None and self.sign != 0):
            raise ValueError(f"BlockRule {self.name!r}: axis must be None, 0, 1 or 2 and sign -1, 0 or 1 (0 for the norm)")
        if not self.threshold > 0:
            raise ValueError(f"BlockRule {self.name!r}: threshold must be > 0, got {self.threshold}")

    def holds(self, displacement: np.ndarray) -> np.ndarray:
        """Per row of ``displacement`` (..., 3): 1.0 where the rule holds, 0.0 where not, NaN where unrecorded."""
        d = np.asarray(displacement, dtype=np.float64)
        if self.axis is None:
            value = np.linalg.norm(d, axis=-1)
        else:
            value = d[..., self.axis] if self.sign else np.abs(d[..., self.axis])
            value = value * (self.sign or 1)
        return np.where(np.isnan(value), np.nan, (value >= self.threshold).astype(np.float64))


#: Any block moved at least one unit: exploration touched it (shared by both tasks).
MOVED = BlockRule("moved", None, 0, 1.0, "moved at least 1 unit from its start in any direction")


def block_outcomes(
    rules: Sequence[BlockRule], start: np.ndarray, final_block_xyz: np.ndarray, block: int = 0
) -> dict[str, np.ndarray]:
    """Each rule's outcome for block ``block`` of ``final_block_xyz`` (..., 3 * n_blocks; the blocks' x, y, z one
    block after the other, as the evaluation records them), against that block's ``start`` (x, y, z).

    :return: ``{rule.name: array (...)}`` of 1.0 / 0.0, NaN where the position was not recorded
    """
    final = np.asarray(final_block_xyz, dtype=np.float64)
    if final.shape[-1] < 3 * (block + 1):
        raise ValueError(f"final_block_xyz has {final.shape[-1]} values per episode: no block {block} (3 values each)")
    displacement = final[..., 3 * block : 3 * block + 3] - np.asarray(start, dtype=np.float64).reshape(3)
    return {rule.name: rule.holds(displacement) for rule in rules}
