"""The parts of the learners' update rules that the equivalence tests (against SB3, sb3-contrib and a textbook
update) leave open, each stated on small nets: bounds that their random batches never reach, what the actor's step
must leave alone (the critics' gradients, the targets' ``requires_grad``), dtypes, and the refusals' messages.
``docs/development_mutation.md`` says how these were found (mutation testing)."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import torch as th
from sb3_match import random_batch
from small_learners import ACT_DIM, OBS_DIM, capture_grads, same, small_sac, small_spec, small_td3, snapshot
from torch import nn

from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.crossq import CrossQLearner
from sb3_shiro.learners.kl import MIN_KL_MULTIPLIER, KLConstraint, adam_model_gain
from sb3_shiro.learners.networks import make_adam
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.td3 import TD3Learner
from sb3_shiro.learners.tqc import TQCLearner

th.set_num_threads(1)  # tiny nets


def _batch(n: int = 32, seed: int = 0) -> LevelBatch:
    return random_batch(seed, n, OBS_DIM, ACT_DIM)


def _saturate(actor: nn.Module, sign: th.Tensor) -> None:
    """Push a deterministic actor's output to the box's edges: ``sign`` (+1 / -1 per action dim) at every state."""
    last = [m for m in actor.modules() if isinstance(m, nn.Linear)][-1]
    with th.no_grad():
        last.weight.zero_()
        last.bias.copy_(10.0 * sign)


def _record_inputs(module: nn.Module) -> list[tuple[th.Tensor, ...]]:
    """The positional inputs of every call of ``module`` from now on."""
    calls: list[tuple[th.Tensor, ...]] = []
    module.register_forward_hook(lambda _m, args, _out: calls.append(tuple(a.detach().clone() for a in args)))
    return calls


def _record_outputs(module: nn.Module) -> list[th.Tensor]:
    outputs: list[th.Tensor] = []
    module.register_forward_hook(lambda _m, _args, out: outputs.append(out.detach().clone()))
    return outputs


def _critic_grads_at_its_step(learner) -> list[list[th.Tensor]]:
    """The critics' gradients each time the critic optimiser steps, from now on."""
    return capture_grads(learner.critic_optimizer, lambda: [p.grad for p in learner.critic.parameters()])


# ------------------------------------------------------------------------------------------------
# TD3
def test_td3_without_half_range_is_refused_by_name():
    message = "a TD3 level needs its output box's half_range (its noises are in the level's own units)"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        TD3Learner(small_spec("td3"))


def test_td3_networks_use_the_specs_activation_and_frozen_targets():
    learner = small_td3(activation_fn=nn.Tanh)
    for net in (learner.actor, learner.actor_target, learner.critic, learner.critic_target):
        kinds = {type(m) for m in net.modules()}
        assert nn.Tanh in kinds and nn.ReLU not in kinds
    assert all(not p.requires_grad for p in learner.actor_target.parameters())
    assert all(not p.requires_grad for p in learner.critic_target.parameters())
    assert all(p.requires_grad for p in learner.actor.parameters())


def test_a_learner_is_built_from_a_spec_of_its_kind():
    message = "a TD3Learner is built from a spec of kind 'td3', not 'sac'"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        TD3Learner(small_spec("sac", half_range=(1.0, 1.0)))


def test_the_optimisers_are_named_by_their_attribute_paths():
    assert set(small_td3().optimizers()) == {"actor_optimizer", "critic_optimizer"}
    assert set(small_sac(ent_coef=0.1).optimizers()) == {"actor_optimizer", "critic_optimizer"}
    learned = small_sac(ent_coef="auto", kl_target=1e-3).optimizers()
    assert set(learned) == {"actor_optimizer", "critic_optimizer", "ent_coef_optimizer", "kl_constraint.optimizer"}
    learner = small_sac(ent_coef="auto")
    assert learner.optimizers()["critic_optimizer"] is learner.critic_optimizer
    assert learner.optimizers()["actor_optimizer"] is learner.actor_optimizer


def test_scheduled_rates_reach_actor_and_critic_only():
    learner = small_sac(ent_coef="auto", ent_coef_learning_rate=3e-4)
    learner.set_learning_rates(0.5, 0.25)
    assert [g["lr"] for g in learner.actor_optimizer.param_groups] == [0.5]
    assert [g["lr"] for g in learner.critic_optimizer.param_groups] == [0.25]
    assert [g["lr"] for g in learner.ent_coef_optimizer.param_groups] == [3e-4]
    obs = _batch().obs
    th.testing.assert_close(learner(obs), learner.actor(obs))


def test_td3_noises_are_float32_for_a_float64_half_range():
    learner = small_td3(half_range=np.array([2.0, 4.0]), noise_std=1.0)
    for name in ("noise_scaled", "target_noise_scaled", "target_clip_scaled"):
        assert getattr(learner, name).dtype == th.float32
    th.testing.assert_close(learner.noise_scaled, th.tensor([0.5, 0.25]))
    assert learner.act(th.zeros(3, OBS_DIM), deterministic=False).dtype == th.float32


def test_td3_exploration_adds_the_drawn_noise():
    learner = small_td3(half_range=(2.0, 2.0), noise_std=0.2)
    obs = th.randn(64, OBS_DIM)
    th.manual_seed(3)
    acted = learner.act(obs, deterministic=False)
    th.manual_seed(3)
    noise = th.randn(64, ACT_DIM) * 0.1
    th.testing.assert_close(acted, (learner.actor(obs) + noise).clamp(-1.0, 1.0))


@pytest.mark.parametrize("edge", [1.0, -1.0])
def test_td3_target_actions_are_smoothed_and_kept_in_the_box(edge):
    """At a target actor saturated at an edge, half the smoothing noise points out of the box: the target's
    actions are ``clamp(mu' + clip(noise), -1, 1)``, so exactly that edge or inside it."""
    learner = small_td3(half_range=(1.0, 1.0), target_policy_noise=0.4, target_noise_clip=0.5)
    _saturate(learner.actor_target, th.full((ACT_DIM,), edge))
    calls = _record_inputs(learner.critic_target)
    batch = _batch()
    th.manual_seed(5)
    learner.update(batch)
    th.manual_seed(5)
    noise = (th.randn(len(batch.obs), ACT_DIM) * 0.4).clamp(-0.5, 0.5)
    mu = learner.actor_target(batch.next_obs)
    next_actions = calls[0][1]
    th.testing.assert_close(next_actions, (mu + noise).clamp(-1.0, 1.0))
    assert (next_actions == edge).float().mean() > 0.3  # the clamp was reached


def test_td3_actor_step_evaluates_q1_only_and_leaves_the_critics_gradients():
    """The actor's loss is ``-Q1(s, pi(s))`` with no gradient to the critics' weights: after the update, the
    critics' gradients are those of their own step, and the actor's pass evaluates one critic."""
    learner = small_td3(policy_delay=1)
    outputs = _record_outputs(learner.critic)
    seen = _critic_grads_at_its_step(learner)
    out = learner.update(_batch())
    assert "actor_loss" in out
    for grad, p in zip(seen[0], learner.critic.parameters()):
        assert th.equal(p.grad, grad)
    assert [o.shape[0] for o in outputs] == [learner.spec.n_critics, 1]


def test_td3_kl_treats_leading_dims_as_batch():
    learner = small_td3(half_range=(2.0, 2.0), noise_std=1.0)
    old, new = th.randn(3, 4, ACT_DIM), th.randn(3, 4, ACT_DIM)
    flat = learner.kl((old.reshape(12, ACT_DIM),), (new.reshape(12, ACT_DIM),))
    th.testing.assert_close(learner.kl((old,), (new,)), flat)
    th.testing.assert_close(flat, (0.5 * ((new - old) / 0.5).pow(2).sum(-1)).mean())


# ------------------------------------------------------------------------------------------------
# SAC
def test_sac_actor_uses_the_specs_activation():
    learner = small_sac(activation_fn=nn.Tanh)
    kinds = {type(m) for m in learner.actor.modules()}
    assert nn.Tanh in kinds and nn.ReLU not in kinds


@pytest.mark.parametrize("ent_coef, learned", [(0.2, False), ("auto_0.2", True)])
def test_sac_log_temperature_has_a_gradient_only_when_learned(ent_coef, learned):
    learner = small_sac(ent_coef=ent_coef)
    assert learner.log_ent_coef.requires_grad is learned
    assert learner.temperature == pytest.approx(0.2)


def test_sac_xavier_actor_init_only_where_asked():
    """xavier_uniform_ draws each weight from U(-b, b), b = sqrt(6 / (fan_in + fan_out)); PyTorch's default
    (kaiming_uniform_ with a = sqrt(5)) from U(-1/sqrt(fan_in), 1/sqrt(fan_in)), a narrower range for the
    16 x 16 layer (0.25 against 0.43), which 256 draws fill."""
    th.manual_seed(0)
    hidden = [m for m in small_sac(actor_init="xavier").actor.modules() if isinstance(m, nn.Linear)][1]
    assert hidden.weight.shape == (16, 16)
    assert 0.3 < hidden.weight.abs().max() <= math.sqrt(6 / 32)
    th.manual_seed(0)
    hidden = [m for m in small_sac().actor.modules() if isinstance(m, nn.Linear)][1]
    assert hidden.weight.abs().max() <= 0.25


def _expected_actor_step(learner: SACLearner, batch: LevelBatch, seed: int, actor_q: str):
    """One update from ``seed``; returns its output and the actor's loss, log-probabilities and temperature
    loss recomputed from the first draw (the actions at the batch states) and the critics after their step."""
    before = copy.deepcopy(learner)
    th.manual_seed(seed)
    out = learner.update(batch)
    th.manual_seed(seed)
    actions, log_prob = before.actor.sample(batch.obs)
    with th.no_grad():
        q = learner.critic(batch.obs, actions)
    q_pi = q[0] if actor_q == "first" else q.min(0).values
    alpha = before.log_ent_coef.detach().exp()
    return out, (alpha * log_prob - q_pi).mean(), log_prob, before


@pytest.mark.parametrize("actor_q", ["min", "first"])
def test_sac_actor_loss_takes_the_critics_as_actor_q_says(actor_q):
    learner = small_sac(actor_q=actor_q, ent_coef=0.3)
    outputs = _record_outputs(learner.critic)
    seen = _critic_grads_at_its_step(learner)
    out, actor_loss, log_prob, _ = _expected_actor_step(learner, _batch(), 7, actor_q)
    th.testing.assert_close(out["actor_loss"], actor_loss.detach())
    th.testing.assert_close(out["entropy"], -log_prob.detach().mean())
    # no gradient from the actor's loss to the critics' weights; "first" evaluates one critic only
    for grad, p in zip(seen[0], learner.critic.parameters()):
        assert th.equal(p.grad, grad)
    n = learner.spec.n_critics
    assert [o.shape[0] for o in outputs[:2]] == [n, 1 if actor_q == "first" else n]


@pytest.mark.parametrize("form", ["log_alpha", "alpha"])
def test_sac_temperature_loss_of_each_form(form):
    """SB3's loss is -(log alpha (log pi + target)).mean(); pfrl's weighs by alpha itself."""
    learner = small_sac(ent_coef="auto_0.5", ent_coef_loss=form)
    out, _, log_prob, before = _expected_actor_step(learner, _batch(), 11, "min")
    weight = before.log_ent_coef.detach() if form == "log_alpha" else before.log_ent_coef.detach().exp()
    expected = -(weight * (log_prob.detach() + before.target_entropy)).mean()
    th.testing.assert_close(out["ent_coef_loss"], expected)
    assert learner.log_ent_coef.grad is not None and learner.temperature != pytest.approx(0.5)


def test_sac_policy_delay_moves_actor_temperature_and_targets_every_dth_update():
    learner = small_sac(ent_coef="auto_0.5", policy_delay=3)
    assert learner.policy_delay == 3
    batch = _batch()
    for n in (1, 2, 3):
        actor, log_alpha = snapshot(learner.actor), learner.log_ent_coef.detach().clone()
        critic, target = snapshot(learner.critic), snapshot(learner.critic_target)
        out = learner.update(batch)
        moved = n == 3
        assert not same(critic, snapshot(learner.critic))
        assert same(actor, snapshot(learner.actor)) is not moved
        assert same(target, snapshot(learner.critic_target)) is not moved
        assert th.equal(log_alpha, learner.log_ent_coef.detach()) is not moved
        assert ("actor_loss" in out) is moved
        th.testing.assert_close(out["ent_coef"], log_alpha.exp())
    assert learner.actor_updates == 1


# ------------------------------------------------------------------------------------------------
# TQC
def test_tqc_critics_use_the_specs_activation():
    learner = TQCLearner(small_spec("tqc", activation_fn=nn.Tanh, n_quantiles=5))
    for net in (learner.critic, learner.critic_target, learner.actor):
        kinds = {type(m) for m in net.modules()}
        assert nn.Tanh in kinds and nn.ReLU not in kinds


def test_tqc_actor_value_is_each_states_mean_quantile_without_gradient_to_the_critics():
    learner = TQCLearner(small_spec("tqc", n_quantiles=5, top_quantiles_to_drop_per_net=1))
    batch = _batch()
    with th.no_grad():
        q = learner.critic(batch.obs, batch.actions)
    assert q.shape == (learner.spec.n_critics, len(batch.obs), 5)
    th.testing.assert_close(learner._actor_q(batch.obs, batch.actions), q.mean(dim=2).mean(dim=0))
    seen = _critic_grads_at_its_step(learner)
    out = learner.update(batch)
    assert "actor_loss" in out
    for grad, p in zip(seen[0], learner.critic.parameters()):
        assert th.equal(p.grad, grad)


# ------------------------------------------------------------------------------------------------
# CrossQ
def _crossq(**kw) -> CrossQLearner:
    return CrossQLearner(small_spec("crossq", **kw))


def test_crossq_networks_take_the_specs_activation_sizes_and_norm_settings():
    learner = _crossq(
        activation_fn=nn.Tanh, actor_net_arch=[12, 10, 8], n_critics=3, batch_norm_momentum=0.5, batch_norm_eps=0.1
    )
    for net in (learner.actor, learner.critic):
        kinds = {type(m) for m in net.modules()}
        assert nn.Tanh in kinds and nn.ReLU not in kinds
    # the actor: a norm before each linear layer and one after its last hidden layer, then the heads
    assert [m.num_features for m in learner._actor_norms] == [OBS_DIM, 12, 10, 8]
    assert [m.out_features for m in learner.actor.trunk if isinstance(m, nn.Linear)] == [12, 10, 8]
    # the critics: the level's net_arch (no critic_net_arch given), a norm before every linear layer
    assert learner.critic.n_critics == 3 and len(learner.critic.q_networks) == 3
    assert learner.critic_target is None  # no target network
    linears = [m for m in learner.critic.q_networks[0] if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(OBS_DIM + ACT_DIM, 16), (16, 16), (16, 1)]
    for m in (*learner._actor_norms, *learner._critic_norms):
        assert (m.momentum, m.eps) == (0.5, 0.1)
    batch = _batch()
    assert learner.critic(batch.obs, batch.actions).shape == (3, len(batch.obs))


def test_crossq_actor_without_hidden_layers_reads_the_observation():
    learner = _crossq(actor_net_arch=[])
    assert len(learner.actor.trunk) == 0 and learner.actor.head.in_features == OBS_DIM
    assert learner.act(_batch().obs, deterministic=True).shape == (32, ACT_DIM)


def test_crossq_policy_delay_and_the_norms_left_on_running_statistics():
    learner = _crossq(policy_delay=2)
    assert learner.policy_delay == 2
    batch = _batch()
    for n in (1, 2):
        actor = snapshot(learner.actor)
        out = learner.update(batch)
        assert same(actor, snapshot(learner.actor)) is (n == 1)
        assert ("actor_loss" in out) is (n == 2)
        assert not any(m.training for m in (*learner._actor_norms, *learner._critic_norms))


def test_crossq_entropy_is_minus_the_mean_log_probability_of_the_actors_draws():
    learner = _crossq(policy_delay=1)
    before = copy.deepcopy(learner)
    batch = _batch()
    th.manual_seed(13)
    out = learner.update(batch)
    th.manual_seed(13)
    with th.no_grad():
        before._set_norm_training(before._actor_norms, False)
        before.actor.sample(batch.next_obs)  # the target's draw comes first
        before._set_norm_training(before._actor_norms, True)
        _, log_prob = before.actor.sample(batch.obs)
    th.testing.assert_close(out["entropy"], -log_prob.mean())


def test_crossq_kl_constraint_is_measured_on_the_batch_states():
    learner = _crossq(policy_delay=1, kl_coef=1.0)
    out = learner.update(_batch())
    assert out["kl"].item() > 0 and math.isfinite(out["kl"].item())
    assert out["kl_multiplier"].item() == 1.0


@pytest.mark.parametrize("kind", ["sac", "crossq"])
@pytest.mark.parametrize("mode", [True, False])
def test_sac_family_acts_with_the_actors_mode_or_a_seeded_draw(kind, mode):
    """``act``: the mode action ``tanh(mean)``, or a reparameterised draw; CrossQ's on the norms' running
    statistics whatever mode the actor is in, which it leaves as it found them, statistics untouched."""
    learner = _crossq() if kind == "crossq" else small_sac()
    learner.update(_batch())  # running statistics away from their start
    learner.actor.train(mode)
    stats = [s.clone() for s in learner.actor.buffers()]
    obs = _batch(seed=1).obs
    deterministic = learner.act(obs, deterministic=True)
    th.manual_seed(2)
    drawn = learner.act(obs, deterministic=False)
    mean, log_std = learner.policy_stats(obs)
    assert all(m.training is mode for m in learner.actor.modules())
    assert all(th.equal(a, b) for a, b in zip(stats, learner.actor.buffers()))
    learner.actor.eval()
    with th.no_grad():
        th.testing.assert_close(deterministic, learner.actor(obs))
        th.manual_seed(2)
        th.testing.assert_close(drawn, learner.actor.sample(obs)[0])
        th.testing.assert_close((mean, log_std), learner.actor.dist_params(obs))
    assert not th.equal(drawn, deterministic)


# ------------------------------------------------------------------------------------------------
# the KL constraint
def _adam_steps(lr: float, n: int) -> tuple[th.optim.Adam, nn.Parameter, th.Tensor, list[th.Tensor]]:
    """``n`` Adam steps on ``(w * c).sum()``: a constant gradient ``c``; returns each step taken."""
    w = nn.Parameter(th.tensor([0.5, -1.0, 2.0]))
    c = th.tensor([1.0, -3.0, 0.5])
    optimizer = make_adam([w], lr)
    steps = []
    for _ in range(n):
        before = w.detach().clone()
        optimizer.zero_grad()
        (w * c).sum().backward()
        optimizer.step()
        steps.append(w.detach() - before)
    return optimizer, w, c, steps


@pytest.mark.parametrize("n", [1, 2, 3])
def test_adam_model_gain_is_minus_the_gradient_times_the_step(n):
    """Under a constant gradient g, Adam's bias-corrected first moment is g at every step, so the gain of its
    step d is -g . d (= lr * sum |g| up to Adam's epsilon: each coordinate moves by lr against its sign)."""
    optimizer, w, c, steps = _adam_steps(0.01, n)
    gain = adam_model_gain(optimizer, [w], [steps[-1]])
    th.testing.assert_close(gain, -(c * steps[-1]).sum())
    th.testing.assert_close(gain, th.tensor(0.01 * c.abs().sum().item()), rtol=1e-5, atol=1e-7)


def test_adam_model_gain_refuses_another_optimiser_by_name():
    w = nn.Parameter(th.zeros(2))
    message = "the KL constraint needs the actor's optimiser to be Adam, got SGD"
    with pytest.raises(TypeError, match=f"^{re.escape(message)}$"):
        adam_model_gain(th.optim.SGD([w], lr=0.1), [w], [th.zeros(2)])


def test_soft_constraint_has_no_multiplier_state():
    constraint = KLConstraint(coef=2.5, target=None, multiplier_lr=1e-3)
    assert constraint.log_multiplier is None and constraint.started is None and constraint.optimizer is None
    assert constraint.multiplier == 2.5
    assert list(constraint.state_dict()) == []
    hard = KLConstraint(coef=0.0, target=1e-3, multiplier_lr=1e-3)
    assert set(hard.state_dict()) == {"log_multiplier", "started"} and not bool(hard.started)


@pytest.mark.parametrize("full_kl", [0.0, 0.5e-3, 1e-3])
def test_multiplier_start_is_the_floor_where_the_full_step_meets_the_target(full_kl):
    """At a full step's KL at or below the target (none at all included) no penalty is needed: the start is
    the floor, finite."""
    constraint = KLConstraint(coef=0.0, target=1e-3, multiplier_lr=1e-3)
    start = constraint._multiplier_meeting_target(th.tensor(0.2), th.tensor(full_kl))
    assert start.item() == pytest.approx(MIN_KL_MULTIPLIER)


def test_multiplier_start_puts_the_first_step_at_the_target():
    """Above the target, the start is gain (1 - t) / (2 t K), t = sqrt(target / K): the penalised step's scale
    A / (A + 2 lambda K) is then t, whose KL t^2 K is the target."""
    constraint = KLConstraint(coef=0.0, target=1e-3, multiplier_lr=1e-3)
    gain, full_kl = th.tensor(0.2), th.tensor(4e-3)
    start = constraint._multiplier_meeting_target(gain, full_kl)
    t = math.sqrt(1e-3 / 4e-3)
    assert start.item() == pytest.approx(0.2 * (1 - t) / (2 * t * 4e-3), rel=1e-6)
    scale = gain / (gain + 2 * start * full_kl)
    assert (scale.item() ** 2) * 4e-3 == pytest.approx(1e-3, rel=1e-5)


# ------------------------------------------------------------------------------------------------
# what the off-policy correction asks of a level
@pytest.mark.parametrize("make", [small_td3, small_sac])
def test_actor_layers_split_off_a_linear_first_layer(make):
    learner = make(actor_net_arch=[12, 8])
    trunk = learner.actor.trunk
    first, rest = learner.actor_layers()
    assert first is trunk[0] and (first.in_features, first.out_features) == (OBS_DIM, 12)
    assert list(rest) == list(trunk)[1:]
    obs = _batch().obs
    th.testing.assert_close(rest(first(obs)), trunk(obs))


@pytest.mark.parametrize("make, net_arch", [(small_td3, []), (small_sac, []), (_crossq, []), (_crossq, [8])])
def test_actor_layers_without_a_linear_first_layer_are_all_the_hidden_layers(make, net_arch):
    learner = make(actor_net_arch=net_arch)
    first, rest = learner.actor_layers()
    assert first is None and rest is learner.actor.trunk and (len(rest) == 0) == (not net_arch)


def test_log_prob_fitness_of_a_td3_level_is_refused_by_name():
    learner = small_td3()
    with pytest.raises(ValueError, match=r"^fitness 'log_prob' needs a SAC-family learner; this one is TD3Learner$"):
        learner.fitness_from_features(th.zeros(2, 16), th.zeros(2, ACT_DIM), "log_prob")
