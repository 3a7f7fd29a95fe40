"""The fast learners (stacked twin critics, fused Adam, detached critic weights in the actor loss)
compute the same losses and gradients as a plain textbook SAC / TD3 written with separate
``nn.Linear`` critics, on fixed inputs and noise, to float32 tolerance."""

from __future__ import annotations

import math

import pytest
import torch as th
from sb3_match import plain_critics, random_batch
from small_learners import capture_grads
from torch.nn import functional as F

from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec
from sb3_shiro.learners.td3 import TD3Learner

B, OBS, ACT, ARCH, GAMMA = 16, 7, 3, [32, 32], 0.99
TOL = dict(rtol=1e-4, atol=1e-5)


def batch(seed: int = 0) -> LevelBatch:
    return random_batch(seed, B, OBS, ACT, done_fraction=0.2)


def plain_q(critics, obs, act) -> list[th.Tensor]:
    x = th.cat([obs, act], -1)
    return [c(x).squeeze(-1) for c in critics]


def ensemble_grads(ens) -> list[th.Tensor]:
    """The ensemble's gradients laid out like ``plain_critics``' parameters."""
    out = []
    for i in range(ens.n_critics):
        for layer in ens.layers:
            out += [layer.weight.grad[i].T, layer.bias.grad[i, 0]]
    return out


def plain_sample(actor, obs, noise):
    mean, log_std = actor.head(actor.trunk(obs)).chunk(2, -1)
    log_std = log_std.clamp(-20, 2)
    u = mean + log_std.exp() * noise
    logp = th.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(-1)
    logp = logp - th.log(1 - th.tanh(u.double()) ** 2).float().sum(-1)
    return th.tanh(u), logp


@pytest.mark.parametrize("learned", [True, False])
def test_sac_update_matches_plain_sac(learned):
    th.manual_seed(0)
    sac = SACLearner(
        LevelSpec("sac", OBS, ACT, ARCH, GAMMA, 1e-4, 1e-3, ent_coef="auto_0.5" if learned else 0.5, critic_loss="huber")
    )
    critics = plain_critics(sac.critic)
    targets = plain_critics(sac.critic_target)
    actor = __import__("copy").deepcopy(sac.actor)
    log_alpha = sac.log_ent_coef.detach().clone()
    b = batch()
    critic_grads = capture_grads(sac.critic_optimizer, lambda: ensemble_grads(sac.critic))
    actor_grads = capture_grads(sac.actor_optimizer, lambda: [p.grad for p in sac.actor.parameters()])

    th.manual_seed(1)
    out = sac.update(b)

    th.manual_seed(1)
    noise_pi, noise_next = th.randn(B, ACT), th.randn(B, ACT)
    a_pi, logp = plain_sample(actor, b.obs, noise_pi)
    alpha = math.exp(float(log_alpha))
    if learned:
        ent_loss = -(log_alpha * (logp.detach() + sac.target_entropy)).mean()
        assert th.allclose(out["ent_coef_loss"], ent_loss, **TOL)
    with th.no_grad():
        a_next, logp_next = plain_sample(actor, b.next_obs, noise_next)
        q_next = th.min(*plain_q(targets, b.next_obs, a_next)) - alpha * logp_next
        y = b.rewards + (1 - b.dones) * GAMMA * q_next
    critic_loss = sum(F.smooth_l1_loss(q, y) for q in plain_q(critics, b.obs, b.actions))
    assert th.allclose(out["critic_loss"], critic_loss, **TOL)
    ref_grads = th.autograd.grad(critic_loss, [p for c in critics for p in c.parameters()])
    for got, want in zip(critic_grads[0], ref_grads):
        assert th.allclose(got, want, **TOL)

    # the actor's step sees the critic after its own Adam step: apply the same step to the plain critics
    opt = th.optim.Adam([p for c in critics for p in c.parameters()], lr=1e-3)
    for p, g in zip([p for c in critics for p in c.parameters()], ref_grads):
        p.grad = g
    opt.step()
    actor_loss = (alpha * logp - th.min(*plain_q(critics, b.obs, a_pi))).mean()
    assert th.allclose(out["actor_loss"], actor_loss, **TOL)
    ref_actor_grads = th.autograd.grad(actor_loss, list(actor.parameters()))
    for got, want in zip(actor_grads[0], ref_actor_grads):
        assert th.allclose(got, want, **TOL)


def test_td3_update_matches_plain_td3():
    th.manual_seed(0)
    half = th.tensor([2.0, 1.0, 0.5])
    td3 = TD3Learner(LevelSpec("td3", OBS, ACT, ARCH, GAMMA, 1e-4, 1e-3, half_range=half, policy_delay=2, critic_loss="mse"))
    critics, targets = plain_critics(td3.critic), plain_critics(td3.critic_target)
    actor_target = __import__("copy").deepcopy(td3.actor_target)
    actor = __import__("copy").deepcopy(td3.actor)
    b = batch(1)
    critic_grads = capture_grads(td3.critic_optimizer, lambda: ensemble_grads(td3.critic))
    actor_grads = capture_grads(td3.actor_optimizer, lambda: [p.grad for p in td3.actor.parameters()])
    th.manual_seed(3)
    td3.update(b)  # update 1: critic only
    assert len(actor_grads) == 0
    th.manual_seed(4)
    out = td3.update(b)  # update 2: critic and delayed actor
    assert len(actor_grads) == 1 and len(critic_grads) == 2

    # replay update 1 on the plain networks
    opt = th.optim.Adam([p for c in critics for p in c.parameters()], lr=1e-3)

    def critic_step(seed):
        th.manual_seed(seed)
        with th.no_grad():
            mu = actor_target(b.next_obs)
            noise = (th.randn_like(mu) * (0.2 / half)).clamp(-0.5 / half, 0.5 / half)
            y = b.rewards + (1 - b.dones) * GAMMA * th.min(*plain_q(targets, b.next_obs, (mu + noise).clamp(-1, 1)))
        loss = sum(F.mse_loss(q, y) for q in plain_q(critics, b.obs, b.actions))  # SB3's TD3: no 0.5
        grads = th.autograd.grad(loss, [p for c in critics for p in c.parameters()])
        for p, g in zip([p for c in critics for p in c.parameters()], grads):
            p.grad = g
        opt.step()
        return loss, grads

    critic_step(3)
    loss, grads = critic_step(4)
    assert th.allclose(out["critic_loss"], loss, **TOL)
    for got, want in zip(critic_grads[1], grads):
        assert th.allclose(got, want, **TOL)
    actor_loss = -plain_q(critics, b.obs, actor(b.obs))[0].mean()
    assert th.allclose(out["actor_loss"], actor_loss, **TOL)
    for got, want in zip(actor_grads[0], th.autograd.grad(actor_loss, list(actor.parameters()))):
        assert th.allclose(got, want, **TOL)
