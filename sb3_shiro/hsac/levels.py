"""The variants of the papers and the merge of a variant's preset with explicit per-level keywords.

Each level of ``HierarchicalSAC`` is a SAC, TD3, CrossQ or TQC learner. A variant names the kind of each
level and the temperatures of its SAC levels; the per-level keywords (``LEVEL_KEYWORDS``) override it, and
``resolve_levels`` is the one place where they are merged (the zoo bridge uses it too).
"""

from __future__ import annotations

import inspect
from typing import Any

from sb3_shiro.common.learners import LEARNER_KINDS, learner_class, learner_family

#: The paper's variants: learner kind per level and the temperatures of the SAC levels.
VARIANTS: dict[str, dict[str, Any]] = {
    "hiro": dict(high_learner="td3", low_learner="td3"),
    "shiro-hl": dict(high_learner="sac", high_ent_coef=1.0, low_learner="td3"),
    "shiro-hl-learned": dict(high_learner="sac", high_ent_coef="auto_1.0", low_learner="td3"),
    "shiro-ll": dict(high_learner="td3", low_learner="sac", low_ent_coef=0.1),
    "shiro-ll-learned": dict(high_learner="td3", low_learner="sac", low_ent_coef="auto_0.1"),
    "shiro-bl": dict(high_learner="sac", high_ent_coef=1.0, low_learner="sac", low_ent_coef=0.1),
    "shiro-bl-learned": dict(high_learner="sac", high_ent_coef="auto_1.0", low_learner="sac", low_ent_coef="auto_0.1"),
}
DEFAULT_VARIANT = "shiro-hl-learned"
#: per-level options of the SAC family (SAC, CrossQ, TQC: a temperature) and of TD3 (exploration noise)
_SAC_ONLY = ("ent_coef", "target_entropy")
_TD3_ONLY = ("noise_std",)
_TD3_DEFAULTS = dict(noise_std=1.0)
_SAC_DEFAULTS = dict(ent_coef="auto", target_entropy="auto")
_KIND_NAMES = {"sac": "SAC", "td3": "TD3", "crossq": "CrossQ", "tqc": "TQC"}
#: the kinds whose critic loss (and, for TD3, policy delay) come from ``critic_loss`` / ``policy_delay``; CrossQ
#: and TQC keep sb3-contrib's (``{level}_learner_kwargs`` changes them)
HIERARCHY_CRITIC_KINDS = ("sac", "td3")
#: learner arguments that HierarchicalSAC sets from its own keywords (not through ``{level}_learner_kwargs``)
_HIERARCHY_SET = (
    "obs_dim",
    "action_dim",
    "net_arch",
    "actor_net_arch",
    "gamma",
    "tau",
    "actor_lr",
    "critic_lr",
    "activation_fn",
    "ent_coef",
    "target_entropy",
    "ent_coef_lr",
    "half_range",
    "noise_std",
    "target_noise",
    "target_noise_clip",
    "kl_coef",
    "kl_target",
    "kl_multiplier_lr",
)

#: the per-level keywords of ``HierarchicalSAC`` that override its variant preset (``resolve_levels``)
LEVEL_KEYWORDS = tuple(
    f"{level}_{name}"
    for level in ("high", "low")
    for name in ("learner", "learner_kwargs", "ent_coef", "target_entropy", "noise_std")
)


def resolve_levels(variant: str, explicit: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per-level learner options (``kind``, the kind's temperature or noise, ``learner_kwargs``): the
    ``variant`` preset overridden by the explicit per-level keywords (``LEVEL_KEYWORDS``; None: the
    preset's), checked for sense. The one merge of presets and keywords: the zoo bridge uses it too."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} unknown; choose one of {sorted(VARIANTS)}")
    unknown = sorted(set(explicit) - set(LEVEL_KEYWORDS))
    if unknown:
        raise ValueError(f"not per-level keywords: {unknown}; they are {LEVEL_KEYWORDS}")
    merged = dict(VARIANTS[variant])
    merged.update({k: v for k, v in explicit.items() if v is not None})
    levels: dict[str, dict[str, Any]] = {}
    for level in ("high", "low"):
        kind = merged[f"{level}_learner"]
        if kind not in LEARNER_KINDS:
            raise ValueError(f"{level}_learner {kind!r} unknown; choose one of {LEARNER_KINDS}")
        soft = learner_family(kind) == "sac"
        for option in _TD3_ONLY if soft else _SAC_ONLY:
            if explicit.get(f"{level}_{option}") is not None:
                target = "TD3 level" if soft else "SAC level (SAC, CrossQ or TQC)"
                raise ValueError(f"{level}_{option} applies to a {target}, but the {level} level is {_KIND_NAMES[kind]}")
        opts: dict[str, Any] = {"kind": kind}
        for option, default in (_SAC_DEFAULTS if soft else _TD3_DEFAULTS).items():
            value = merged.get(f"{level}_{option}")
            opts[option] = default if value is None else value
        if f"{level}_learner_kwargs" in merged:
            learner_kwargs = _checked_learner_kwargs(level, kind, merged[f"{level}_learner_kwargs"])
            if learner_kwargs:
                opts["learner_kwargs"] = learner_kwargs
        levels[level] = opts
    return levels


def _checked_learner_kwargs(level: str, kind: str, kwargs: Any) -> dict[str, Any]:
    """``{level}_learner_kwargs`` as a dict of options the kind's learner takes and the hierarchy leaves open."""
    if not isinstance(kwargs, dict):
        raise ValueError(f"{level}_learner_kwargs must be a dict of learner options, got {kwargs!r}")
    reserved = set(_HIERARCHY_SET)
    if kind in HIERARCHY_CRITIC_KINDS:
        reserved |= {"critic_loss", "policy_delay"}
    accepted = set(inspect.signature(learner_class(kind)).parameters) - reserved
    for key in kwargs:
        if key in reserved:
            raise ValueError(
                f"{level}_learner_kwargs sets {key!r}, which HierarchicalSAC sets from its own keywords "
                f"for a {_KIND_NAMES[kind]} level"
            )
        if key not in accepted:
            raise ValueError(
                f"{level}_learner_kwargs: {key!r} is not an option of the {_KIND_NAMES[kind]} learner; "
                f"its options: {sorted(accepted)}"
            )
    return dict(kwargs)
