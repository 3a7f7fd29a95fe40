"""One update rule per learner kind (SAC, TD3; CrossQ and TQC in ``contrib_learners``), applied to either
level of the hierarchy; each learner is built from its ``LevelSpec`` (``sb3_shiro.hsac.levels.LEARNERS``
maps a kind to its class).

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
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import torch as th
from stable_baselines3.common.utils import update_learning_rate
from torch import nn
from torch.nn import functional as F

from sb3_shiro.common.level_spec import LevelSpec, parse_ent_coef
from sb3_shiro.common.networks import (
    DeterministicActor,
    EnsembleCritic,
    SquashedGaussianActor,
    eval_mode,
    gaussian_log_likelihood,
    polyak_update_,
)

#: the critic losses of SAC and TD3 (the first: the default)
CRITIC_LOSSES = ("huber", "mse")
# stored actions are clamped this far inside the box before atanh, so edge actions stay finite
ATANH_EPS = 1e-6
#: under a KL target epsilon, no single actor step's KL exceeds this many epsilons (by the quadratic model)
KL_CAP_RATIO = 2.0
#: floor of the learned KL multiplier: below it the step's shrink factor differs from 1 by < 2e-4 at the
#: ratios of Adam's gain to the KL measured here (>= 1), so lower values would only slow its recovery
MIN_KL_MULTIPLIER = 1e-4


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


def make_adam(params, lr: float, **kwargs) -> th.optim.Adam:
    """Adam with the fused kernel where this torch build has it (one kernel for all tensors); ``kwargs``
    (e.g. ``betas``) go to ``th.optim.Adam``."""
    params = list(params)
    try:
        return th.optim.Adam(params, lr=lr, fused=True, **kwargs)
    except (RuntimeError, TypeError):  # pragma: no cover - depends on the torch build
        return th.optim.Adam(params, lr=lr, foreach=True, **kwargs)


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
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()
        return loss.detach()

    def _critic_loss(self, q: th.Tensor, target: th.Tensor) -> th.Tensor:
        """Regression of the ``(n_critics, batch)`` Q-values to the ``(batch,)`` target, summed over critics."""
        target = target.unsqueeze(0).expand_as(q)
        if self.critic_loss_kind == "huber":
            return F.smooth_l1_loss(q, target, reduction="none").mean(-1).sum()
        return self.mse_factor * F.mse_loss(q, target, reduction="none").mean(-1).sum()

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
        self.actor_optimizer.zero_grad(set_to_none=True)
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
        if len(trunk) > 0 and isinstance(trunk[0], nn.Linear):
            return trunk[0], trunk[1:]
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
        init, self.learn_ent_coef = parse_ent_coef(spec.ent_coef)
        self.target_entropy = -float(spec.action_dim) if spec.target_entropy == "auto" else float(spec.target_entropy)
        self.log_ent_coef = nn.Parameter(th.tensor(math.log(init)), requires_grad=self.learn_ent_coef)
        self.ent_coef_optimizer = make_adam([self.log_ent_coef], spec.ent_coef_lr) if self.learn_ent_coef else None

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
            self.ent_coef_optimizer.zero_grad(set_to_none=True)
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


class TD3Learner(LevelLearner):
    """TD3: deterministic actor, Gaussian exploration, target smoothing, delayed policy updates.

    ``noise_std``, ``target_noise`` and ``target_noise_clip`` are in the level's own units (as in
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
        half_range = th.as_tensor(spec.half_range, dtype=th.float32)
        self.register_buffer("noise_scaled", spec.noise_std / half_range)
        self.register_buffer("target_noise_scaled", spec.target_noise / half_range)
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


def gaussian_kl(mean0: th.Tensor, log_std0: th.Tensor, mean1: th.Tensor, log_std1: th.Tensor) -> th.Tensor:
    """KL(N0 || N1) of diagonal Gaussians, summed over the last dimension.

    Written as ``(expm1(u) - u) / 2 + (mean0 - mean1)^2 / (2 var1)`` with ``u = 2 (log_std0 - log_std1)``:
    the textbook ``log(s1 / s0) + (var0 + dm^2) / (2 var1) - 1/2`` cancels to float32 noise (~1e-7 per
    dimension) between nearby policies, the size of the per-update KLs a constraint works with.
    """
    u = 2 * (log_std0 - log_std1)
    return (0.5 * (th.expm1(u) - u) + (mean0 - mean1).pow(2) * (0.5 * (-2 * log_std1).exp())).sum(-1)
