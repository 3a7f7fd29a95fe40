"""TD3 as a level learner: SB3's TD3, with its noises in the level's own units (HIRO's code)."""

from __future__ import annotations

import copy

import torch as th

from sb3_shiro.learners.base import LevelBatch, LevelLearner
from sb3_shiro.learners.networks import DeterministicActor, make_adam, polyak_update_
from sb3_shiro.learners.spec import LevelSpec


class TD3Learner(LevelLearner):
    """TD3: deterministic actor, Gaussian exploration, target smoothing, delayed policy updates.

    ``noise_std``, ``target_policy_noise`` and ``target_noise_clip`` are in the level's own units (as in
    HIRO's code) and converted to the scaled box with ``half_range``.
    """

    kind = "td3"
    title = "TD3"
    family = "td3"
    mse_factor = 1.0  # SB3's TD3.train sums the critics' MSEs without SAC's 0.5
    policy_delay = 2

    def __init__(self, spec: LevelSpec) -> None:
        super().__init__(spec)
        if spec.half_range is None:
            raise ValueError("a TD3 level needs its output box's half_range (its noises are in the level's own units)")
        self.actor = DeterministicActor(spec.obs_dim, spec.action_dim, spec.actor_layers, spec.activation_fn)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.actor_optimizer = make_adam(self.actor.parameters(), spec.actor_lr)
        half_range = th.tensor(spec.half_range)  # the spec's tuple of floats: torch's default float32
        self.register_buffer("noise_scaled", spec.noise_std / half_range)
        self.register_buffer("target_noise_scaled", spec.target_policy_noise / half_range)
        self.register_buffer("target_clip_scaled", spec.target_noise_clip / half_range)
        if spec.policy_delay is not None:
            self.policy_delay = spec.policy_delay

    def act(self, obs: th.Tensor, deterministic: bool) -> th.Tensor:
        mu = self.actor(obs)
        if deterministic:
            return mu
        return (mu + th.randn_like(mu) * self.noise_scaled).clamp(-1.0, 1.0)

    def update(self, batch: LevelBatch) -> dict[str, th.Tensor]:
        with th.no_grad():
            mu_next = self.actor_target(batch.next_obs)
            noise = th.randn_like(mu_next) * self.target_noise_scaled
            noise = th.maximum(th.minimum(noise, self.target_clip_scaled), -self.target_clip_scaled)
            next_actions = (mu_next + noise).clamp(-1.0, 1.0)
            next_q = self.critic_target(batch.next_obs, next_actions).min(0).values
        out = {"critic_loss": self._critic_step(batch, next_q)}
        self.n_updates += 1
        if self.n_updates % self.policy_delay == 0:
            # Q1 only (TD3), and no gradient to the critic's weights
            actor_loss = -self.critic(batch.obs, self.actor(batch.obs), members=1, detach_params=True)[0].mean()
            out.update(self._actor_step(actor_loss, batch.obs))
            out["actor_loss"] = actor_loss.detach()
            polyak_update_(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update_(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        return out

    def policy_stats(self, obs: th.Tensor) -> tuple[th.Tensor, ...]:
        return (self.actor(obs),)

    def kl(self, old: tuple[th.Tensor, ...], new: tuple[th.Tensor, ...]) -> th.Tensor:
        # two Gaussians with the exploration covariance and means mu, mu'
        return (0.5 * ((new[0] - old[0]) / self.noise_scaled.clamp_min(1e-8)).pow(2).sum(-1)).mean()
