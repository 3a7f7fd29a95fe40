"""What every learner kind shares (``LevelLearner``): acting, the critic step, the actor step under an optional KL
constraint, optimisers and the counters; each kind (``sac``, ``td3``, ``crossq``, ``tqc``) adds its update rule and
is built from its ``LevelSpec`` (``sb3_shiro.learners.LEARNERS`` maps a kind to its class).

A learner owns its actor, twin critics, targets, optimisers, (SAC) temperature and (optionally) a
``KLConstraint`` on its actor steps, and works in its level's *scaled* action box [-1, 1]^d: the
algorithm maps subgoals and env actions in and out. Losses are returned as detached tensors so a caller
can average them without a device sync per step.

Why our learners and not SB3's policies and ``SAC.train`` / ``TD3.train``: two levels train every env step, and
SB3's per-update overhead is most of a small network's cost (one thread, 300x300 nets, benchmarks/README.md):
fused Adam on stacked twin critics (0.18 ms per critic step vs 0.70 ms foreach on separate nets), the actor
loss through detached critic weights (TD3 update 8.9 -> 7.0 ms, SAC 11.7 -> 8.0 ms), one foreach Polyak
update (68 us vs 1,150 us), and the off-policy correction's split first layer need direct access to the
networks. The rules themselves are SB3's: tests/test_sb3_equivalence.py runs both on the same weights,
batches and random draws and finds the same losses, temperatures and parameters.
"""

from __future__ import annotations

import contextlib
import copy
from typing import NamedTuple

import torch as th
from stable_baselines3.common.utils import update_learning_rate
from torch import nn
from torch.nn import functional as F

from sb3_shiro.learners.kl import KLConstraint
from sb3_shiro.learners.networks import EnsembleCritic, eval_mode, make_adam
from sb3_shiro.learners.spec import LevelSpec

#: the critic losses of SAC and TD3 (the first: the default)
CRITIC_LOSSES = ("huber", "mse")
# stored actions are clamped this far inside the box before atanh, so edge actions stay finite
ATANH_EPS = 1e-6


def pre_tanh_actions(actions: th.Tensor) -> th.Tensor:
    """``atanh`` of scaled actions, clamped just inside the box so that edge actions stay finite."""
    return th.atanh(actions.clamp(-1.0 + ATANH_EPS, 1.0 - ATANH_EPS))


class LevelBatch(NamedTuple):
    """One level's transitions: inputs, scaled actions, rewards, next inputs, terminal flags."""

    obs: th.Tensor
    actions: th.Tensor
    rewards: th.Tensor
    next_obs: th.Tensor
    dones: th.Tensor


class LevelLearner(nn.Module):
    """What the algorithm needs from a level: act, update, and policy statistics for the KL.

    Built from its ``LevelSpec`` (``spec``, kept as it is). The spec's ``kl_coef`` / ``kl_target`` put a
    ``KLConstraint`` on every actor step (a kind's ``update`` passes its actor loss and batch states to
    ``_actor_step``); both off, the actor step is the plain one. ``family`` says which of the hierarchy's
    per-level options a kind takes: ``"sac"`` (a squashed Gaussian actor and a temperature: SAC, CrossQ, TQC)
    or ``"td3"`` (a deterministic actor and exploration noise).
    """

    kind: str = ""
    #: the kind's name in messages
    title: str = ""
    family: str = ""
    #: the critic losses this kind offers (``critic_loss``), its default first
    critic_losses: tuple[str, ...] = CRITIC_LOSSES
    #: whether the kind keeps a Polyak-averaged copy of its critic (CrossQ has none)
    has_target_critic: bool = True
    #: critic updates per actor update (delayed policy updates; ``LevelSpec.policy_delay``)
    policy_delay: int = 1
    #: factor of the summed per-critic MSE (``critic_loss="mse"``): SB3's SAC.train halves it
    mse_factor: float = 0.5
    #: the spec fields a hierarchy's ``{level}_learner_kwargs`` may set for this kind (it sets the others itself)
    options: tuple[str, ...] = ("n_critics",)

    def __init__(self, spec: LevelSpec) -> None:
        super().__init__()
        if spec.kind != self.kind:
            raise ValueError(f"a {type(self).__name__} is built from a spec of kind {self.kind!r}, not {spec.kind!r}")
        critic_loss = self.critic_losses[0] if spec.critic_loss is None else spec.critic_loss
        if critic_loss not in self.critic_losses:
            raise ValueError(f"critic_loss {critic_loss!r} unknown; choose one of {self.critic_losses}")
        self.spec = spec
        self.obs_dim, self.action_dim = spec.obs_dim, spec.action_dim
        self.gamma, self.tau, self.critic_loss_kind = spec.gamma, spec.tau, critic_loss
        self.critic = self._make_critic(spec)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False) if self.has_target_critic else None
        self.critic_optimizer = self._make_optimizer(self.critic.parameters(), spec.critic_lr)
        self.n_updates = 0
        self.kl_constraint: KLConstraint | None = None
        if spec.kl_coef > 0 or spec.kl_target is not None:
            self.kl_constraint = KLConstraint(spec.kl_coef, spec.kl_target, spec.kl_multiplier_lr)

    # -- building blocks a kind may replace ------------------------------------------------
    def _make_critic(self, spec: LevelSpec) -> nn.Module:
        """The critic: ``n_critics`` stacked Q-networks (``EnsembleCritic``)."""
        return EnsembleCritic(spec.obs_dim, spec.action_dim, spec.net_arch, spec.n_critics, spec.activation_fn)

    def _make_optimizer(self, params, lr: float) -> th.optim.Optimizer:
        """The optimiser of the actor and of the critic."""
        return make_adam(params, lr)

    # -- the common critic step -------------------------------------------------------------
    def _critic_step(self, batch: LevelBatch, next_q: th.Tensor) -> th.Tensor:
        target = batch.rewards + (1.0 - batch.dones) * self.gamma * next_q
        return self._fit_critic(self.critic(batch.obs, batch.actions), target)

    def _fit_critic(self, q: th.Tensor, target: th.Tensor) -> th.Tensor:
        """One optimiser step on ``_critic_loss(q, target)``; returns the loss."""
        loss = self._critic_loss(q, target)
        self.critic_optimizer.zero_grad()  # set_to_none: torch 2 default
        loss.backward()
        self.critic_optimizer.step()
        return loss.detach()

    def _critic_loss(self, q: th.Tensor, target: th.Tensor) -> th.Tensor:
        """Regression of the ``(n_critics, batch)`` Q-values to the ``(batch,)`` target, summed over critics."""
        target = target.unsqueeze(0).expand_as(q)
        if self.critic_loss_kind == "huber":
            return F.smooth_l1_loss(q, target, reduction="none").mean(1).sum()
        return self.mse_factor * F.mse_loss(q, target, reduction="none").mean(1).sum()

    def get_extra_state(self) -> dict[str, int]:
        """The update counter is saved with the weights (TD3's policy delay and the KL schedule use it)."""
        return {"n_updates": self.n_updates}

    def set_extra_state(self, state: dict[str, int]) -> None:
        self.n_updates = int(state["n_updates"])

    def _actor_step(self, loss: th.Tensor, obs: th.Tensor) -> dict[str, th.Tensor]:
        """One optimiser step on the actor's loss; under a KL constraint, shortened by it (``obs``: the
        batch states the KL is taken on), returning its statistics."""
        constraint = self.kl_constraint
        if constraint is not None:
            params = list(self.actor.parameters())
            with th.no_grad():
                old = self.policy_stats(obs)
                before = [p.detach().clone() for p in params]
        self.actor_optimizer.zero_grad()  # set_to_none: torch 2 default
        loss.backward()
        self.actor_optimizer.step()
        if constraint is None:
            return {}
        return constraint.shorten(self.actor_optimizer, params, before, lambda: self.kl(self.policy_stats(obs), old))

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        """Named optimisers (attribute paths, for saving and learning-rate schedules)."""
        opts = {"actor_optimizer": self.actor_optimizer, "critic_optimizer": self.critic_optimizer}
        if self.kl_constraint is not None and self.kl_constraint.optimizer is not None:
            opts["kl_constraint.optimizer"] = self.kl_constraint.optimizer
        return opts

    def set_learning_rates(self, actor_lr: float, critic_lr: float) -> None:
        """The scheduled rates of actor and critic (the temperature's and the KL multiplier's stay fixed)."""
        update_learning_rate(self.actor_optimizer, actor_lr)
        update_learning_rate(self.critic_optimizer, critic_lr)

    def forward(self, obs: th.Tensor) -> th.Tensor:  # nn.Module protocol: the deterministic action
        return self.actor(obs)

    # -- what the off-policy correction asks of a low level ----------------------------------
    def actor_layers(self) -> tuple[nn.Linear | None, nn.Module]:
        """The actor's first hidden layer where it is linear, and the hidden layers after it; ``(None, all hidden
        layers)`` where it is not (CrossQ's BatchRenorm) or there is none. The correction splits a linear first
        layer to score many subgoals at once."""
        trunk = self.actor.trunk
        first = trunk[0] if len(trunk) else None
        if isinstance(first, nn.Linear):
            return first, trunk[1:]
        return None, trunk

    def scoring(self) -> contextlib.AbstractContextManager:
        """The mode the actor is scored in: eval (a BatchRenorm layer applies its running statistics)."""
        return eval_mode(self.actor)

    def fitness_targets(self, actions: th.Tensor, fitness: str) -> th.Tensor:
        """What ``fitness_from_features`` compares: the stored scaled actions (``"mean"``) or their pre-tanh
        values (``"log_prob"``), computed once for all candidates."""
        return pre_tanh_actions(actions) if fitness == "log_prob" else actions

    def fitness_from_features(self, features: th.Tensor, targets: th.Tensor, fitness: str) -> th.Tensor:
        """Per-row score of the stored actions ``targets`` given the actor's hidden features: minus the squared
        error of the mean action (``"mean"``), or their log-likelihood (``"log_prob"``, SAC family only)."""
        if fitness == "mean":
            return -(targets - self.actor.action_from_features(features).float()).pow(2).sum(-1)
        if self.family != "sac":
            raise ValueError(f"fitness 'log_prob' needs a SAC-family learner; this one is {type(self).__name__}")
        return self.log_likelihood_from_features(features, targets)

    # -- to be provided by the kinds ---------------------------------------------------------
    def act(self, obs: th.Tensor, deterministic: bool) -> th.Tensor:
        raise NotImplementedError

    def update(self, batch: LevelBatch) -> dict[str, th.Tensor]:
        raise NotImplementedError

    def policy_stats(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        """The parameters of the action distribution at ``obs``, for the KL between snapshots."""
        raise NotImplementedError

    def kl(self, old: tuple[th.Tensor, ...], new: tuple[th.Tensor, ...]) -> th.Tensor:
        """Mean KL(old || new) over the batch of the two ``policy_stats`` (the constraint passes (new, old))."""
        raise NotImplementedError

    @property
    def temperature(self) -> float | None:
        return None

    @property
    def actor_updates(self) -> int:
        """How many times the actor has changed."""
        return self.n_updates // self.policy_delay

    @property
    def updates_actor_next(self) -> bool:
        """Whether the next ``update`` changes the actor (it waits ``policy_delay`` critic updates)."""
        return (self.n_updates + 1) % self.policy_delay == 0
