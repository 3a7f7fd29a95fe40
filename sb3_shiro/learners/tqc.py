"""TQC as a level learner (Kuznetsov et al., ICML 2020; ``sb3_contrib.TQC``), with sb3-contrib's defaults.

A SAC-family learner whose ``n_critics`` critics have ``n_quantiles`` quantiles each (stacked, as ``EnsembleCritic``);
the target pools the target critics' quantiles at (s', a') and drops the ``top_quantiles_to_drop_per_net * n_critics``
largest; the loss is sb3-contrib's ``quantile_huber_loss``; the actor maximises the mean of every quantile. The update
follows sb3-contrib's ``train()``, random draws included (tested against it).
"""

from __future__ import annotations

import torch as th
from sb3_contrib.common.utils import quantile_huber_loss
from torch import nn

from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.networks import EnsembleCritic
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec


class TQCLearner(SACLearner):
    """TQC: truncated mixture of quantile critics (the spec's TQC group: ``n_quantiles``,
    ``top_quantiles_to_drop_per_net``; the critic loss is the quantile Huber loss). ``SACLearner``'s update with
    TQC's target and actor value: ``policy_delay`` d > 1 steps the actor, a learned temperature and the targets
    at every d-th critic update, as there."""

    kind = "tqc"
    title = "TQC"
    critic_losses = ("quantile_huber",)
    options = ("n_critics", "policy_delay", "n_quantiles", "top_quantiles_to_drop_per_net")

    def __init__(self, spec: LevelSpec) -> None:
        self.n_quantiles = int(spec.n_quantiles)
        self.top_quantiles_to_drop_per_net = int(spec.top_quantiles_to_drop_per_net)
        super().__init__(spec)
        self.n_target_quantiles = (self.n_quantiles - self.top_quantiles_to_drop_per_net) * spec.n_critics

    def _make_critic(self, spec: LevelSpec) -> nn.Module:
        return EnsembleCritic(
            spec.obs_dim, spec.action_dim, spec.net_arch, spec.n_critics, spec.activation_fn, n_outputs=self.n_quantiles
        )

    def _critic_loss(self, q: th.Tensor, target: th.Tensor) -> th.Tensor:
        """sb3-contrib's quantile Huber loss of the ``(n_critics, batch, n_quantiles)`` quantiles against the
        ``(batch, n_target_quantiles)`` truncated target, averaged over every pair (``sum_over_quantiles=False``)."""
        quantiles, targets = q.permute(1, 0, 2), target.unsqueeze(1)
        return quantile_huber_loss(quantiles, targets, sum_over_quantiles=False)  # pragma: no mutate: None is False there

    def _soft_target(self, batch: LevelBatch, ent_coef: th.Tensor) -> th.Tensor:
        """sb3-contrib's truncated target: the lowest ``n_target_quantiles`` of all target critics' quantiles at
        (s', a'), a' ~ pi(s'), less alpha log pi(a' | s'), discounted onto the reward; ``(batch, n_target_quantiles)``."""
        next_actions, next_log_prob = self.actor.sample(batch.next_obs)
        pooled = self.critic_target(batch.next_obs, next_actions).permute(1, 0, 2).reshape(batch.obs.shape[0], -1)
        kept = pooled.sort(dim=1).values[:, : self.n_target_quantiles]
        return batch.rewards.unsqueeze(1) + (1.0 - batch.dones).unsqueeze(1) * self.gamma * (
            kept - ent_coef * next_log_prob.unsqueeze(1)
        )

    def _actor_q(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """sb3-contrib's: the mean of every critic's quantiles, with gradients to the actions only."""
        return self.critic(obs, actions, detach_params=True).mean(dim=(0, 2))
