"""What a model's logger has gathered since its last dump (``record_mean``'s running means with their counts, the
latest ``record``ed values), as a checkpoint keeps it: so that the first row a resumed run writes is the
uninterrupted run's."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.logger import Logger

KEYS = ("values", "counts", "excluded")


def logger_state(logger: Logger | None) -> dict[str, dict[str, Any]]:
    """The pending values, counts and exclusions of ``logger`` (None: a model without one yet: nothing pending)."""
    if logger is None:
        return {key: {} for key in KEYS}
    return {
        "values": dict(logger.name_to_value),
        "counts": dict(logger.name_to_count),
        "excluded": dict(logger.name_to_excluded),
    }


def restore_logger(logger: Logger, state: dict[str, dict[str, Any]]) -> None:
    """Put a ``logger_state`` into ``logger``, as if it had gathered those values itself."""
    for key, value in state["values"].items():
        logger.name_to_value[key] = value
    logger.name_to_count.update(state["counts"])
    logger.name_to_excluded.update(state["excluded"])
