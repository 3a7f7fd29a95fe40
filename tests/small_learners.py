"""Small learners for the learners' unit tests: a spec of a 5-dim observation and a 2-dim action with (16, 16)
nets, the SAC and TD3 learners built from it, parameter snapshots, and a recorder of the gradients an optimiser
steps with."""

from __future__ import annotations

import torch as th

from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec
from sb3_shiro.learners.td3 import TD3Learner

OBS_DIM, ACT_DIM = 5, 2


def small_spec(kind: str, **kw) -> LevelSpec:
    """A ``kind`` level's spec with small nets and rates of 1e-3; ``kw`` overrides any field."""
    opts = dict(obs_dim=OBS_DIM, action_dim=ACT_DIM, net_arch=[16, 16], gamma=0.99, actor_lr=1e-3, critic_lr=1e-3)
    return LevelSpec(kind, **{**opts, **kw})


def small_sac(**kw) -> SACLearner:
    return SACLearner(small_spec("sac", **kw))


def small_td3(half_range=(1.0, 1.0), **kw) -> TD3Learner:
    return TD3Learner(small_spec("td3", half_range=half_range, **kw))


def snapshot(module: th.nn.Module) -> list[th.Tensor]:
    """Copies of ``module``'s parameters, to compare after an update."""
    return [p.detach().clone() for p in module.parameters()]


def same(a: list[th.Tensor], b: list[th.Tensor]) -> bool:
    return all(th.equal(x, y) for x, y in zip(a, b))


def capture_grads(optimizer: th.optim.Optimizer, params_fn) -> list[list[th.Tensor]]:
    """Record the gradients each time ``optimizer.step`` runs."""
    seen: list[list[th.Tensor]] = []
    step = optimizer.step

    def recording_step(*args, **kwargs):
        seen.append([g.clone() for g in params_fn()])
        return step(*args, **kwargs)

    optimizer.step = recording_step
    return seen
