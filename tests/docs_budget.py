"""The hidden set-up of the documentation's tested code blocks (conftest.py runs them with Sybil).

The pages show the budgets a user would run (``model.learn(30_000)``, 200k-transition buffers, an evaluation every
2,000 steps). Run as written, the docs' examples would take hours; each page's blocks run instead with these caps,
set before the page's first block and removed after its last:

- ``learn(total_timesteps)`` of ``HierarchicalSAC`` and of SB3's off-policy algorithms: at most ``STEPS`` env steps;
- ``HierarchicalSAC(learning_starts=...)``: at most ``WARMUP`` (so a capped run still trains), ``buffer_size`` and
  ``high_buffer_size``: at most ``BUFFER``;
- ``HierarchyEvalCallback``: an evaluation at most every ``EVAL_EVERY`` steps, at most ``EVAL_EPISODES`` episodes;
  ``HierarchyCheckpointCallback``: a checkpoint at most every ``EVAL_EVERY`` steps;
- SB3's ``evaluate_policy``: at most ``EVAL_EPISODES`` episodes.

Each page runs in its own temporary folder (``model.save("point_shiro")`` and ``runs/`` land there), with
matplotlib's Agg backend. Nothing else changes: a block that fails with these caps fails the tests.
"""

from __future__ import annotations

import functools
import os
import tempfile
from typing import Any

STEPS = 300
WARMUP = 100
BUFFER = 5_000
EVAL_EVERY = 100
EVAL_EPISODES = 2

_STATE: dict[str, Any] = {}


def _capped(value: Any, cap: int) -> Any:
    return min(value, cap) if isinstance(value, int) and not isinstance(value, bool) else value


def _patch(patches: list, owner: Any, name: str, wrap) -> None:
    original = owner.__dict__[name]
    patches.append((owner, name, original))
    setattr(owner, name, wrap(original))


def _cap_learn(original):
    @functools.wraps(original)
    def learn(self, total_timesteps, *args, **kwargs):
        return original(self, _capped(total_timesteps, STEPS), *args, **kwargs)

    return learn


def _cap_keywords(caps: dict[str, int], positions: dict[str, int]):
    """Wrap an ``__init__`` so that the keywords in ``caps`` are at most their cap, given by name or by position."""

    def wrap(original):
        @functools.wraps(original)
        def init(self, *args, **kwargs):
            args = list(args)
            for name, cap in caps.items():
                at = positions.get(name)
                if at is not None and len(args) > at:
                    args[at] = _capped(args[at], cap)
                elif name in kwargs:
                    kwargs[name] = _capped(kwargs[name], cap)
                else:
                    kwargs[name] = cap
            return original(self, *args, **kwargs)

        return init

    return wrap


def setup_page(namespace: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import stable_baselines3.common.evaluation as sb3_evaluation
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    import sb3_shiro.checkpoints as checkpoints
    from sb3_shiro import HierarchicalSAC
    from sb3_shiro.callbacks import HierarchyEvalCallback

    patches: list = []
    _patch(patches, OffPolicyAlgorithm, "learn", _cap_learn)
    _patch(patches, HierarchicalSAC, "learn", _cap_learn)
    # keywords after policy and env: learning_starts, buffer_size, high_buffer_size are given by name in practice
    _patch(patches, HierarchicalSAC, "__init__", _cap_keywords({"learning_starts": WARMUP, "buffer_size": BUFFER}, {}))
    _patch(
        patches,
        HierarchyEvalCallback,
        "__init__",
        _cap_keywords({"eval_freq": EVAL_EVERY, "n_eval_episodes": EVAL_EPISODES}, {"eval_freq": 1, "n_eval_episodes": 2}),
    )
    _patch(
        patches,
        checkpoints.HierarchyCheckpointCallback,
        "__init__",
        _cap_keywords({"save_freq": EVAL_EVERY}, {"save_freq": 0}),
    )
    original_evaluate = sb3_evaluation.evaluate_policy

    @functools.wraps(original_evaluate)
    def evaluate_policy(model, env, n_eval_episodes=10, *args, **kwargs):
        return original_evaluate(model, env, _capped(n_eval_episodes, EVAL_EPISODES), *args, **kwargs)

    patches.append((sb3_evaluation, "evaluate_policy", original_evaluate))
    sb3_evaluation.evaluate_policy = evaluate_policy

    folder = tempfile.TemporaryDirectory(prefix="sb3_shiro_docs_")
    _STATE[id(namespace)] = (patches, folder, os.getcwd())
    os.chdir(folder.name)


def teardown_page(namespace: dict[str, Any]) -> None:
    patches, folder, cwd = _STATE.pop(id(namespace))
    os.chdir(cwd)
    for owner, name, original in reversed(patches):
        setattr(owner, name, original)
    import matplotlib.pyplot as plt

    plt.close("all")
    folder.cleanup()
