"""``LevelSpec``: everything one level's learner is built from, as one object, checked once where it is made.

A learner's constructor takes its spec and nothing else, so each setting is written once (here) with its
default and its check. ``sb3_shiro.hsac.config`` builds the two specs of a ``HierarchicalSAC`` from its
variant, its per-level keywords and its shared settings; tests and scripts build one directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from torch import nn

from sb3_shiro.common.checks import check_float, check_int, is_number

#: Adam learning rate of the KL multiplier's log: its gradient is bounded (|1 - KL / target| <= 1 under the
#: cap), so it moves by at most about this per update; 1e-2 follows a tenfold change in ~230 updates
DEFAULT_KL_MULTIPLIER_LR = 1e-2


#: the settings that name one of a few rules, and those rules (the first: the default)
CHOICES = {
    "ent_coef_loss": ("log_alpha", "alpha"),
    "actor_q": ("min", "first"),
    "actor_init": ("default", "xavier"),
}


def _real(value: Any) -> bool:
    """A finite real number (numpy's included), not a bool."""
    return is_number(value) and math.isfinite(value)


def check_kl_options(
    coef: float, target: float | None, multiplier_lr: float, prefix: str = ""
) -> tuple[float, float | None, float]:
    """Refuse KL-constraint settings that cannot work, naming the option (``prefix`` + ``kl_coef``, ...); returns
    them as floats."""
    if not (_real(coef) and coef >= 0):
        raise ValueError(f"{prefix}kl_coef must be a non-negative finite number (0: no penalty), got {coef!r}")
    if target is not None and not (_real(target) and target > 0):
        raise ValueError(f"{prefix}kl_target must be a positive finite number or None, got {target!r}")
    if coef > 0 and target is not None:
        raise ValueError(
            f"{prefix}kl_coef ({coef}) and {prefix}kl_target ({target}) are alternatives: a fixed penalty coefficient "
            "or a multiplier learned to meet the target; set one of them"
        )
    if not (_real(multiplier_lr) and multiplier_lr > 0):
        raise ValueError(f"{prefix}kl_multiplier_lr must be a positive finite number, got {multiplier_lr!r}")
    return float(coef), None if target is None else float(target), float(multiplier_lr)


def parse_ent_coef(ent_coef: float | str, name: str = "ent_coef") -> tuple[float, bool]:
    """``0.1`` -> (0.1, constant); ``"auto"`` -> (1.0, learned); ``"auto_0.1"`` -> (0.1, learned); errors
    name the option ``name``."""
    if isinstance(ent_coef, str):
        learned = ent_coef == "auto" or ent_coef.startswith("auto_")
        text = "1.0" if ent_coef == "auto" else ent_coef[len("auto_") :] if learned else ent_coef
        try:
            init = float(text)
        except ValueError:
            raise ValueError(f"{name} {ent_coef!r}: expected 'auto', 'auto_<float>' or a float") from None
    else:
        init, learned = check_float(name, ent_coef), False
    if not math.isfinite(init) or init <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {ent_coef!r}")
    return init, learned


def check_target_entropy(target_entropy: float | str, name: str = "target_entropy") -> float | str:
    """A target entropy: ``"auto"`` or a finite number (returned as a float), refused otherwise naming the option
    ``name``."""
    if isinstance(target_entropy, str) and target_entropy == "auto":
        return target_entropy
    try:
        number = float(target_entropy)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(target_entropy, (bool, np.bool_)) or not math.isfinite(number):
        raise ValueError(f"{name} must be 'auto' or a finite number, got {target_entropy!r}")
    return number


def _layers(name: str, value: Sequence[int] | None) -> tuple[int, ...] | None:
    return None if value is None else tuple(check_int(name, w) for w in value)


def _ent_coef(name: str, value: float | str) -> float | str:
    parse_ent_coef(value, name)
    return value


def _choice(choices: tuple[str, ...]) -> Callable[[str, Any], str]:
    def check(name: str, value: Any) -> str:
        if value not in choices:
            raise ValueError(f"{name} must be one of {choices}, got {value!r}")
        return value

    return check


#: The check of each setting that has one, called with the name to show (a field's, or the keyword that sets it:
#: ``high_ent_coef``): it refuses a value that cannot work and returns the value as the spec holds it. The one
#: definition of each check: ``LevelSpec`` runs them where it is made, a hierarchy's config where it is given.
FIELD_CHECKS: dict[str, Callable[[str, Any], Any]] = {
    "gamma": lambda name, value: check_float(name, value, 0.0, 1.0),
    "tau": lambda name, value: check_float(name, value, 0.0, 1.0, low_open=True),
    "n_critics": check_int,
    "policy_delay": lambda name, value: None if value is None else check_int(name, value),
    "ent_coef": _ent_coef,
    "target_entropy": lambda name, value: check_target_entropy(value, name),
    "ent_coef_learning_rate": lambda name, value: check_float(name, value, 0.0, low_open=True),
    "noise_std": lambda name, value: check_float(name, value, 0.0),
    "target_policy_noise": lambda name, value: check_float(name, value, 0.0),
    "target_noise_clip": lambda name, value: check_float(name, value, 0.0),
    **{name: _choice(choices) for name, choices in CHOICES.items()},
    "critic_net_arch": _layers,
    "renorm_warmup_steps": lambda name, value: check_int(name, value, minimum=0),
    "n_quantiles": check_int,
    "top_quantiles_to_drop_per_net": lambda name, value: check_int(name, value, minimum=0),
}


def check_setting(field: str, value: Any, name: str | None = None) -> Any:
    """``value`` of the spec's ``field`` checked (``FIELD_CHECKS``; a field without a check is returned as given),
    an error naming ``name`` (default: the field)."""
    check = FIELD_CHECKS.get(field)
    return value if check is None else check(name or field, value)


@dataclass(frozen=True)
class LevelSpec:
    """The settings of one level's learner (the learner's one constructor argument).

    Every kind reads the first group; the others belong to some kinds and are left at their defaults by the
    rest (``sb3_shiro.hsac.config`` refuses a per-level keyword that the level's kind does not have).

    :param kind: ``"sac"``, ``"td3"``, ``"crossq"`` or ``"tqc"`` (the learner class's ``kind``)
    :param obs_dim: size of the level's input
    :param action_dim: size of the level's output (scaled to [-1, 1]^d)
    :param net_arch: hidden layers of the critics, and of the actor unless ``actor_net_arch`` is given
    :param gamma: discount
    :param actor_lr: the actor's learning rate (at the start of a schedule)
    :param critic_lr: the critics' learning rate (at the start of a schedule)
    :param tau: Polyak coefficient of the target networks (CrossQ has none)
    :param actor_net_arch: hidden layers of the actor (None: ``net_arch``)
    :param activation_fn: activation of the hidden layers
    :param n_critics: number of Q-networks (the target takes their minimum; TQC pools their quantiles)
    :param critic_loss: ``"huber"`` or ``"mse"`` (SAC, TD3, CrossQ); None: the kind's (Huber, CrossQ MSE,
        TQC the quantile Huber loss)
    :param policy_delay: critic updates per actor update (with the temperature's step and, where there are
        targets, their update); None: the kind's (TD3 2, CrossQ 3, SAC and TQC 1)
    :param kl_coef: soft KL constraint on the actor steps: the penalty's coefficient (0: off)
    :param kl_target: hard KL constraint: the mean KL per actor update held at or below this (None: off)
    :param kl_multiplier_lr: Adam learning rate of the hard constraint's multiplier (its log)
    :param ent_coef: the SAC family's temperature: a float (constant), ``"auto"`` or ``"auto_<init>"``
    :param target_entropy: the target of a learned temperature; ``"auto"`` = -action_dim
    :param ent_coef_learning_rate: learning rate of a learned temperature (its log)
    :param ent_coef_loss: the learned temperature's loss, a function of ``log alpha``: ``"log_alpha"`` (SB3's
        ``-log alpha * (log pi + target)``) or ``"alpha"`` (pfrl's, in SHIRO's code: ``-alpha * (log pi + target)``)
    :param actor_q: SAC: what the actor's loss takes of the critics at its actions: ``"min"`` (SB3's SAC: their
        minimum) or ``"first"`` (the first critic, TD3's, as SHIRO's code keeps it for its SAC levels)
    :param actor_init: SAC family: the actor's weights at the start: ``"default"`` (PyTorch's) or ``"xavier"``
        (xavier-uniform weights of every linear layer, biases PyTorch's: SHIRO's code's SAC actors)
    :param half_range: TD3: half the width of the level's output box in its own units (converts the noises)
    :param noise_std: TD3 exploration std, in the level's own units
    :param target_policy_noise: TD3 target smoothing std, in the level's own units
    :param target_noise_clip: TD3 target smoothing clip, in the level's own units
    :param critic_net_arch: CrossQ: hidden layers of the critics (None: ``net_arch``)
    :param batch_norm_momentum: CrossQ: rate of the BatchRenorm running statistics
    :param batch_norm_eps: CrossQ: added to the variances
    :param renorm_warmup_steps: CrossQ: BatchRenorm steps with plain batch statistics before the running ones
        correct them
    :param adam_betas: CrossQ: Adam's betas for actor and critic (the temperature's Adam keeps (0.9, 0.999))
    :param n_quantiles: TQC: quantiles per critic
    :param top_quantiles_to_drop_per_net: TQC: how many of the largest pooled target quantiles are dropped,
        per critic
    """

    kind: str
    obs_dim: int
    action_dim: int
    net_arch: Sequence[int]
    gamma: float
    actor_lr: float
    critic_lr: float
    tau: float = 0.005
    actor_net_arch: Sequence[int] | None = None
    activation_fn: type[nn.Module] = nn.ReLU
    n_critics: int = 2
    critic_loss: str | None = None
    policy_delay: int | None = None
    kl_coef: float = 0.0
    kl_target: float | None = None
    kl_multiplier_lr: float = DEFAULT_KL_MULTIPLIER_LR
    # the SAC family: SAC, CrossQ, TQC
    ent_coef: float | str = "auto"
    target_entropy: float | str = "auto"
    ent_coef_learning_rate: float = 3e-5
    ent_coef_loss: str = "log_alpha"
    actor_q: str = "min"
    actor_init: str = "default"
    # TD3
    half_range: Sequence[float] | None = None
    noise_std: float = 1.0
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    # CrossQ (sb3-contrib's defaults)
    critic_net_arch: Sequence[int] | None = None
    batch_norm_momentum: float = 0.01
    batch_norm_eps: float = 0.001
    renorm_warmup_steps: int = 100_000
    adam_betas: Sequence[float] = (0.5, 0.999)
    # TQC (sb3-contrib's defaults)
    n_quantiles: int = 25
    top_quantiles_to_drop_per_net: int = 2
    # derived in __post_init__: the temperature's start and whether it is learned (``ent_coef`` parsed once)
    ent_coef_start: float = field(init=False, repr=False)
    learns_ent_coef: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Check every setting once, naming it (``FIELD_CHECKS``); sequences become tuples (a spec does not change),
        counts ints, and the temperature is parsed once (``ent_coef_start``, ``learns_ent_coef``)."""
        check_kl_options(self.kl_coef, self.kl_target, self.kl_multiplier_lr)
        start, learned = parse_ent_coef(self.ent_coef)  # its check, once
        normal = {name: check_setting(name, getattr(self, name)) for name in FIELD_CHECKS if name != "ent_coef"}
        if not 0.0 < self.batch_norm_momentum <= 1.0:
            raise ValueError(f"batch_norm_momentum must lie in (0, 1], got {self.batch_norm_momentum!r}")
        if not (math.isfinite(self.batch_norm_eps) and self.batch_norm_eps > 0):
            raise ValueError(f"batch_norm_eps must be a positive finite number, got {self.batch_norm_eps!r}")
        betas = tuple(float(b) for b in self.adam_betas)
        if len(betas) != 2 or not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"adam_betas must be two numbers in [0, 1), got {self.adam_betas!r}")
        drop, n_quantiles = normal["top_quantiles_to_drop_per_net"], normal["n_quantiles"]
        if drop >= n_quantiles:
            raise ValueError(
                f"top_quantiles_to_drop_per_net ({drop}) must be below n_quantiles ({n_quantiles}): "
                "the target needs at least one quantile per critic"
            )
        normal.update(
            net_arch=tuple(self.net_arch),
            actor_net_arch=None if self.actor_net_arch is None else tuple(self.actor_net_arch),
            half_range=None if self.half_range is None else tuple(float(h) for h in self.half_range),
            adam_betas=betas,
            ent_coef_start=start,
            learns_ent_coef=learned,
        )
        for name, value in normal.items():
            object.__setattr__(self, name, value)

    @property
    def actor_layers(self) -> tuple[int, ...]:
        """The actor's hidden layers (``actor_net_arch``, else ``net_arch``)."""
        return self.net_arch if self.actor_net_arch is None else self.actor_net_arch
