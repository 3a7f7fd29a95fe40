"""The two levels' learners: the paper's variants and their names, the learner kinds, and the one place where
each level's ``LevelSpec`` is made.

Each level of ``HierarchicalSAC`` is a SAC, TD3, CrossQ or TQC learner (``LEARNERS``). A variant names the kind
of each level and the temperatures of its SAC levels; the per-level keywords (``LEVEL_KEYWORDS``) override it
(``resolve_levels``: the zoo bridge uses it too); ``level_spec`` adds the hierarchy's shared settings, the
level's sizes and nets, and its ``learner_kwargs``, and ``make_learner`` builds the learner the spec describes.
On the command line a variant may also carry other kinds (``PRESET+low=KIND``, ``parse_variant``) or name a flat
baseline (``FLAT_BASELINES``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from sb3_shiro.common.contrib_learners import CrossQLearner, TQCLearner
from sb3_shiro.common.learners import LevelLearner, SACLearner, TD3Learner
from sb3_shiro.common.level_spec import LevelSpec

#: The learner class of each kind.
LEARNERS: dict[str, type[LevelLearner]] = {cls.kind: cls for cls in (SACLearner, TD3Learner, CrossQLearner, TQCLearner)}
LEARNER_KINDS = tuple(LEARNERS)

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
#: Flat (non-hierarchical) baselines that a run trains under a variant's name: SB3's SAC, sb3-contrib's TQC
#: and CrossQ (the zoo bridge ships a config for each).
FLAT_BASELINES = ("sac", "tqc", "crossq")
#: Hidden layers of every actor and critic unless ``policy_kwargs`` say otherwise (the paper's).
DEFAULT_NET_ARCH = (300, 300)
#: The kinds whose critic loss (and, for TD3, policy delay) come from ``critic_loss`` / ``policy_delay``; CrossQ
#: and TQC keep sb3-contrib's (``{level}_learner_kwargs`` changes them).
HIERARCHY_CRITIC_KINDS = ("sac", "td3")
#: Per-level options of the SAC family (SAC, CrossQ, TQC: a temperature) and of TD3 (exploration noise).
_FAMILY_OPTIONS = {"sac": ("ent_coef", "target_entropy"), "td3": ("noise_std",)}
#: ``LevelSpec`` fields that HierarchicalSAC sets for a level of every kind, and for the kinds of each family.
_SET_FOR_EVERY_KIND = (
    "obs_dim",
    "action_dim",
    "net_arch",
    "actor_net_arch",
    "gamma",
    "actor_lr",
    "critic_lr",
    "activation_fn",
    "n_critics",
    "kl_coef",
    "kl_target",
    "kl_multiplier_lr",
)
_SET_FOR_FAMILY = {
    "sac": ("ent_coef", "target_entropy", "ent_coef_lr"),
    "td3": ("noise_std", "half_range", "target_noise", "target_noise_clip", "policy_delay"),
}

#: The per-level keywords of ``HierarchicalSAC`` that override its variant preset (``resolve_levels``).
LEVEL_KEYWORDS = tuple(
    f"{level}_{name}"
    for level in ("high", "low")
    for name in ("learner", "learner_kwargs", "ent_coef", "target_entropy", "noise_std")
)

NetArch = Sequence[int] | dict[str, Sequence[int]]


def make_learner(spec: LevelSpec) -> LevelLearner:
    """The learner that ``spec`` describes (its kind's class, built from it)."""
    if spec.kind not in LEARNERS:
        raise ValueError(f"learner kind {spec.kind!r} unknown; choose one of {LEARNER_KINDS}")
    return LEARNERS[spec.kind](spec)


def all_variants() -> list[str]:
    """The presets and the flat baselines (a preset also takes ``+high=KIND`` / ``+low=KIND``)."""
    return [*sorted(VARIANTS), *FLAT_BASELINES]


def parse_variant(name: str) -> tuple[str, dict[str, str]]:
    """``PRESET[+high=KIND][+low=KIND]`` -> (preset, ``{"high_learner": KIND, ...}``); a flat baseline has none.
    ``ValueError`` names what is wrong."""
    preset, *overrides = name.split("+")
    if preset not in VARIANTS and not (preset in FLAT_BASELINES and not overrides):
        raise ValueError(
            f"unknown variant {name!r}; choose one of {all_variants()}, a preset optionally followed by "
            f"+high=KIND and/or +low=KIND (KIND: {', '.join(LEARNER_KINDS)})"
        )
    learners: dict[str, str] = {}
    for item in overrides:
        level, eq, kind = item.partition("=")
        if level not in ("high", "low") or not eq or kind not in LEARNER_KINDS:
            raise ValueError(f"variant {name!r}: {item!r} is not high=KIND or low=KIND with KIND one of {LEARNER_KINDS}")
        if f"{level}_learner" in learners:
            raise ValueError(f"variant {name!r} sets the {level} level twice")
        learners[f"{level}_learner"] = kind
    return preset, learners


def hierarchy_fields(kind: str) -> tuple[str, ...]:
    """The ``LevelSpec`` fields that HierarchicalSAC sets for a level of ``kind`` from its own keywords and the
    spaces (``{level}_learner_kwargs`` may change only those in the kind's ``options``, ``n_critics``)."""
    cls = LEARNERS[kind]
    names = [*_SET_FOR_EVERY_KIND, *_SET_FOR_FAMILY[cls.family]]
    if cls.has_target_critic:
        names.append("tau")
    if kind in HIERARCHY_CRITIC_KINDS:
        names.append("critic_loss")
    return tuple(names)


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
    defaults = {f.name: f.default for f in fields(LevelSpec)}
    levels: dict[str, dict[str, Any]] = {}
    for level in ("high", "low"):
        kind = merged[f"{level}_learner"]
        if kind not in LEARNERS:
            raise ValueError(f"{level}_learner {kind!r} unknown; choose one of {LEARNER_KINDS}")
        family = LEARNERS[kind].family
        other = "td3" if family == "sac" else "sac"
        for option in _FAMILY_OPTIONS[other]:
            if explicit.get(f"{level}_{option}") is not None:
                target = "TD3 level" if other == "td3" else "SAC level (SAC, CrossQ or TQC)"
                raise ValueError(f"{level}_{option} applies to a {target}, but the {level} level is {LEARNERS[kind].title}")
        opts: dict[str, Any] = {"kind": kind}
        for option in _FAMILY_OPTIONS[family]:
            value = merged.get(f"{level}_{option}")
            opts[option] = defaults[option] if value is None else value
        if f"{level}_learner_kwargs" in merged:
            learner_kwargs = _checked_learner_kwargs(level, kind, merged[f"{level}_learner_kwargs"])
            if learner_kwargs:
                opts["learner_kwargs"] = learner_kwargs
        levels[level] = opts
    return levels


def _checked_learner_kwargs(level: str, kind: str, kwargs: Any) -> dict[str, Any]:
    """``{level}_learner_kwargs`` as a dict of the kind's own ``options`` (the hierarchy sets the others)."""
    if not isinstance(kwargs, dict):
        raise ValueError(f"{level}_learner_kwargs must be a dict of learner options, got {kwargs!r}")
    cls = LEARNERS[kind]
    for key in kwargs:
        if key in cls.options:
            continue
        if key in hierarchy_fields(kind):
            raise ValueError(
                f"{level}_learner_kwargs sets {key!r}, which HierarchicalSAC sets from its own keywords for a {cls.title} level"
            )
        raise ValueError(
            f"{level}_learner_kwargs: {key!r} is not an option of the {cls.title} learner; its options: {sorted(cls.options)}"
        )
    return dict(kwargs)


def split_net_arch(net_arch: NetArch, name: str = "net_arch") -> tuple[list[int], list[int]]:
    """``(actor layers, critic layers)`` from a list (both) or SB3's ``dict(pi=[...], qf=[...])``."""
    if isinstance(net_arch, dict):
        if set(net_arch) != {"pi", "qf"}:
            raise ValueError(
                f"{name} as a dict needs exactly the keys 'pi' (actor) and 'qf' (critics), got {sorted(net_arch)}"
            )
        pi, qf = net_arch["pi"], net_arch["qf"]
    else:
        pi = qf = net_arch
    layers = []
    for part, value in (("pi", pi), ("qf", qf)):
        if isinstance(value, (str, bytes)) or not all(isinstance(w, (int, np.integer)) and w > 0 for w in value):
            raise ValueError(
                f"{name}{'' if pi is qf else f'[{part!r}]'} must be a list of positive layer widths, got {value!r}"
            )
        layers.append([int(w) for w in value])
    return layers[0], layers[1]


def level_spec(level: str, options: dict[str, Any], hierarchy: dict[str, Any], arch_name: str, arch: NetArch) -> LevelSpec:
    """The ``LevelSpec`` of ``level``: its ``resolve_levels`` entry ``options`` (kind, temperature or noise,
    ``learner_kwargs``) over the fields the hierarchy sets for that kind (``hierarchy_fields``), taken from
    ``hierarchy`` (shared settings, sizes, half-range, activation, critics; absent ones keep the spec's
    defaults), with the nets ``arch`` (a list or a ``pi``/``qf`` dict, called ``arch_name`` in errors).
    A ``pi``/``qf`` dict and a CrossQ ``critic_net_arch`` that would both size the critics are refused."""
    kind = options["kind"]
    learner_kwargs = options.get("learner_kwargs", {})
    if isinstance(arch, dict) and learner_kwargs.get("critic_net_arch") is not None:
        raise ValueError(
            f"the {level} level's critics are sized twice: by {arch_name}['qf'] and by {level}_learner_kwargs' "
            "critic_net_arch; give one of them"
        )
    actor_layers, critic_layers = split_net_arch(arch, arch_name)
    given = {
        **hierarchy,
        **{k: v for k, v in options.items() if k not in ("kind", "learner_kwargs")},
        "net_arch": critic_layers,
        "actor_net_arch": actor_layers,
    }
    values = {name: given[name] for name in hierarchy_fields(kind) if name in given}
    return LevelSpec(kind=kind, **{**values, **learner_kwargs})
