"""CrossQ and TQC as level learners, on sb3-contrib's own building blocks and with its defaults.

Both belong to the SAC family (``SACLearner``'s squashed Gaussian actor and its constant or learned
temperature); each has sb3-contrib's update rule:

* **CrossQ** (Bhatt et al., ICLR 2024; ``sb3_contrib.CrossQ``): ``BatchRenorm1d`` before every linear layer
  of the actor and of the critics, no target network, one joint critic pass over (s, a) and (s', a') so
  that the batch statistics are those of their mixture, MSE critic loss, the actor and the temperature
  updated every ``policy_delay`` (3) critic updates, Adam betas (0.5, 0.999) for actor and critic.
* **TQC** (Kuznetsov et al., ICML 2020; ``sb3_contrib.TQC``): ``n_critics`` critics of ``n_quantiles``
  quantiles each (stacked, as ``EnsembleCritic``); the target pools the target critics' quantiles at
  (s', a') and drops the ``top_quantiles_to_drop_per_net * n_critics`` largest; the loss is sb3-contrib's
  ``quantile_huber_loss``; the actor maximises the mean of every quantile.

The update steps follow sb3-contrib's ``train()`` line by line, random draws included (tested against it).
The networks' sizes, learning rates, gamma, tau and the temperature's options come from the caller (in the
hierarchy: ``HierarchicalSAC``'s own arguments); the rest has sb3-contrib's defaults.

BatchRenorm layers use batch statistics (and update their running ones) only where ``update`` asks for it;
everything else runs the actor in eval mode: ``act`` and ``policy_stats`` switch to it themselves (and restore
the modes they found), the off-policy correction too, SB3's rollouts and ``predict`` already do.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import partial

import torch as th
from sb3_contrib.common.torch_layers import BatchRenorm, BatchRenorm1d
from sb3_contrib.common.utils import quantile_huber_loss
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_shiro.common.learners import DEFAULT_KL_MULTIPLIER_LR, LevelBatch, SACLearner, make_adam
from sb3_shiro.common.networks import EnsembleCritic, SquashedGaussianActor, eval_mode, polyak_update_


def batch_renorm_mlp(
    in_dim: int,
    out_dim: int,
    net_arch: Sequence[int],
    activation_fn: type[nn.Module],
    norm: partial,
    normalize_output: bool = False,
) -> nn.Sequential:
    """sb3-contrib's CrossQ layout: ``create_mlp`` with a BatchRenorm layer before every linear layer
    (``out_dim`` -1: no output layer), and, with ``normalize_output``, one more after the last hidden layer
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
        x = th.cat([obs, action], dim=-1)
        return th.stack([q(x).squeeze(-1) for q in self.q_networks])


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


def _check_positive_int(name: str, value: int, minimum: int = 1) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class CrossQLearner(SACLearner):
    """CrossQ: BatchRenorm in actor and critics, no target network, joint critic pass, delayed actor.

    :param critic_net_arch: hidden layers of the critics (default ``net_arch``; sb3-contrib's default
        policy has (256, 256) actors and (1024, 1024) critics); the actor's are ``actor_net_arch`` (default
        ``net_arch``)
    :param critic_loss: ``"mse"`` (sb3-contrib) or ``"huber"``
    :param policy_delay: critic updates per actor and temperature update
    :param batch_norm_momentum: rate of the BatchRenorm running statistics
    :param batch_norm_eps: added to the variances
    :param renorm_warmup_steps: BatchRenorm steps with plain batch statistics before the running ones
        correct them
    :param adam_betas: Adam's betas for actor and critic (the temperature's Adam keeps (0.9, 0.999))
    The other parameters are ``SACLearner``'s (there is no ``tau``: no target network).
    """

    kind = "crossq"
    has_target_critic = False

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: Sequence[int],
        gamma: float,
        actor_lr: float,
        critic_lr: float,
        ent_coef: float | str = "auto",
        target_entropy: float | str = "auto",
        ent_coef_lr: float = 3e-5,
        n_critics: int = 2,
        critic_loss: str = "mse",
        activation_fn: type[nn.Module] = nn.ReLU,
        policy_delay: int = 3,
        critic_net_arch: Sequence[int] | None = None,
        batch_norm_momentum: float = 0.01,
        batch_norm_eps: float = 0.001,
        renorm_warmup_steps: int = 100_000,
        adam_betas: Sequence[float] = (0.5, 0.999),
        actor_net_arch: Sequence[int] | None = None,
        kl_coef: float = 0.0,
        kl_target: float | None = None,
        kl_multiplier_lr: float = DEFAULT_KL_MULTIPLIER_LR,
    ) -> None:
        # read by the building blocks that the base classes' __init__ calls
        self.policy_delay = _check_positive_int("policy_delay", policy_delay)
        if not 0.0 < batch_norm_momentum <= 1.0:
            raise ValueError(f"batch_norm_momentum must lie in (0, 1], got {batch_norm_momentum!r}")
        if not (math.isfinite(batch_norm_eps) and batch_norm_eps > 0):
            raise ValueError(f"batch_norm_eps must be a positive finite number, got {batch_norm_eps!r}")
        warmup = _check_positive_int("renorm_warmup_steps", renorm_warmup_steps, minimum=0)
        betas = tuple(float(b) for b in adam_betas)
        if len(betas) != 2 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"adam_betas must be two numbers in [0, 1), got {adam_betas!r}")
        self.adam_betas = betas
        self.critic_net_arch = (
            None if critic_net_arch is None else [_check_positive_int("critic_net_arch", w) for w in critic_net_arch]
        )
        self.norm = partial(BatchRenorm1d, momentum=float(batch_norm_momentum), eps=float(batch_norm_eps), warmup_steps=warmup)
        # tau is unused: sb3-contrib's CrossQ sets it to 1.0, as there is no target network
        super().__init__(
            obs_dim,
            action_dim,
            net_arch,
            gamma,
            1.0,
            actor_lr,
            critic_lr,
            ent_coef,
            target_entropy,
            ent_coef_lr,
            n_critics,
            critic_loss,
            activation_fn,
            actor_net_arch,
            kl_coef=kl_coef,
            kl_target=kl_target,
            kl_multiplier_lr=kl_multiplier_lr,
        )
        self._actor_norms = tuple(m for m in self.actor.modules() if isinstance(m, BatchRenorm))
        self._critic_norms = tuple(m for m in self.critic.modules() if isinstance(m, BatchRenorm))

    def _make_critic(self, obs_dim, action_dim, net_arch, n_critics, activation_fn) -> nn.Module:
        arch = net_arch if self.critic_net_arch is None else self.critic_net_arch
        return BatchRenormCritic(obs_dim, action_dim, arch, n_critics, activation_fn, self.norm)

    def _make_actor(self, obs_dim, action_dim, net_arch, activation_fn) -> SquashedGaussianActor:
        trunk = batch_renorm_mlp(obs_dim, -1, net_arch, activation_fn, self.norm, normalize_output=True)
        return SquashedGaussianActor(obs_dim, action_dim, net_arch, activation_fn, trunk=trunk)

    def _make_optimizer(self, params, lr: float) -> th.optim.Optimizer:
        return make_adam(params, lr, betas=self.adam_betas)

    @staticmethod
    def _set_norm_training(norms: tuple[BatchRenorm, ...], mode: bool) -> None:
        """Batch statistics (and running-statistics updates) on or off, as sb3-contrib's ``set_bn_training_mode``."""
        for m in norms:
            m.training = mode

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


class TQCLearner(SACLearner):
    """TQC: truncated mixture of quantile critics.

    :param n_quantiles: quantiles per critic
    :param top_quantiles_to_drop_per_net: how many of the largest pooled target quantiles are dropped, per critic
    The other parameters are ``SACLearner``'s (the critic loss is the quantile Huber loss).
    """

    kind = "tqc"
    critic_losses = ("quantile_huber",)

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: Sequence[int],
        gamma: float,
        tau: float,
        actor_lr: float,
        critic_lr: float,
        ent_coef: float | str = "auto",
        target_entropy: float | str = "auto",
        ent_coef_lr: float = 3e-5,
        n_critics: int = 2,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_quantiles: int = 25,
        top_quantiles_to_drop_per_net: int = 2,
        actor_net_arch: Sequence[int] | None = None,
        kl_coef: float = 0.0,
        kl_target: float | None = None,
        kl_multiplier_lr: float = DEFAULT_KL_MULTIPLIER_LR,
    ) -> None:
        self.n_quantiles = _check_positive_int("n_quantiles", n_quantiles)
        drop = _check_positive_int("top_quantiles_to_drop_per_net", top_quantiles_to_drop_per_net, minimum=0)
        if drop >= self.n_quantiles:
            raise ValueError(
                f"top_quantiles_to_drop_per_net ({drop}) must be below n_quantiles ({self.n_quantiles}): "
                "the target needs at least one quantile per critic"
            )
        self.top_quantiles_to_drop_per_net = drop
        super().__init__(
            obs_dim,
            action_dim,
            net_arch,
            gamma,
            tau,
            actor_lr,
            critic_lr,
            ent_coef,
            target_entropy,
            ent_coef_lr,
            n_critics,
            "quantile_huber",
            activation_fn,
            actor_net_arch,
            kl_coef=kl_coef,
            kl_target=kl_target,
            kl_multiplier_lr=kl_multiplier_lr,
        )
        self.n_target_quantiles = (self.n_quantiles - drop) * n_critics

    def _make_critic(self, obs_dim, action_dim, net_arch, n_critics, activation_fn) -> nn.Module:
        return EnsembleCritic(obs_dim, action_dim, net_arch, n_critics, activation_fn, n_outputs=self.n_quantiles)

    def _critic_loss(self, q: th.Tensor, target: th.Tensor) -> th.Tensor:
        """sb3-contrib's quantile Huber loss of the ``(n_critics, batch, n_quantiles)`` quantiles against the
        ``(batch, n_target_quantiles)`` truncated target, averaged over every pair (``sum_over_quantiles=False``)."""
        return quantile_huber_loss(q.permute(1, 0, 2), target.unsqueeze(1), sum_over_quantiles=False)

    def update(self, batch: LevelBatch) -> dict[str, th.Tensor]:
        actions_pi, log_prob = self.actor.sample(batch.obs)
        out: dict[str, th.Tensor] = {}
        ent_coef = self._temperature_step(log_prob, out)
        with th.no_grad():
            next_actions, next_log_prob = self.actor.sample(batch.next_obs)
            pooled = self.critic_target(batch.next_obs, next_actions).permute(1, 0, 2).reshape(batch.obs.shape[0], -1)
            kept = pooled.sort(dim=1).values[:, : self.n_target_quantiles]
            target = batch.rewards.unsqueeze(1) + (1.0 - batch.dones).unsqueeze(1) * self.gamma * (
                kept - ent_coef * next_log_prob.unsqueeze(1)
            )
        out["critic_loss"] = self._fit_critic(self.critic(batch.obs, batch.actions), target)

        q_pi = self.critic(batch.obs, actions_pi, detach_params=True).mean(dim=(0, 2))
        actor_loss = (ent_coef * log_prob - q_pi).mean()
        out.update(self._actor_step(actor_loss, batch.obs))
        out["actor_loss"] = actor_loss.detach()
        out["entropy"] = -log_prob.detach().mean()
        polyak_update_(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        self.n_updates += 1
        return out
