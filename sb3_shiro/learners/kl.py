"""The KL constraint on a level's actor steps (SHIRO's appendix): a penalty coefficient (soft) or a target met by a
learned multiplier (hard), either applied by shortening Adam's step."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch as th
from torch import nn

from sb3_shiro.learners.networks import make_adam

#: under a KL target epsilon, no single actor step's KL exceeds this many epsilons (by the quadratic model)
KL_CAP_RATIO = 2.0
#: floor of the learned KL multiplier: below it the step's shrink factor differs from 1 by < 2e-4 at the
#: ratios of Adam's gain to the KL measured here (>= 1), so lower values would only slow its recovery
MIN_KL_MULTIPLIER = 1e-4


def adam_model_gain(optimizer: th.optim.Optimizer, params: Sequence[nn.Parameter], steps: Sequence[th.Tensor]) -> th.Tensor:
    """``-m_hat . d``: how much Adam's step ``d`` lowers Adam's own local model of the loss, the linear term
    ``m_hat . d`` (bias-corrected first moment) plus its proximity term ``|d|^2_D / (2 lr)``, times two: the
    step minimises that model, so the model's value at ``t d`` is ``-A t + A t^2 / 2`` with ``A`` returned here."""
    if not isinstance(optimizer, th.optim.Adam):
        raise TypeError(f"the KL constraint needs the actor's optimiser to be Adam, got {type(optimizer).__name__}")
    beta1 = optimizer.param_groups[0]["betas"][0]
    gain = steps[0].new_zeros(())
    for p, d in zip(params, steps):
        state = optimizer.state[p]
        gain = gain - (state["exp_avg"] * d).sum() / (1 - beta1 ** state["step"])
    return gain


class KLConstraint(nn.Module):
    """Keeps the KL between consecutive actors small, either way of SHIRO's appendix: a soft constraint
    (the penalty ``coef * KL`` on the actor's objective) or a hard one (mean KL per actor update <= ``target``,
    with a Lagrange multiplier learned in log space like SAC's temperature, raised while the KL is above
    the target and lowered while below; it starts at the value that puts the first update's KL at the
    target, since its scale differs by orders of magnitude between levels and learner kinds).

    The KL is ``KL(pi_new || pi_old)`` on the update's batch states, ``pi_old`` being the actor before this
    update, as the paper writes it (the learner's ``kl(new, old)``: the Gaussian KL of the pre-tanh
    distribution for SAC, ``0.5 (mu' - mu)^T Sigma^-1 (mu' - mu)`` with the exploration sigma for TD3).
    The periodic probe measurement of ``HierarchicalSAC`` reports ``KL(old || new)``; both equal
    ``0.5 d^T F d`` to second order in the step, and at the per-update KLs seen here (1e-6 to 1e-3) the
    difference is far below the batch-to-batch spread.

    Why the penalty shortens the step instead of adding a term to the loss: the KL to the actor before this
    update is zero, and so is its gradient, at the parameters where that single gradient step is taken; a
    penalty term in the loss would leave the step exactly as it is. Adam's step ``d`` minimises Adam's own
    local model of the loss, ``-A t + A t^2 / 2`` along ``t d`` (``adam_model_gain``), and the KL grows as
    ``K t^2`` (``K``: the KL of the full step, measured), so the penalised objective
    ``-A t + A t^2 / 2 + lambda K t^2`` is minimised by ``t = A / (A + 2 lambda K)``: the step taken is
    ``t d``, with ``lambda`` = ``coef`` (soft) or the learned multiplier (hard). ``t`` is 1 at ``lambda = 0``
    and falls smoothly as the penalty grows. Under a target a single step whose KL would exceed
    ``KL_CAP_RATIO`` epsilons is also cut to that (``t <= sqrt(2 epsilon / K)``): the multiplier adapts over
    hundreds of updates, the cut guards each one meanwhile; it is closed-form on the same quadratic model,
    not a backtracking line search, since at these step sizes the model's error is far below the margin.
    """

    def __init__(self, coef: float, target: float | None, multiplier_lr: float) -> None:
        """The settings as ``LevelSpec`` holds them (``kl_coef``, ``kl_target``, ``kl_multiplier_lr``), checked there."""
        super().__init__()
        self.coef, self.multiplier_lr = float(coef), float(multiplier_lr)
        self.target = None if target is None else float(target)
        if self.target is not None:  # set at the first step (``shorten``), flagged by ``started``
            self.log_multiplier: nn.Parameter | None = nn.Parameter(th.zeros(()))
            self.register_buffer("started", th.tensor(False))
            self.optimizer: th.optim.Adam | None = make_adam([self.log_multiplier], self.multiplier_lr)
        else:
            self.register_parameter("log_multiplier", None)
            self.register_buffer("started", None)
            self.optimizer = None

    @property
    def multiplier(self) -> float:
        """The penalty's weight now: ``coef``, or the learned multiplier under a target."""
        return self.coef if self.log_multiplier is None else float(self.log_multiplier.detach().exp())

    @th.no_grad()
    def shorten(
        self,
        optimizer: th.optim.Optimizer,
        params: Sequence[nn.Parameter],
        before: Sequence[th.Tensor],
        kl_to_old: Callable[[], th.Tensor],
    ) -> dict[str, th.Tensor]:
        """Shorten the step the optimiser just took from ``before`` to ``params`` (see the class docstring),
        then update the multiplier; returns the applied step's ``kl``, the ``kl_multiplier`` used and the
        ``kl_step_scale`` t."""
        steps = th._foreach_sub(params, before)
        full_kl = kl_to_old()
        gain = adam_model_gain(optimizer, params, steps)
        if self.log_multiplier is None:
            multiplier = full_kl.new_tensor(self.coef)
        else:  # tensor ops, not a branch: no host sync per update
            start = self._multiplier_meeting_target(gain, full_kl).log()
            self.log_multiplier.copy_(th.where(self.started, self.log_multiplier, start))
            self.started.fill_(True)
            multiplier = self.log_multiplier.detach().exp()
        denominator = gain + 2 * multiplier * full_kl
        scale = th.where(denominator > 0, gain / denominator, th.ones_like(gain)).clamp(0.0, 1.0)
        if self.target is not None:
            scale = th.minimum(scale, (KL_CAP_RATIO * self.target / full_kl).sqrt())
        th._foreach_mul_(steps, scale)
        for p, b, d in zip(params, before, steps):
            p.copy_(b + d)
        kl = kl_to_old()
        if self.log_multiplier is not None:
            # dual ascent on log(multiplier): the gradient of -log(multiplier) * (KL / target - 1), the dual
            # objective divided by the target, so that Adam's epsilon is negligible at any scale of the KL
            self.log_multiplier.grad = (1.0 - kl / self.target).reshape(())
            self.optimizer.step()
            self.log_multiplier.clamp_(min=math.log(MIN_KL_MULTIPLIER))
        return {"kl": kl, "kl_multiplier": multiplier, "kl_step_scale": scale}

    def _multiplier_meeting_target(self, gain: th.Tensor, full_kl: th.Tensor) -> th.Tensor:
        """The multiplier whose shortened step has the target's KL, ``t = sqrt(target / K)`` (at least the
        floor): the multiplier's start, so that it begins on the scale of the gain per KL of this level
        (about 1 for the SAC and 1e2-1e4 for the TD3 low levels measured here) instead of far from it."""
        t = (self.target / full_kl).sqrt().clamp(max=1.0)
        multiplier = th.where(t < 1.0, gain * (1.0 - t) / (2.0 * t * full_kl), th.zeros_like(gain))
        return multiplier.clamp(min=MIN_KL_MULTIPLIER)
