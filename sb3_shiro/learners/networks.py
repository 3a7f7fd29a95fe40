"""The learners' networks and their helpers: actors, stacked critics, Adam, Polyak averaging, Gaussian densities.

The twin critics are one module with stacked weights (an "ensemble" of MLPs evaluated with batched
matrix products), so both Q-functions cost one forward and one backward instead of two.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch as th
from torch import nn
from torch.nn import functional as F

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0


def check_activation_fn(activation_fn: Any, name: str = "activation_fn") -> Callable[[], nn.Module]:
    """``activation_fn`` if calling it with no arguments makes a module (an ``nn.Module`` class such as ``nn.ReLU``,
    or e.g. a ``functools.partial`` of one), as every layer's activation is made; else refused naming ``name``
    (a string, a function such as ``F.relu``, a module instance), not left to a raw error while the nets are built."""
    if not _makes_a_module(activation_fn):
        instance = " (a class, not an instance)" if isinstance(activation_fn, nn.Module) else ""
        raise ValueError(
            f"{name} must be a torch.nn.Module class such as torch.nn.ReLU{instance}, called with no arguments to "
            f"make each layer's activation, got {activation_fn!r}"
        )
    return activation_fn


def _makes_a_module(activation_fn: Any) -> bool:
    """Whether calling ``activation_fn`` with no arguments makes a module; never for a module instance, which is
    one activation to share, not a maker of one per layer."""
    if isinstance(activation_fn, nn.Module) or not callable(activation_fn):
        return False
    try:
        return isinstance(activation_fn(), nn.Module)
    except TypeError:  # a function of a tensor, a class that needs arguments
        return False


def mlp(in_dim: int, net_arch: Sequence[int], activation_fn: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A plain MLP trunk: Linear-activation pairs, no output layer."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in net_arch:
        layers += [nn.Linear(last, width), activation_fn()]
        last = width
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied in one batched matmul.

    Input ``(n, batch, in)`` (or ``(batch, in)``, shared by all members), output ``(n, batch, out)``.
    Initialised like ``nn.Linear`` member by member.
    """

    def __init__(self, n: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.n, self.in_features, self.out_features = n, in_features, out_features
        self.weight = nn.Parameter(th.empty(n, in_features, out_features))
        self.bias = nn.Parameter(th.empty(n, 1, out_features))
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: th.Tensor, members: int | None = None, detach_params: bool = False) -> th.Tensor:
        """``members``: use only the first that many members; ``detach_params``: no gradient to the
        weights (gradients still flow to ``x``, e.g. an actor loss through a critic)."""
        weight, bias = self.weight, self.bias
        if members is not None:
            weight, bias = weight[:members], bias[:members]
        if detach_params:
            weight, bias = weight.detach(), bias.detach()
        if self.out_features == 1:
            # a critic's output layer: a batched matmul with one output column takes MKL ~80 us per
            # product (forward and both backward ones), a multiply-and-sum 8-18 us (~1% of an update)
            return (x * weight.transpose(1, 2)).sum(-1, keepdim=True) + bias
        if x.dim() == 2:
            # (B, in) @ (n, in, out) broadcasts to (n, B, out)
            return th.baddbmm(bias, x.unsqueeze(0).expand(weight.shape[0], -1, -1), weight)
        return th.baddbmm(bias, x, weight)


class EnsembleCritic(nn.Module):
    """``n_critics`` Q-networks Q(s, a) evaluated together; ``forward`` returns ``(n_critics, batch)``, or
    ``(n_critics, batch, n_outputs)`` for critics with several outputs (TQC's quantiles)."""

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: Sequence[int],
        n_critics: int = 2,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_outputs: int = 1,
    ) -> None:
        super().__init__()
        self.n_critics, self.n_outputs = n_critics, n_outputs
        dims = [obs_dim + action_dim, *net_arch, n_outputs]
        self.layers = nn.ModuleList(EnsembleLinear(n_critics, i, o) for i, o in zip(dims[:-1], dims[1:]))
        self.activation = activation_fn()

    def forward(self, obs: th.Tensor, action: th.Tensor, members: int | None = None, detach_params: bool = False) -> th.Tensor:
        """Q-values ``(members or n_critics, batch[, n_outputs])``; see ``EnsembleLinear.forward`` for the options."""
        x = th.cat([obs, action], dim=-1)
        for layer in self.layers[:-1]:
            x = self.activation(layer(x, members, detach_params))
        # drops a one-output critic's last dim; several outputs (TQC's quantiles) keep theirs
        return self.layers[-1](x, members, detach_params).squeeze(-1)


class DeterministicActor(nn.Module):
    """TD3 actor: ``tanh`` of an MLP, i.e. an action in the level's scaled box [-1, 1]."""

    def __init__(self, obs_dim: int, action_dim: int, net_arch: Sequence[int], activation_fn: type[nn.Module] = nn.ReLU):
        super().__init__()
        self.trunk = mlp(obs_dim, net_arch, activation_fn)
        self.mu = nn.Linear(net_arch[-1] if net_arch else obs_dim, action_dim)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.action_from_features(self.trunk(obs))

    def action_from_features(self, features: th.Tensor) -> th.Tensor:
        """The action from the trunk's output (the correction runs the trunk itself, in pieces)."""
        return th.tanh(self.mu(features))


class SquashedGaussianActor(nn.Module):
    """SAC actor: a diagonal Gaussian over pre-tanh actions; actions are ``tanh(u)`` in [-1, 1].

    ``trunk``: the hidden layers (default: ``mlp(obs_dim, net_arch, activation_fn)``), e.g. CrossQ's with
    BatchRenorm; its output must have ``net_arch[-1]`` features (``obs_dim`` without hidden layers).
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        trunk: nn.Module | None = None,
    ):
        super().__init__()
        self.trunk = mlp(obs_dim, net_arch, activation_fn) if trunk is None else trunk
        last = net_arch[-1] if net_arch else obs_dim
        # mean and log-std from one layer: one matmul instead of two
        self.head = nn.Linear(last, 2 * action_dim)

    def dist_params(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Mean and (clamped) log-std of the pre-tanh Gaussian."""
        return self.dist_params_from_features(self.trunk(obs))

    def dist_params_from_features(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``dist_params`` from the trunk's output (the correction runs the trunk itself, in pieces)."""
        mean, log_std = self.head(features).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """The deterministic (mode) action ``tanh(mean)``."""
        return self.action_from_features(self.trunk(obs))

    def action_from_features(self, features: th.Tensor) -> th.Tensor:
        """The mode action from the trunk's output."""
        mean, _ = self.dist_params_from_features(features)
        return th.tanh(mean)

    def sample(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """A reparameterised sample and its log-probability (with the tanh change of variables)."""
        mean, log_std = self.dist_params(obs)
        std = log_std.exp()
        noise = th.randn_like(mean)
        u = mean + std * noise
        log_prob = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|
        log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return th.tanh(u), log_prob


def gaussian_log_likelihood(mean: th.Tensor, log_std: th.Tensor, pre_tanh: th.Tensor) -> th.Tensor:
    """Log density of ``pre_tanh`` under N(mean, exp(log_std)^2), summed over the last dimension."""
    z = (pre_tanh - mean) * th.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


@contextmanager
def eval_mode(module: nn.Module) -> Iterator[nn.Module]:
    """``module`` and its submodules in evaluation mode inside the block, their own modes restored after it
    (layers with running statistics, e.g. CrossQ's BatchRenorm, then neither use nor update batch statistics)."""
    modes = [(m, m.training) for m in module.modules()]
    for m, _ in modes:
        m.training = False
    try:
        yield module
    finally:
        for m, mode in modes:
            m.training = mode


def polyak_update_(params: Iterable[th.Tensor], target_params: Iterable[th.Tensor], tau: float) -> None:
    """In-place soft update ``target <- (1 - tau) target + tau source``, in SB3's ``polyak_update`` argument
    order; kept over SB3's own for its one foreach kernel: 68 us against 1,150 us per 300x300 twin critic."""
    with th.no_grad():
        th._foreach_lerp_(list(target_params), list(params), tau)


def make_adam(params, lr: float, **kwargs) -> th.optim.Adam:
    """Adam with the fused kernel (one kernel for all tensors), or the foreach one where torch refuses the fused
    kernel for these parameters' device (CPU before torch 2.4); ``kwargs`` (e.g. ``betas``) go to ``th.optim.Adam``."""
    params = list(params)
    try:
        return th.optim.Adam(params, lr=lr, fused=True, **kwargs)
    except RuntimeError:
        return th.optim.Adam(params, lr=lr, foreach=True, **kwargs)


def gaussian_kl(mean0: th.Tensor, log_std0: th.Tensor, mean1: th.Tensor, log_std1: th.Tensor) -> th.Tensor:
    """KL(N0 || N1) of diagonal Gaussians, summed over the last dimension.

    Written as ``(expm1(u) - u) / 2 + (mean0 - mean1)^2 / (2 var1)`` with ``u = 2 (log_std0 - log_std1)``:
    the textbook ``log(s1 / s0) + (var0 + dm^2) / (2 var1) - 1/2`` cancels to float32 noise (~1e-7 per
    dimension) between nearby policies, the size of the per-update KLs a constraint works with.
    """
    u = 2 * (log_std0 - log_std1)
    return (0.5 * (th.expm1(u) - u) + (mean0 - mean1).pow(2) * (0.5 * (-2 * log_std1).exp())).sum(-1)
