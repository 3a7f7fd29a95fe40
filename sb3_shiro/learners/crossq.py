"""CrossQ as a level learner (Bhatt et al., ICLR 2024; ``sb3_contrib.CrossQ``), on sb3-contrib's own building blocks
and with its defaults.

It belongs to the SAC family (``SACLearner``'s squashed Gaussian actor and its constant or learned temperature), with
sb3-contrib's update rule: ``BatchRenorm1d`` before every linear layer of the actor and of the critics, no target
network, one joint critic pass over (s, a) and (s', a') so that the batch statistics are those of their mixture, MSE
critic loss, the actor and the temperature updated every ``policy_delay`` (3) critic updates, Adam betas (0.5, 0.999)
for actor and critic. The update follows sb3-contrib's ``train()`` line by line, random draws included (tested
against it).

BatchRenorm layers use batch statistics (and update their running ones) only where ``update`` asks for it;
everything else runs the actor in eval mode: ``act`` and ``policy_stats`` switch to it themselves (and restore
the modes they found), the off-policy correction too, SB3's rollouts and ``predict`` already do.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import partial

import torch as th
from sb3_contrib.common.torch_layers import BatchRenorm, BatchRenorm1d
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.networks import SquashedGaussianActor, eval_mode, make_adam
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec


def batch_renorm_mlp(
    in_dim: int,
    out_dim: int,
    net_arch: Sequence[int],
    activation_fn: type[nn.Module],
    norm: partial,
    normalize_output: bool = False,
) -> nn.Sequential:
    """sb3-contrib's CrossQ layout: ``create_mlp`` with a BatchRenorm layer before every linear layer
    (``out_dim`` 0: no output layer), and, with ``normalize_output``, one more after the last hidden layer
    (the actor's, before its heads)."""
    layers = create_mlp(in_dim, out_dim, list(net_arch), activation_fn, pre_linear_modules=[norm])
    if normalize_output and net_arch:
        layers.append(norm(net_arch[-1]))
    return nn.Sequential(*layers)


class BatchRenormCritic(nn.Module):
    """CrossQ's ``n_critics`` Q-networks (sb3-contrib's ``CrossQCritic`` layout); ``forward`` returns
    ``(n_critics, batch)``. Separate networks, since a BatchRenorm layer normalises over the first dimension."""

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: Sequence[int],
        n_critics: int,
        activation_fn: type[nn.Module],
        norm: partial,
    ) -> None:
        super().__init__()
        self.n_critics = n_critics
        self.q_networks = nn.ModuleList(
            batch_renorm_mlp(obs_dim + action_dim, 1, net_arch, activation_fn, norm) for _ in range(n_critics)
        )

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        x = th.cat([obs, action], dim=1)  # BatchRenorm1d takes (batch, features) only
        return th.stack([q(x).squeeze(1) for q in self.q_networks])


@contextmanager
def frozen(module: nn.Module) -> Iterator[nn.Module]:
    """No gradient to ``module``'s weights inside the block (gradients still flow through it to its inputs)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield module
    finally:
        for p in params:
            p.requires_grad_(True)


class CrossQLearner(SACLearner):
    """CrossQ: BatchRenorm in actor and critics, no target network, joint critic pass, delayed actor.

    Its own settings are the spec's CrossQ group (``critic_net_arch``, ``batch_norm_momentum``,
    ``batch_norm_eps``, ``renorm_warmup_steps``, ``adam_betas``), its ``critic_loss`` (MSE, as sb3-contrib's)
    and ``policy_delay`` (3, sb3-contrib's); there is no ``tau``: no target network.
    """

    kind = "crossq"
    title = "CrossQ"
    critic_losses = ("mse", "huber")
    has_target_critic = False
    policy_delay = 3
    options = (
        "n_critics",
        "critic_loss",
        "policy_delay",
        "critic_net_arch",
        "batch_norm_momentum",
        "batch_norm_eps",
        "renorm_warmup_steps",
        "adam_betas",
    )

    def __init__(self, spec: LevelSpec) -> None:
        # read by the building blocks that the base classes' __init__ calls (SACLearner's sets the policy delay)
        self.norm = partial(
            BatchRenorm1d,
            momentum=float(spec.batch_norm_momentum),
            eps=float(spec.batch_norm_eps),
            warmup_steps=int(spec.renorm_warmup_steps),
        )
        super().__init__(spec)
        self._actor_norms = tuple(m for m in self.actor.modules() if isinstance(m, BatchRenorm))
        self._critic_norms = tuple(m for m in self.critic.modules() if isinstance(m, BatchRenorm))

    def _make_critic(self, spec: LevelSpec) -> nn.Module:
        arch = spec.net_arch if spec.critic_net_arch is None else spec.critic_net_arch
        return BatchRenormCritic(spec.obs_dim, spec.action_dim, arch, spec.n_critics, spec.activation_fn, self.norm)

    def _make_actor(self, spec: LevelSpec) -> SquashedGaussianActor:
        arch = spec.actor_layers
        trunk = batch_renorm_mlp(spec.obs_dim, 0, arch, spec.activation_fn, self.norm, normalize_output=True)
        return SquashedGaussianActor(spec.obs_dim, spec.action_dim, arch, trunk=trunk)  # the trunk has the activation

    def _make_optimizer(self, params, lr: float) -> th.optim.Optimizer:
        return make_adam(params, lr, betas=self.spec.adam_betas)

    @staticmethod
    def _set_norm_training(norms: tuple[BatchRenorm, ...], mode: bool) -> None:
        """Batch statistics (and running-statistics updates) on or off, as sb3-contrib's ``set_bn_training_mode``."""
        for m in norms:
            m.train(mode)  # a BatchRenorm layer has no children: its own flag only

    def update(self, batch: LevelBatch) -> dict[str, th.Tensor]:
        self.n_updates += 1
        out: dict[str, th.Tensor] = {}
        ent_coef = self.log_ent_coef.detach().exp()
        out["ent_coef"] = ent_coef
        with th.no_grad():
            self._set_norm_training(self._actor_norms, False)
            next_actions, next_log_prob = self.actor.sample(batch.next_obs)
        # one pass over (s, a) and (s', a'): the batch statistics of the mixture, as no target network has them
        self._set_norm_training(self._critic_norms, True)
        q_all = self.critic(th.cat([batch.obs, batch.next_obs]), th.cat([batch.actions, next_actions]))
        self._set_norm_training(self._critic_norms, False)
        q, next_q = q_all.split(batch.obs.shape[0], dim=1)
        with th.no_grad():
            target = batch.rewards + (1.0 - batch.dones) * self.gamma * (next_q.min(0).values - ent_coef * next_log_prob)
        out["critic_loss"] = self._fit_critic(q, target)

        if self.n_updates % self.policy_delay == 0:
            self._set_norm_training(self._actor_norms, True)
            actions_pi, log_prob = self.actor.sample(batch.obs)
            self._set_norm_training(self._actor_norms, False)
            self._temperature_step(log_prob, out)
            with frozen(self.critic):  # the actor's loss reaches the actions, not the critic's weights
                q_pi = self.critic(batch.obs, actions_pi).min(0).values
            actor_loss = (ent_coef * log_prob - q_pi).mean()
            out.update(self._actor_step(actor_loss, batch.obs))
            out["actor_loss"] = actor_loss.detach()
            out["entropy"] = -log_prob.detach().mean()
        return out

    def act(self, obs: th.Tensor, deterministic: bool) -> th.Tensor:
        """An action with BatchRenorm on its running statistics (which stay untouched), in any mode."""
        with eval_mode(self.actor):
            return super().act(obs, deterministic)

    def policy_stats(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        """The acting policy's distribution: BatchRenorm on its running statistics, which stay untouched."""
        with eval_mode(self.actor):
            return super().policy_stats(obs)
