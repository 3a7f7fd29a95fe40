"""The checks of a hierarchy's own options and of SB3's that it takes (counts, rates, switches, seeds), by name: a
value that cannot work is refused where the model is built (and again where ``load`` sets it), not met by a raw error
inside ``learn`` or a run that never trains. The levels' settings are ``config``'s."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_shiro.common.checks import MAX_SEED, check_bool, check_float, check_int
from sb3_shiro.hsac.subgoal_space import check_subgoal_key
from sb3_shiro.learners.spec import check_setting

#: ``low_next_subgoal``'s values: h(s, g, s') carried on, or the next segment's subgoal (see ``HierarchicalSAC``)
LOW_NEXT_SUBGOALS = ("transition", "new")
#: The counts, with their minimums: SB3's before the hierarchy's that default to them, so that an error names the
#: one given.
COUNTS = {"buffer_size": 1, "batch_size": 1, "learning_starts": 0, "subgoal_freq": 1, "high_buffer_size": 1}
COUNTS.update({"high_batch_size": 1, "high_train_freq": 1, "high_gradient_steps": 1, "n_candidates": 2})
COUNTS.update({"kl_interval": 0, "kl_probe_size": 1})
_WHY = {"n_candidates": " (the stored subgoal and s_(t+c) - s_t)"}
SWITCHES = ("off_policy_correction", "low_zero_xy", "flush_denormal")


def check_verbose(verbose: Any) -> None:
    """SB3's ``verbose``: a non-negative int (a bool is taken, as SB3 takes it)."""
    check_int("verbose", int(verbose) if isinstance(verbose, (bool, np.bool_)) else verbose, 0)


def check_options(model: Any) -> None:
    """Refuse the model's option values that cannot work, naming the option, and store the checked ones as ints,
    floats and bools."""
    check_subgoal_key(model.subgoal_key)
    for name, minimum in COUNTS.items():
        setattr(model, name, check_int(name, getattr(model, name), minimum, _WHY.get(name, "")))
    model.gamma = check_setting("gamma", model.gamma)
    for name in ("high_reward_scale", "low_reward_scale"):
        setattr(model, name, check_float(name, getattr(model, name)))
    for name in SWITCHES:
        setattr(model, name, check_bool(name, getattr(model, name)))
    if model.low_next_subgoal not in LOW_NEXT_SUBGOALS:
        raise ValueError(f"low_next_subgoal {model.low_next_subgoal!r} unknown; choose one of {LOW_NEXT_SUBGOALS}")
    if "n_critics" in model.policy_kwargs:
        check_int("policy_kwargs' n_critics", model.policy_kwargs["n_critics"])
    _check_sb3_options(model)


def _check_sb3_options(model: Any) -> None:
    """SB3's own options that it checks late or not at all: the learning rates (a schedule by its values at the
    start and the end), ``train_freq``, ``gradient_steps``, ``seed`` (stored as an int) and ``verbose``."""
    # a rate of 0 is taken: rl-zoo3's enjoy loads models with it, and a linear schedule ends there
    for name in ("learning_rate", "actor_learning_rate"):
        value = getattr(model, name)
        if callable(value):
            for progress in (1.0, 0.0):  # SB3's progress_remaining: 1 at the start, 0 at the end
                check_float(f"{name}'s value at progress_remaining={progress:g}", value(progress), 0.0)
        else:
            check_float(name, value, 0.0)
    freq = model.train_freq
    if isinstance(freq, tuple):
        if len(freq) != 2:
            raise ValueError(f"train_freq must be an int or a (count, 'step' | 'episode') pair, got {freq!r}")
        freq = freq[0]
    check_int("train_freq", freq)
    steps = check_int("gradient_steps", model.gradient_steps, -1)
    if steps == 0:
        raise ValueError("gradient_steps must be >= 1, or -1 (as many as the env steps collected), got 0: 0 never trains")
    if model.seed is not None:
        model.seed = check_int("seed", model.seed, 0)  # an int: Python's random.seed takes no numpy integer
        if model.seed > MAX_SEED:
            raise ValueError(f"seed must be below 2**32 (numpy's seeds), got {model.seed}")
    check_verbose(model.verbose)


#: Options that only another option's value makes read: (option, the option that must be on, in words).
READ_ONLY_WITH = (
    ("n_candidates", "off_policy_correction", "off_policy_correction=True"),
    ("correction_fitness", "off_policy_correction", "off_policy_correction=True"),
    ("correction_precision", "off_policy_correction", "off_policy_correction=True"),
)


def refuse_unread_options(model: Any, defaults: dict[str, Any]) -> None:
    """Refuse an option of ``READ_ONLY_WITH`` given another value than its default (``defaults``: the constructor's)
    where the option that makes it read is off: it would change nothing."""
    for name, switch, words in READ_ONLY_WITH:
        if not getattr(model, switch) and getattr(model, name) != defaults[name]:
            raise ValueError(
                f"{name}={getattr(model, name)!r} is read only with {words}, and {switch} is {getattr(model, switch)!r}: "
                f"it would be unused (leave it at its default, {defaults[name]!r})"
            )
