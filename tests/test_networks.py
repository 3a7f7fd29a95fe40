"""The learners' networks and helpers, on their own: the ensemble layer against one linear layer per member,
shapes with and without hidden layers and with leading batch dims, the log-std clamp, the densities against
torch.distributions, Adam's kernels and the activation check's refusals."""

from __future__ import annotations

import functools
import math
import re

import pytest
import torch as th
from torch import nn
from torch.distributions import Normal, kl_divergence

from sb3_shiro.learners import networks
from sb3_shiro.learners.networks import (
    LOG_STD_MAX,
    LOG_STD_MIN,
    DeterministicActor,
    EnsembleCritic,
    EnsembleLinear,
    SquashedGaussianActor,
    check_activation_fn,
    eval_mode,
    gaussian_kl,
    gaussian_log_likelihood,
    make_adam,
    polyak_update_,
)


def _member_linear(layer: EnsembleLinear, i: int, x: th.Tensor) -> th.Tensor:
    """Member ``i`` of ``layer`` as a plain affine map."""
    return x @ layer.weight[i] + layer.bias[i, 0]


# --- the activation check -------------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [nn.ReLU, nn.Tanh, functools.partial(nn.LeakyReLU, 0.2)])
def test_activation_classes_and_partials_are_returned_as_given(fn):
    assert check_activation_fn(fn) is fn


@pytest.mark.parametrize(
    "fn, instance",
    [("relu", ""), (th.relu, ""), (nn.Linear, ""), (nn.ReLU(), " (a class, not an instance)"), (None, "")],
)
def test_activation_that_makes_no_module_is_refused_with_the_name_given(fn, instance):
    expected = (
        f"low_activation must be a torch.nn.Module class such as torch.nn.ReLU{instance}, called with no arguments "
        f"to make each layer's activation, got {fn!r}"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(expected)}$"):
        check_activation_fn(fn, "low_activation")


class _MakesAModule(nn.Module):
    """A module instance whose call with no arguments makes a module: still one instance, refused."""

    def forward(self) -> nn.Module:
        return nn.ReLU()


def test_a_module_instance_is_refused_even_where_calling_it_makes_a_module():
    fn = _MakesAModule()
    assert isinstance(fn(), nn.ReLU)
    with pytest.raises(ValueError, match=re.escape("torch.nn.ReLU (a class, not an instance), called with")):
        check_activation_fn(fn)


def test_activation_check_names_activation_fn_by_default():
    with pytest.raises(ValueError, match=r"^activation_fn must be a torch\.nn\.Module class"):
        check_activation_fn("tanh")


# --- the ensemble layer and critic ----------------------------------------------------------------------------


@pytest.mark.parametrize("out_features", [1, 2, 5])
@pytest.mark.parametrize("shared_input", [True, False])
def test_ensemble_linear_is_one_affine_map_per_member(out_features, shared_input):
    th.manual_seed(0)
    layer = EnsembleLinear(3, 4, out_features)
    x = th.randn(7, 4) if shared_input else th.randn(3, 7, 4)
    out = layer(x)
    assert out.shape == (3, 7, out_features)
    for i in range(3):
        expected = _member_linear(layer, i, x if shared_input else x[i])
        th.testing.assert_close(out[i], expected)
    th.testing.assert_close(layer(x if shared_input else x[:2], members=2), out[:2])


def test_ensemble_linear_init_is_nn_linears_uniform_bound_for_weights_and_biases():
    th.manual_seed(0)
    layer = EnsembleLinear(4, 25, 300)
    bound = 1.0 / math.sqrt(25)
    for p in (layer.weight.detach(), layer.bias.detach()):
        assert p.abs().max() <= bound
        assert p.min() < -0.95 * bound and p.max() > 0.95 * bound
        assert abs(float(p.mean())) < 0.05 * bound
    # each member drawn on its own: no two members share their weights
    assert not th.equal(layer.weight[0], layer.weight[1])


def test_ensemble_linear_trains_its_weights_unless_detached():
    layer = EnsembleLinear(2, 3, 4)
    x = th.randn(5, 3, requires_grad=True)
    layer(x).sum().backward()
    assert layer.weight.grad is not None and layer.weight.grad.abs().sum() > 0
    assert layer.bias.grad is not None and layer.bias.grad.abs().sum() > 0
    layer.zero_grad(set_to_none=True)
    x.grad = None
    layer(x, detach_params=True).sum().backward()
    assert layer.weight.grad is None and layer.bias.grad is None
    assert x.grad is not None and x.grad.abs().sum() > 0


def test_ensemble_critic_is_two_critics_by_default_and_drops_a_one_output_dim():
    critic = EnsembleCritic(3, 2, [8, 6])
    obs, act = th.randn(5, 3), th.randn(5, 2)
    assert critic.n_critics == 2 and critic(obs, act).shape == (2, 5)
    assert critic(obs, act, members=1).shape == (1, 5)
    quantiles = EnsembleCritic(3, 2, [8], n_critics=3, n_outputs=4)
    assert quantiles(obs, act).shape == (3, 5, 4)


def test_ensemble_critic_is_each_members_mlp_and_takes_per_member_inputs():
    th.manual_seed(1)
    critic = EnsembleCritic(3, 2, [8, 6], n_critics=2, activation_fn=nn.Tanh)
    obs, act = th.randn(2, 5, 3), th.randn(2, 5, 2)
    out = critic(obs, act)
    assert out.shape == (2, 5)
    for i in range(2):
        x = th.cat([obs[i], act[i]], dim=-1)
        for layer in critic.layers[:-1]:
            x = th.tanh(_member_linear(layer, i, x))
        th.testing.assert_close(out[i], _member_linear(critic.layers[-1], i, x).squeeze(-1))


# --- the actors -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("net_arch", [[], [7], [7, 5, 4]])
def test_actors_head_reads_the_last_hidden_layer_or_the_observation(net_arch):
    obs = th.randn(6, 3)
    det = DeterministicActor(3, 2, net_arch)
    gauss = SquashedGaussianActor(3, 2, net_arch)
    width = net_arch[-1] if net_arch else 3
    assert det.mu.in_features == width and gauss.head.in_features == width
    assert det(obs).shape == (6, 2) and gauss(obs).shape == (6, 2)
    assert len(det.trunk) == len(gauss.trunk) == 2 * len(net_arch)


def test_gaussian_actor_splits_its_head_into_mean_and_log_std_over_leading_dims():
    th.manual_seed(2)
    actor = SquashedGaussianActor(3, 2, [8])
    obs = th.randn(4, 5, 3)
    mean, log_std = actor.dist_params(obs)
    assert mean.shape == log_std.shape == (4, 5, 2)
    out = actor.head(actor.trunk(obs))
    th.testing.assert_close(mean, out[..., :2])
    th.testing.assert_close(log_std, out[..., 2:])
    th.testing.assert_close(actor(obs), th.tanh(mean))


@pytest.mark.parametrize("bias, expected", [(-30.0, LOG_STD_MIN), (5.0, LOG_STD_MAX), (0.5, 0.5)])
def test_gaussian_actor_clamps_its_log_std_to_sb3s_range(bias, expected):
    actor = SquashedGaussianActor(3, 2, [4])
    with th.no_grad():
        actor.head.weight.zero_()
        actor.head.bias.fill_(bias)
    mean, log_std = actor.dist_params(th.randn(5, 3))
    assert (LOG_STD_MIN, LOG_STD_MAX) == (-20.0, 2.0)
    th.testing.assert_close(log_std, th.full((5, 2), expected))
    th.testing.assert_close(mean, th.full((5, 2), bias))


def test_gaussian_actor_sample_is_the_reparameterised_draw_and_its_squashed_density():
    th.manual_seed(3)
    actor = SquashedGaussianActor(3, 2, [8])
    obs = th.randn(4, 5, 3)
    mean, log_std = actor.dist_params(obs)
    th.manual_seed(4)
    action, log_prob = actor.sample(obs)
    th.manual_seed(4)
    u = mean + log_std.exp() * th.randn_like(mean)
    assert action.shape == (4, 5, 2) and log_prob.shape == (4, 5)
    th.testing.assert_close(action, th.tanh(u))
    expected = Normal(mean, log_std.exp()).log_prob(u).sum(-1) - th.log(1 - th.tanh(u).pow(2)).sum(-1)
    th.testing.assert_close(log_prob, expected, rtol=1e-4, atol=1e-4)


# --- densities ------------------------------------------------------------------------------------------------


def test_gaussian_log_likelihood_is_torchs_normal_summed_over_the_last_dim():
    th.manual_seed(5)
    mean, log_std, x = th.randn(3, 4, 2), th.randn(3, 4, 2) * 0.5, th.randn(3, 4, 2)
    out = gaussian_log_likelihood(mean, log_std, x)
    assert out.shape == (3, 4)
    th.testing.assert_close(out, Normal(mean, log_std.exp()).log_prob(x).sum(-1))


def test_gaussian_kl_is_torchs_kl_summed_over_the_last_dim():
    th.manual_seed(6)
    m0, s0, m1, s1 = (th.randn(3, 4, 2) * 0.5 for _ in range(4))
    out = gaussian_kl(m0, s0, m1, s1)
    assert out.shape == (3, 4)
    expected = kl_divergence(Normal(m0, s0.exp()), Normal(m1, s1.exp())).sum(-1)
    th.testing.assert_close(out, expected)
    th.testing.assert_close(gaussian_kl(m0, s0, m0, s0), th.zeros(3, 4))


# --- modes, averaging, Adam -----------------------------------------------------------------------------------


def test_eval_mode_sets_every_submodule_and_restores_each_ones_own_mode():
    net = nn.Sequential(nn.Linear(2, 2), nn.BatchNorm1d(2), nn.Dropout())
    net[2].eval()
    with eval_mode(net) as inside:
        assert inside is net and not any(m.training for m in net.modules())
    assert [m.training for m in net.modules()] == [True, True, True, False]
    with pytest.raises(KeyError), eval_mode(net):
        raise KeyError
    assert [m.training for m in net.modules()] == [True, True, True, False]


def test_polyak_update_moves_each_target_by_tau_toward_its_source():
    src = [th.tensor([1.0, 2.0]), th.tensor([[4.0]])]
    tgt = [th.tensor([3.0, 0.0]), th.tensor([[0.0]])]
    polyak_update_(src, tgt, 0.25)
    th.testing.assert_close(tgt[0], th.tensor([2.5, 0.5]))
    th.testing.assert_close(tgt[1], th.tensor([[1.0]]))
    th.testing.assert_close(src[0], th.tensor([1.0, 2.0]))


def test_make_adam_is_fused_with_the_rate_and_options_given():
    params = [nn.Parameter(th.ones(3))]
    opt = make_adam(iter(params), 0.01, betas=(0.5, 0.9))
    assert opt.defaults["fused"] is True
    assert opt.defaults["lr"] == 0.01 and opt.defaults["betas"] == (0.5, 0.9)
    assert opt.param_groups[0]["params"] == params


def test_make_adam_falls_back_to_foreach_where_torch_refuses_the_fused_kernel(monkeypatch):
    made, real_adam = [], th.optim.Adam

    def adam(params, fused=None, **kwargs):
        if fused:
            raise RuntimeError("`fused=True` requires all the params to be floating point Tensors of supported devices")
        opt = real_adam(params, fused=fused, **kwargs)
        made.append(opt)
        return opt

    monkeypatch.setattr(networks.th.optim, "Adam", adam)
    params = [nn.Parameter(th.ones(3))]
    opt = make_adam(iter(params), 0.02, betas=(0.6, 0.8))
    assert made == [opt]
    assert opt.defaults["foreach"] is True and not opt.defaults["fused"]
    assert opt.defaults["lr"] == 0.02 and opt.defaults["betas"] == (0.6, 0.8)
    assert opt.param_groups[0]["params"] == params


def test_make_adam_lets_other_errors_through():
    with pytest.raises(ValueError, match="Invalid learning rate"):
        make_adam([nn.Parameter(th.ones(1))], -1.0)
