"""Level learners (SAC, TD3): temperatures, policy delay, exploration noise and the policy KL."""

from __future__ import annotations

import copy
import math
import re

import pytest
import torch as th
from sb3_match import random_batch
from small_learners import ACT_DIM, OBS_DIM, same, small_sac, small_spec, small_td3, snapshot
from torch.distributions import Normal, kl_divergence

from sb3_shiro.learners import make_learner
from sb3_shiro.learners.base import LevelBatch, pre_tanh_actions
from sb3_shiro.learners.networks import gaussian_kl
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import parse_ent_coef
from sb3_shiro.learners.td3 import TD3Learner

th.set_num_threads(1)  # tiny nets: threads only add overhead on a 2-core machine


def _batch(n: int = 64, seed: int = 0) -> LevelBatch:
    return random_batch(seed, n, OBS_DIM, ACT_DIM)


# ------------------------------------------------------------------------------------------------
# parse_ent_coef
@pytest.mark.parametrize(
    "value, expected",
    [
        ("auto", (1.0, True)),
        ("auto_0.1", (0.1, True)),
        ("auto_2.5", (2.5, True)),
        (0.5, (0.5, False)),
        (2, (2.0, False)),
        ("0.3", (0.3, False)),
    ],
)
def test_parse_ent_coef_valid(value, expected):
    init, learned = parse_ent_coef(value)
    assert init == pytest.approx(expected[0])
    assert learned is expected[1]


_NOT_A_COEF = "expected 'auto', 'auto_<float>' or a float"


@pytest.mark.parametrize(
    "value, message",
    [
        ("autox", f"ent_coef 'autox': {_NOT_A_COEF}"),
        ("auto_", f"ent_coef 'auto_': {_NOT_A_COEF}"),
        ("auto_abc", f"ent_coef 'auto_abc': {_NOT_A_COEF}"),
        ("abc", f"ent_coef 'abc': {_NOT_A_COEF}"),
        ("", f"ent_coef '': {_NOT_A_COEF}"),
        (0, "ent_coef must be a positive finite number, got 0"),
        (0.0, "ent_coef must be a positive finite number, got 0.0"),
        (-0.1, "ent_coef must be a positive finite number, got -0.1"),
        ("-1", "ent_coef must be a positive finite number, got '-1'"),
        ("auto_0", "ent_coef must be a positive finite number, got 'auto_0'"),
        ("auto_-0.5", "ent_coef must be a positive finite number, got 'auto_-0.5'"),
        (float("nan"), "ent_coef must be a finite number, got nan"),
        (float("inf"), "ent_coef must be a finite number, got inf"),
        ("inf", "ent_coef must be a positive finite number, got 'inf'"),
    ],
)
def test_parse_ent_coef_invalid(value, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        parse_ent_coef(value)
    with pytest.raises(ValueError, match=f"^{re.escape(message.replace('ent_coef', 'low_ent_coef', 1))}$"):
        parse_ent_coef(value, name="low_ent_coef")  # the message names the option it is given


def test_sac_learner_temperature_options():
    learned = small_sac(ent_coef="auto_0.1")
    assert learned.learn_ent_coef and learned.temperature == pytest.approx(0.1)
    assert "ent_coef_optimizer" in learned.optimizers()
    const = small_sac(ent_coef=0.3)
    assert not const.learn_ent_coef and const.temperature == pytest.approx(0.3)
    assert const.ent_coef_optimizer is None and "ent_coef_optimizer" not in const.optimizers()
    assert small_sac().target_entropy == -ACT_DIM  # "auto" = -dim(action)
    assert small_sac(action_dim=3).target_entropy == -3.0
    assert small_sac(target_entropy=1.5).target_entropy == 1.5
    with pytest.raises(ValueError, match="target_entropy"):
        small_sac(target_entropy=float("nan"))


# ------------------------------------------------------------------------------------------------
# temperature dynamics
@pytest.mark.parametrize("target_entropy, direction", [(100.0, +1), (-100.0, -1)])
def test_learned_temperature_moves_toward_target(target_entropy, direction):
    """Entropy below the target -> alpha grows; entropy above the target -> alpha shrinks."""
    th.manual_seed(0)
    learner = small_sac(ent_coef="auto_0.5", target_entropy=target_entropy, ent_coef_learning_rate=1e-2)
    start = learner.temperature
    temps = [start]
    for i in range(10):
        out = learner.update(_batch(seed=i))
        temps.append(learner.temperature)
        assert "ent_coef_loss" in out
    diffs = [direction * (b - a) for a, b in zip(temps[:-1], temps[1:])]
    assert all(d > 0 for d in diffs), f"alpha should move monotonically {'up' if direction > 0 else 'down'}: {temps}"
    # Adam moves log(alpha) by about lr per step: 10 steps at 1e-2 -> |log ratio| close to 0.1
    assert direction * math.log(temps[-1] / start) > 0.05


def test_constant_temperature_never_changes():
    th.manual_seed(0)
    learner = small_sac(ent_coef=0.2, target_entropy=100.0, ent_coef_learning_rate=1e-1)
    before = learner.log_ent_coef.detach().clone()
    actor_before = snapshot(learner.actor)
    for i in range(5):
        out = learner.update(_batch(seed=i))
        assert "ent_coef_loss" not in out
        assert float(out["ent_coef"]) == pytest.approx(0.2)
    assert th.equal(learner.log_ent_coef.detach(), before)
    assert learner.temperature == pytest.approx(0.2)
    assert not same(actor_before, snapshot(learner.actor)), "the actor itself should still train"


def test_sac_update_outputs_finite_and_counts():
    th.manual_seed(0)
    learner = small_sac()
    critic_target = snapshot(learner.critic_target)
    out = learner.update(_batch())
    assert learner.n_updates == 1
    assert {"critic_loss", "actor_loss", "entropy", "ent_coef"} <= set(out)
    assert all(math.isfinite(float(v)) for v in out.values())
    assert not same(critic_target, snapshot(learner.critic_target)), "SAC soft-updates its target every update"


# ------------------------------------------------------------------------------------------------
# TD3
@pytest.mark.parametrize("delay", [1, 2, 3])
def test_td3_policy_delay(delay):
    th.manual_seed(0)
    learner = small_td3(policy_delay=delay)
    for step in range(1, 2 * delay + 2):
        actor, actor_t = snapshot(learner.actor), snapshot(learner.actor_target)
        critic, critic_t = snapshot(learner.critic), snapshot(learner.critic_target)
        out = learner.update(_batch(seed=step))
        assert learner.n_updates == step
        delayed = step % delay == 0
        assert not same(critic, snapshot(learner.critic)), "the critic trains on every update"
        assert (not same(actor, snapshot(learner.actor))) == delayed, f"update {step}: actor moved={not delayed}"
        assert (not same(actor_t, snapshot(learner.actor_target))) == delayed, f"update {step}: actor target"
        assert (not same(critic_t, snapshot(learner.critic_target))) == delayed, f"update {step}: critic target"
        assert ("actor_loss" in out) == delayed


def test_td3_exploration_noise_clipped_to_box():
    th.manual_seed(0)
    learner = small_td3(half_range=(0.5, 2.0), noise_std=5.0)
    obs = th.randn(2000, OBS_DIM)
    noisy = learner.act(obs, deterministic=False)
    assert noisy.shape == (2000, ACT_DIM)
    assert noisy.min() >= -1.0 and noisy.max() <= 1.0
    assert (noisy.abs() == 1.0).float().mean() > 0.5, "with std 10 / 2.5 in scaled units most samples saturate"
    det = learner.act(obs, deterministic=True)
    assert th.equal(det, learner.actor(obs))
    assert th.equal(det, learner.act(obs, deterministic=True))
    assert not th.equal(noisy, det)
    # the noise is in the level's units: noise_std / half_range per dimension
    assert th.allclose(learner.noise_scaled, th.tensor([10.0, 2.5]))


def test_td3_exploration_noise_scale():
    th.manual_seed(0)
    learner = small_td3(half_range=(1.0, 1.0), noise_std=0.01)
    obs = th.randn(5000, OBS_DIM)
    with th.no_grad():
        diff = learner.act(obs, deterministic=False) - learner.actor(obs)
    assert diff.std().item() == pytest.approx(0.01, rel=0.1)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(noise_std=-1.0), "noise_std"),
        (dict(target_policy_noise=float("nan")), "target_policy_noise"),
        (dict(target_noise_clip=-0.1), "target_noise_clip"),
        (dict(policy_delay=0), "policy_delay"),
    ],
)
def test_td3_bad_options(kw, match):
    with pytest.raises(ValueError, match=match):
        small_td3(**kw)


def test_make_learner_and_critic_loss_errors():
    with pytest.raises(ValueError, match="unknown"):
        make_learner(small_spec("ppo"))
    with pytest.raises(ValueError, match="critic_loss"):
        small_sac(critic_loss="l1")
    assert isinstance(make_learner(small_spec("td3", half_range=th.ones(ACT_DIM))), TD3Learner)
    with pytest.raises(ValueError, match="spec of kind 'sac', not 'td3'"):
        SACLearner(small_spec("td3"))
    with pytest.raises(ValueError, match="half_range"):
        TD3Learner(small_spec("td3"))
    assert (small_td3().policy_delay, small_td3(policy_delay=3).policy_delay) == (2, 3)
    assert isinstance(
        make_learner(small_spec("sac")),
        SACLearner,
    )


@pytest.mark.parametrize("critic_loss", ["huber", "mse"])
def test_critic_loss_value(critic_loss):
    """The returned critic loss is the (huber | mse) TD error at the pre-update critic, summed over critics
    (TD3's MSE without the 0.5 of SAC's, as in SB3's TD3.train)."""
    th.manual_seed(0)
    learner = small_td3(critic_loss=critic_loss, target_policy_noise=0.0, policy_delay=1)
    batch = _batch()
    with th.no_grad():
        next_q = learner.critic_target(batch.next_obs, learner.actor_target(batch.next_obs)).min(0).values
        target = batch.rewards + (1 - batch.dones) * 0.99 * next_q
        q = learner.critic(batch.obs, batch.actions)
        err = q - target
        if critic_loss == "huber":
            per = th.where(err.abs() < 1, 0.5 * err**2, err.abs() - 0.5)
        else:
            per = err**2
        expected = per.mean(-1).sum()
    out = learner.update(batch)
    assert float(out["critic_loss"]) == pytest.approx(float(expected), rel=1e-5)


# ------------------------------------------------------------------------------------------------
# KL between policy snapshots
def test_gaussian_kl_closed_form():
    g = th.Generator().manual_seed(0)
    m0, m1 = th.randn(7, 3, generator=g), th.randn(7, 3, generator=g)
    s0, s1 = th.randn(7, 3, generator=g) * 0.5, th.randn(7, 3, generator=g) * 0.5
    ours = gaussian_kl(m0, s0, m1, s1)
    ref = kl_divergence(Normal(m0, s0.exp()), Normal(m1, s1.exp())).sum(-1)
    assert ours.shape == (7,)
    assert th.allclose(ours, ref, atol=1e-5)
    assert th.allclose(gaussian_kl(m0, s0, m0, s0), th.zeros(7), atol=1e-6)
    # a hand-computed value: N(0, 1) || N(1, e^2): 1 + (1 + 1) / (2 e^2) - 0.5
    one = gaussian_kl(th.zeros(1, 1), th.zeros(1, 1), th.ones(1, 1), th.ones(1, 1))
    assert float(one) == pytest.approx(1 + 2 / (2 * math.e**2) - 0.5, rel=1e-6)


def test_sac_kl_zero_for_identical_and_matches_closed_form():
    th.manual_seed(0)
    learner = small_sac()
    probe = th.randn(32, OBS_DIM)
    with th.no_grad():
        stats = learner.policy_stats(probe)
        assert float(learner.kl(stats, learner.policy_stats(probe))) == 0.0
        m0, s0 = stats
        m1, s1 = m0 + 0.3, s0 - 0.2
        ref = kl_divergence(Normal(m0, s0.exp()), Normal(m1, s1.exp())).sum(-1).mean()
        assert float(learner.kl((m0, s0), (m1, s1))) == pytest.approx(float(ref), rel=1e-5)


def test_td3_kl_closed_form():
    th.manual_seed(0)
    half_range = (0.5, 4.0)
    noise_std = 0.8
    learner = small_td3(half_range=half_range, noise_std=noise_std)
    probe = th.randn(16, OBS_DIM)
    with th.no_grad():
        (mu,) = learner.policy_stats(probe)
        assert float(learner.kl((mu,), learner.policy_stats(probe))) == 0.0
        mu2 = mu + th.tensor([0.1, -0.3])
        sigma = (noise_std / th.tensor(half_range)) ** 2  # diagonal covariance in scaled units
        d = mu2 - mu
        expected = (0.5 * (d * d / sigma).sum(-1)).mean()
        assert float(learner.kl((mu,), (mu2,))) == pytest.approx(float(expected), rel=1e-5)
        # and the same through torch's Gaussian KL with equal covariances
        ref = kl_divergence(Normal(mu, sigma.sqrt()), Normal(mu2, sigma.sqrt())).sum(-1).mean()
        assert float(learner.kl((mu,), (mu2,))) == pytest.approx(float(ref), rel=1e-4)


@pytest.mark.parametrize("kind", ["sac", "td3"])
def test_kl_nonzero_after_real_update(kind):
    th.manual_seed(0)
    learner = small_sac() if kind == "sac" else small_td3(policy_delay=2)
    probe = th.randn(64, OBS_DIM)
    with th.no_grad():
        before = learner.policy_stats(probe)
    learner.update(_batch(seed=1))
    with th.no_grad():
        kl1 = float(learner.kl(before, learner.policy_stats(probe)))
    if kind == "td3":
        assert kl1 == 0.0, "TD3's actor does not move on the first update when policy_delay=2"
        learner.update(_batch(seed=2))
        with th.no_grad():
            kl1 = float(learner.kl(before, learner.policy_stats(probe)))
    assert kl1 > 0.0 and math.isfinite(kl1)


def test_log_likelihood_matches_normal_and_is_finite_at_edges():
    th.manual_seed(0)
    learner = small_sac()
    obs = th.randn(6, OBS_DIM)
    actions = th.tensor([[1.0, -1.0], [0.0, 0.5], [-1.0, -1.0], [1.0, 1.0], [0.3, -0.99], [-0.2, 0.1]])
    with th.no_grad():
        ll = learner.log_likelihood_from_features(learner.actor.trunk(obs), pre_tanh_actions(actions))
        mean, log_std = learner.actor.dist_params(obs)
        eps = 1e-6
        pre = th.atanh(actions.clamp(-1 + eps, 1 - eps))
        ref = Normal(mean, log_std.exp()).log_prob(pre).sum(-1)
    assert th.isfinite(ll).all()
    assert th.allclose(ll, ref, rtol=1e-4, atol=1e-4)


# ------------------------------------------------------------------------------------------------
# KL constraint on the actor step
def _twins(kind: str, seed: int = 0, **kw):
    """Two learners with the same initial weights: a plain one and one with ``kw`` (the KL options)."""
    make = small_sac if kind == "sac" else (lambda **o: small_td3(policy_delay=1, **o))
    th.manual_seed(seed)
    plain = make()
    th.manual_seed(seed)
    return plain, make(**kw)


def _one_update_kl(learner, batch: LevelBatch, seed: int = 1) -> tuple[float, dict]:
    """KL(new || old) of one update on the batch's states, and the update's outputs."""
    with th.no_grad():
        old = learner.policy_stats(batch.obs)
    th.manual_seed(seed)
    out = learner.update(batch)
    with th.no_grad():
        return float(learner.kl(learner.policy_stats(batch.obs), old)), out


def test_kl_penalty_in_the_loss_would_have_no_gradient():
    """Why the constraint shortens the step: KL(pi_theta || pi_old) and its gradient vanish at theta_old, where
    the update's single gradient step is taken, so a penalty term in the loss would not change the step."""
    th.manual_seed(0)
    learner = small_sac()
    obs = th.randn(64, OBS_DIM)
    with th.no_grad():
        for p in learner.actor.parameters():  # weights away from their initialisation
            p.add_(0.3 * th.randn_like(p))
        old = learner.policy_stats(obs)
    penalty = learner.kl(learner.policy_stats(obs), old)
    grads = th.autograd.grad(penalty, list(learner.actor.parameters()))
    assert penalty.item() == 0.0
    assert max(float(g.abs().max()) for g in grads) < 1e-6


@pytest.mark.parametrize("kind", ["sac", "td3"])
def test_kl_options_off_leave_the_learner_as_it_was(kind):
    plain, explicit = _twins(kind, kl_coef=0.0, kl_target=None)
    assert explicit.kl_constraint is None
    assert set(explicit.state_dict()) == set(plain.state_dict()) and set(explicit.optimizers()) == set(plain.optimizers())
    for i in range(4):
        th.manual_seed(i)
        out_plain = plain.update(_batch(seed=i))
        th.manual_seed(i)
        out_explicit = explicit.update(_batch(seed=i))
        assert set(out_plain) == set(out_explicit) and not {"kl", "kl_multiplier"} & set(out_plain)
    assert same(snapshot(plain), snapshot(explicit))


@pytest.mark.parametrize("kind", ["sac", "td3"])
@pytest.mark.parametrize("coef", [0.3, 3.0, 100.0])
def test_soft_constraint_shortens_the_step_by_the_penalised_minimiser(kind, coef):
    """The step taken is t times Adam's step, t = A / (A + 2 coef K): A the gain of Adam's model, K the KL of
    the full step; the reported KL is the applied step's, and a larger coefficient gives a smaller KL."""
    batch = _batch(seed=3)
    plain, constrained = _twins(kind, kl_coef=coef)
    for i in range(3):  # a few updates first, so that Adam's moments are past their first step
        th.manual_seed(10 + i)
        constrained.update(_batch(seed=10 + i))
    plain.load_state_dict(constrained.state_dict())  # the plain twin continues from the same state
    for name, opt in plain.optimizers().items():  # a copy: load_state_dict would share the moment tensors
        opt.load_state_dict(copy.deepcopy(constrained.optimizers()[name].state_dict()))
    before = snapshot(constrained.actor)
    kl_full, _ = _one_update_kl(plain, batch)
    kl_short, out = _one_update_kl(constrained, batch)
    assert float(out["kl"]) == pytest.approx(kl_short, rel=1e-5)
    assert float(out["kl_multiplier"]) == pytest.approx(coef)
    # the gain of Adam's model for the full step, from the plain twin's optimiser state
    full_steps = [a - b for a, b in zip(snapshot(plain.actor), before)]
    from sb3_shiro.learners.kl import adam_model_gain

    gain = float(adam_model_gain(plain.actor_optimizer, list(plain.actor.parameters()), full_steps))
    t = gain / (gain + 2 * coef * kl_full)
    assert float(out["kl_step_scale"]) == pytest.approx(t, rel=1e-4)
    for full, b, p in zip(full_steps, before, snapshot(constrained.actor)):
        assert th.allclose(p - b, t * full, rtol=1e-3, atol=1e-7)  # float32 rounding of p - b
    assert kl_short < kl_full
    assert kl_short == pytest.approx(t * t * kl_full, rel=0.05)  # the KL grows as t^2 at these step sizes


@pytest.mark.parametrize("kind", ["sac", "td3"])
def test_larger_coefficients_lower_the_kl_per_update(kind):
    batch = _batch(seed=5)
    kls = []
    for coef in (0.0, 0.1, 1.0, 10.0, 1000.0):
        _, learner = _twins(kind, seed=2, kl_coef=coef)
        kls.append(_one_update_kl(learner, batch)[0])
    assert all(a > b for a, b in zip(kls[:-1], kls[1:])), kls
    assert kls[-1] < 1e-2 * kls[0]


@pytest.mark.parametrize("kind", ["sac", "td3"])
def test_kl_multiplier_starts_where_the_first_step_meets_the_target(kind):
    from sb3_shiro.learners.kl import MIN_KL_MULTIPLIER

    batch = _batch(seed=6)
    _, free = _twins(kind, seed=3)
    kl_free = _one_update_kl(free, batch)[0]
    _, hard = _twins(kind, seed=3, kl_target=kl_free / 4)
    kl, out = _one_update_kl(hard, batch)
    assert kl == pytest.approx(kl_free / 4, rel=0.02) and float(out["kl_step_scale"]) == pytest.approx(0.5, rel=0.01)
    assert float(out["kl_multiplier"]) > MIN_KL_MULTIPLIER
    _, loose = _twins(kind, seed=3, kl_target=kl_free * 4)  # the free step meets the target: no shortening
    kl, out = _one_update_kl(loose, batch)
    assert float(out["kl_multiplier"]) == pytest.approx(MIN_KL_MULTIPLIER, rel=1e-5)
    assert kl == pytest.approx(kl_free, rel=1e-3)


@pytest.mark.parametrize("factor, direction", [(1e-3, +1), (1e3, -1)])
def test_kl_multiplier_moves_toward_the_target(factor, direction):
    """KL above the target raises the multiplier, KL below lowers it, by about its learning rate per update
    in log space (Adam)."""
    th.manual_seed(0)
    learner = small_sac(kl_target=1e-4, kl_multiplier_lr=1e-2)
    learner.update(_batch(seed=0))  # sets the multiplier's start
    learner.kl_constraint.target *= factor
    seen = [learner.kl_constraint.multiplier]
    for i in range(1, 9):
        out = learner.update(_batch(seed=i))
        assert float(out["kl_multiplier"]) == pytest.approx(seen[-1])  # the value used is the one before its step
        seen.append(learner.kl_constraint.multiplier)
    assert all(direction * (b - a) > 0 for a, b in zip(seen[:-1], seen[1:])), seen
    assert direction * math.log(seen[-1] / seen[0]) == pytest.approx(0.08, rel=0.1)


def test_kl_multiplier_has_a_floor():
    from sb3_shiro.learners.kl import MIN_KL_MULTIPLIER

    th.manual_seed(0)
    learner = small_sac(kl_target=1e-4, kl_multiplier_lr=1.0)
    learner.update(_batch(seed=0))
    learner.kl_constraint.target = 1e3
    for i in range(1, 30):
        learner.update(_batch(seed=i))
    assert learner.kl_constraint.multiplier == pytest.approx(MIN_KL_MULTIPLIER, rel=1e-5)


@pytest.mark.parametrize("kind", ["sac", "td3"])
def test_hard_target_caps_every_single_step(kind):
    """While the multiplier is too low a step can overshoot; no single step's KL exceeds KL_CAP_RATIO targets."""
    from sb3_shiro.learners.kl import KL_CAP_RATIO, MIN_KL_MULTIPLIER

    batch = _batch(seed=4)
    _, hard = _twins(kind, seed=1, kl_target=1.0)
    _one_update_kl(hard, _batch(seed=9))  # the multiplier starts at its floor: that KL is far below 1
    assert hard.kl_constraint.multiplier < 2 * MIN_KL_MULTIPLIER
    free = copy.deepcopy(hard)
    free.kl_constraint = None
    kl_free = _one_update_kl(free, batch)[0]
    target = kl_free / 50
    hard.kl_constraint.target = target
    kl_capped, out = _one_update_kl(hard, batch)
    assert kl_capped == pytest.approx(KL_CAP_RATIO * target, rel=0.02)
    assert float(out["kl"]) == pytest.approx(kl_capped, rel=1e-5)
    assert float(out["kl_step_scale"]) == pytest.approx(math.sqrt(KL_CAP_RATIO / 50), rel=1e-3)


def test_td3_constraint_acts_on_the_delayed_actor_updates_only():
    th.manual_seed(0)
    learner = small_td3(policy_delay=2, kl_target=1e-9)
    for step in range(1, 7):
        if step == 3:  # after the multiplier's start
            learner.kl_constraint.target = 1e-12
        before = learner.kl_constraint.multiplier
        out = learner.update(_batch(seed=step))
        actor_update = step % 2 == 0
        assert ("kl" in out) == ("kl_multiplier" in out) == actor_update
        assert (learner.kl_constraint.multiplier != before) == actor_update


def test_kl_constraint_state_and_optimisers():
    soft, hard = small_sac(kl_coef=2.0), small_sac(kl_target=1e-3, kl_multiplier_lr=1e-2)
    assert soft.kl_constraint.multiplier == 2.0 and soft.kl_constraint.log_multiplier is None
    assert "kl_constraint.optimizer" not in soft.optimizers()
    assert not [k for k in soft.state_dict() if k.startswith("kl_constraint")]
    assert {"kl_constraint.log_multiplier", "kl_constraint.started"} <= set(hard.state_dict())
    opt = hard.optimizers()["kl_constraint.optimizer"]
    assert opt is hard.kl_constraint.optimizer and opt.param_groups[0]["lr"] == 1e-2
    assert [p for g in opt.param_groups for p in g["params"]] == [hard.kl_constraint.log_multiplier]


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(kl_coef=-0.1), "kl_coef must be a non-negative"),
        (dict(kl_coef=float("nan")), "kl_coef"),
        (dict(kl_target=0.0), "kl_target must be a positive"),
        (dict(kl_target=float("inf")), "kl_target"),
        (dict(kl_coef=1.0, kl_target=0.01), "alternatives"),
        (dict(kl_target=0.01, kl_multiplier_lr=0.0), "kl_multiplier_lr"),
    ],
)
def test_kl_options_errors(kw, match):
    for make in (small_sac, small_td3):
        with pytest.raises(ValueError, match=match):
            make(**kw)


def test_gaussian_kl_is_accurate_between_nearby_policies():
    """Per-update KLs are 1e-9..1e-3: float32 must resolve them (the textbook form cancels to ~1e-7 noise)."""
    g = th.Generator().manual_seed(0)
    m0, s0 = th.randn(50, 4, generator=g), th.randn(50, 4, generator=g) * 0.5 - 1.0
    for delta in (1e-2, 1e-3, 1e-4):
        m1 = m0 + delta * th.randn(50, 4, generator=g)
        s1 = s0 + delta * th.randn(50, 4, generator=g)
        # gaussian_kl computes KL(N0 || N1); the reference is torch's own closed form, in float64
        ref = kl_divergence(Normal(m0.double(), s0.double().exp()), Normal(m1.double(), s1.double().exp())).sum(-1)
        assert th.allclose(gaussian_kl(m0, s0, m1, s1).double(), ref, rtol=1e-3, atol=1e-12), delta
        assert (gaussian_kl(m0, s0, m1, s1) >= 0).all()
