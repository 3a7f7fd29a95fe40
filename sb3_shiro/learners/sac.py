"""SAC as a level learner: SB3's soft actor-critic, and the variations of SHIRO's code's soft levels."""

from __future__ import annotations

import math

import torch as th
from torch import nn

from sb3_shiro.learners.base import LevelBatch, LevelLearner
from sb3_shiro.learners.networks import (
    SquashedGaussianActor,
    gaussian_kl,
    gaussian_log_likelihood,
    make_adam,
    polyak_update_,
)
from sb3_shiro.learners.spec import LevelSpec


class SACLearner(LevelLearner):
    """Soft actor-critic: tanh-Gaussian actor, twin critics, constant or learned temperature.

    SB3's SAC by default. ``policy_delay`` d > 1 keeps TD3's scaffolding as SHIRO's code does for its soft
    levels: the critics step at every update, the actor, a learned temperature and the targets at every d-th
    (``policy_delay``); ``actor_q``, ``ent_coef_loss`` and ``actor_init`` choose the other parts of that code's
    rule (the first critic in the actor's loss, pfrl's temperature loss, xavier-initialised actors).
    """

    kind = "sac"
    title = "SAC"
    family = "sac"
    options = ("n_critics", "policy_delay", "actor_q", "ent_coef_loss", "actor_init")

    def __init__(self, spec: LevelSpec) -> None:
        if spec.policy_delay is not None:
            self.policy_delay = spec.policy_delay
        super().__init__(spec)
        self.actor = self._make_actor(spec)
        if spec.actor_init == "xavier":
            for layer in self.actor.modules():
                if isinstance(layer, nn.Linear):
                    nn.init.xavier_uniform_(layer.weight)
        self.actor_optimizer = self._make_optimizer(self.actor.parameters(), spec.actor_lr)
        init, self.learn_ent_coef = spec.ent_coef_start, spec.learns_ent_coef
        self.target_entropy = -float(spec.action_dim) if spec.target_entropy == "auto" else float(spec.target_entropy)
        self.log_ent_coef = nn.Parameter(th.tensor(math.log(init)), requires_grad=self.learn_ent_coef)
        self.ent_coef_optimizer = make_adam([self.log_ent_coef], spec.ent_coef_learning_rate) if self.learn_ent_coef else None

    def _make_actor(self, spec: LevelSpec) -> SquashedGaussianActor:
        """The actor: a squashed Gaussian over an MLP trunk."""
        return SquashedGaussianActor(spec.obs_dim, spec.action_dim, spec.actor_layers, spec.activation_fn)

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        opts = super().optimizers()
        if self.ent_coef_optimizer is not None:
            opts["ent_coef_optimizer"] = self.ent_coef_optimizer
        return opts

    @property
    def temperature(self) -> float:
        return float(self.log_ent_coef.detach().exp())

    def act(self, obs: th.Tensor, deterministic: bool) -> th.Tensor:
        if deterministic:
            return self.actor(obs)
        return self.actor.sample(obs)[0]

    def log_likelihood_from_features(self, features: th.Tensor, pre_tanh: th.Tensor) -> th.Tensor:
        """Log-density of stored actions, given as ``pre_tanh_actions`` (computed once per stored action when
        many goals are scored against it), under the pre-tanh Gaussian of the actor trunk's output ``features``,
        in float32 (the tanh Jacobian term is dropped: it depends on the actions only, so it never changes an
        argmax over goals)."""
        mean, log_std = self.actor.dist_params_from_features(features)
        return gaussian_log_likelihood(mean.float(), log_std.float(), pre_tanh)

    def _temperature_step(self, log_prob: th.Tensor, out: dict[str, th.Tensor]) -> th.Tensor:
        """One step of a learned temperature toward the target entropy (none for a constant one), from the
        log-probabilities of fresh actions; returns alpha as it was before the step (the update's alpha)."""
        ent_coef = self.log_ent_coef.detach().exp()
        if self.learn_ent_coef:
            # minimised over log alpha; pfrl's form weighs its gradient by alpha
            weight = self.log_ent_coef if self.spec.ent_coef_loss == "log_alpha" else self.log_ent_coef.exp()
            ent_loss = -(weight * (log_prob.detach() + self.target_entropy)).mean()
            self.ent_coef_optimizer.zero_grad()  # set_to_none: torch 2 default
            ent_loss.backward()
            self.ent_coef_optimizer.step()
            out["ent_coef_loss"] = ent_loss.detach()
        out["ent_coef"] = ent_coef
        return ent_coef

    def update(self, batch: LevelBatch) -> dict[str, th.Tensor]:
        # SB3's order: the fresh actions and the temperature's step first; the critic and the actor then both
        # use the temperature from before that step (as SHIRO's code, whose temperature steps after the actor)
        out: dict[str, th.Tensor] = {}
        moves = self.updates_actor_next
        if moves:
            actions_pi, log_prob = self.actor.sample(batch.obs)
            ent_coef = self._temperature_step(log_prob, out)
        else:
            ent_coef = out["ent_coef"] = self.log_ent_coef.detach().exp()

        with th.no_grad():
            target = self._soft_target(batch, ent_coef)
        out["critic_loss"] = self._fit_critic(self.critic(batch.obs, batch.actions), target)

        if moves:
            actor_loss = (ent_coef * log_prob - self._actor_q(batch.obs, actions_pi)).mean()
            out.update(self._actor_step(actor_loss, batch.obs))
            out["actor_loss"] = actor_loss.detach()
            out["entropy"] = -log_prob.detach().mean()
            polyak_update_(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        self.n_updates += 1
        return out

    def _soft_target(self, batch: LevelBatch, ent_coef: th.Tensor) -> th.Tensor:
        """The soft TD target r + gamma (1 - done) (min_i Q'_i(s', a') - alpha log pi(a' | s')), a' ~ pi(s')."""
        next_actions, next_log_prob = self.actor.sample(batch.next_obs)
        next_q = self.critic_target(batch.next_obs, next_actions).min(0).values - ent_coef * next_log_prob
        return batch.rewards + (1.0 - batch.dones) * self.gamma * next_q

    def _actor_q(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The critics' value that the actor maximises (``actor_q``), with gradients to the actions only."""
        if self.spec.actor_q == "first":
            return self.critic(obs, actions, members=1, detach_params=True)[0]
        return self.critic(obs, actions, detach_params=True).min(0).values

    def policy_stats(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        return self.actor.dist_params(obs)

    def kl(self, old: tuple[th.Tensor, ...], new: tuple[th.Tensor, ...]) -> th.Tensor:
        return gaussian_kl(old[0], old[1], new[0], new[1]).mean()
