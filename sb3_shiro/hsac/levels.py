"""The two levels' learners: the paper's variants and their names, the learner kinds, and the one place where
each level's ``LevelSpec`` is made.

Each level of ``HierarchicalSAC`` is a SAC, TD3, CrossQ or TQC learner (``LEARNERS``). A variant names the kind
of each level and the temperatures of its SAC levels; the per-level keywords (``LEVEL_KEYWORDS``) override it
(``resolve_levels``: the zoo bridge uses it too); ``level_spec`` adds the hierarchy's shared settings, the
level's sizes and nets, and its ``learner_kwargs``, and ``make_learner`` builds the learner the spec describes.
On the command line a variant may also carry other kinds (``PRESET+low=KIND``, ``parse_variant``) or name a flat
baseline (``FLAT_BASELINES``).

Where SHIRO's paper text and its code differ, ``reference`` chooses (``REFERENCES``): ``"paper"`` (the default)
follows the text, whose SAC levels are SB3's SAC; ``"shiro-code"`` (``+code`` in a variant's name) runs the SAC
levels as SHIRO's code does (``SHIRO_CODE_SAC``, ``SHIRO_CODE_ACTOR``; the correction's fitness in ``hsac``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from sb3_shiro.common.checks import check_float, check_int
from sb3_shiro.learners import LEARNER_KINDS, LEARNERS, make_learner  # noqa: F401  (make_learner: re-exported until config)
from sb3_shiro.learners.spec import LevelSpec, check_target_entropy, parse_ent_coef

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
#: The check of each per-level option's value, called with the keyword's name (``high_ent_coef``, ...).
_OPTION_CHECKS = {
    "ent_coef": lambda name, value: parse_ent_coef(value, name),
    "target_entropy": lambda name, value: check_target_entropy(value, name),
    "noise_std": lambda name, value: check_float(name, value, 0.0),
}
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

#: What ``reference`` takes: whose choices the SAC levels follow where SHIRO's paper text and code differ.
REFERENCES = ("paper", "shiro-code")
#: The variant-name modifier of ``reference="shiro-code"`` (``shiro-hl-learned+code``).
CODE_MODIFIER = "code"
#: SHIRO's code's SAC levels (the HIRO group's pfrl fork: ``hrl_controllers.py`` builds them, the TD3 scaffolding of
#: ``goal_conditioned_td3.py`` updates them): LevelSpec fields it fixes. Their policy delay is the hierarchy's
#: ``policy_delay`` (its ``policy_freq``, 2, shared with TD3 levels).
SHIRO_CODE_SAC = dict(actor_q="first", ent_coef_loss="alpha", actor_init="xavier")
#: Its SAC actors' hidden layers, which replace the paper's (300, 300) (``DEFAULT_NET_ARCH``) in that mode where
#: a list sizes actor and critics (the default's); an explicit ``dict(pi=..., qf=...)`` actor size is kept.
SHIRO_CODE_ACTOR = (256, 256)

#: The per-level keywords of ``HierarchicalSAC`` that override its variant preset (``resolve_levels``).
LEVEL_KEYWORDS = tuple(
    f"{level}_{name}"
    for level in ("high", "low")
    for name in ("learner", "learner_kwargs", "ent_coef", "target_entropy", "noise_std")
)

NetArch = Sequence[int] | dict[str, Sequence[int]]


def all_variants() -> list[str]:
    """The presets and the flat baselines (a preset also takes ``+high=KIND`` / ``+low=KIND`` / ``+code``)."""
    return [*sorted(VARIANTS), *FLAT_BASELINES]


def parse_variant(name: str) -> tuple[str, dict[str, str]]:
    """``PRESET[+high=KIND][+low=KIND][+code]`` -> (preset, ``HierarchicalSAC`` keywords: ``high_learner`` /
    ``low_learner`` = KIND, ``reference="shiro-code"`` for ``+code``); a flat baseline has none. The result is
    checked as the model would check it (``+code`` needs a SAC level); ``ValueError`` names what is wrong."""
    preset, *overrides = name.split("+")
    if preset not in VARIANTS and not (preset in FLAT_BASELINES and not overrides):
        raise ValueError(
            f"unknown variant {name!r}; choose one of {all_variants()}, a preset optionally followed by "
            f"+high=KIND and/or +low=KIND (KIND: {', '.join(LEARNER_KINDS)}) and/or +{CODE_MODIFIER} (SHIRO's code)"
        )
    keywords: dict[str, str] = {}
    for item in overrides:
        if item == CODE_MODIFIER:
            if "reference" in keywords:
                raise ValueError(f"variant {name!r} gives +{CODE_MODIFIER} twice")
            keywords["reference"] = "shiro-code"
            continue
        level, eq, kind = item.partition("=")
        if level not in ("high", "low") or not eq or kind not in LEARNER_KINDS:
            raise ValueError(
                f"variant {name!r}: {item!r} is not high=KIND or low=KIND with KIND one of {LEARNER_KINDS}, "
                f"nor +{CODE_MODIFIER}"
            )
        if f"{level}_learner" in keywords:
            raise ValueError(f"variant {name!r} sets the {level} level twice")
        keywords[f"{level}_learner"] = kind
    if preset in VARIANTS:
        try:
            resolve_levels(preset, {k: v for k, v in keywords.items() if k != "reference"}, keywords.get("reference", "paper"))
        except ValueError as err:
            raise ValueError(f"variant {name!r}: {err}") from None
    return preset, keywords


def hierarchy_fields(kind: str, shiro_code: bool = False) -> tuple[str, ...]:
    """The ``LevelSpec`` fields that HierarchicalSAC sets for a level of ``kind`` from its own keywords and the
    spaces (``{level}_learner_kwargs`` may change only those in the kind's ``options``, ``n_critics``); a SAC
    level run as SHIRO's code runs it (``shiro_code``) also has its policy delay and ``SHIRO_CODE_SAC`` set."""
    cls = LEARNERS[kind]
    names = [*_SET_FOR_EVERY_KIND, *_SET_FOR_FAMILY[cls.family]]
    if cls.has_target_critic:
        names.append("tau")
    if kind in HIERARCHY_CRITIC_KINDS:
        names.append("critic_loss")
    if shiro_code:
        names += ["policy_delay", *SHIRO_CODE_SAC]
    return tuple(names)


def resolve_levels(variant: str, explicit: dict[str, Any], reference: str = "paper") -> dict[str, dict[str, Any]]:
    """Per-level learner options (``kind``, the kind's temperature or noise, ``learner_kwargs``, and
    ``shiro_code`` for a SAC level that ``reference="shiro-code"`` runs as SHIRO's code does): the ``variant``
    preset overridden by the explicit per-level keywords (``LEVEL_KEYWORDS``; None: the preset's), checked for
    sense. The one merge of presets and keywords: the zoo bridge uses it too."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} unknown; choose one of {sorted(VARIANTS)}")
    if reference not in REFERENCES:
        raise ValueError(f"reference {reference!r} unknown; choose one of {REFERENCES}")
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
            _OPTION_CHECKS[option](f"{level}_{option}", opts[option])
        shiro_code = reference == "shiro-code" and kind == "sac"
        if shiro_code:
            opts["shiro_code"] = True
        if f"{level}_learner_kwargs" in merged:
            learner_kwargs = _checked_learner_kwargs(level, kind, merged[f"{level}_learner_kwargs"], shiro_code)
            if learner_kwargs:
                opts["learner_kwargs"] = learner_kwargs
        levels[level] = opts
    if reference == "shiro-code" and not any(opts.get("shiro_code") for opts in levels.values()):
        raise ValueError(
            "reference='shiro-code' (+code) runs the SAC levels as SHIRO's code does, and neither level is SAC "
            f"(high {levels['high']['kind']}, low {levels['low']['kind']}); give one a SAC learner or use reference='paper'"
        )
    return levels


def changed_level_keywords(given: dict[str, Any], saved: dict[str, dict[str, Any]]) -> list[tuple[str, Any, Any]]:
    """The per-level keywords of ``given`` (``LEVEL_KEYWORDS``, None: not given) whose values differ from the
    ``resolve_levels`` result ``saved``, as ``(keyword, saved value, given value)``: what ``load`` must refuse,
    since a level's kind and settings are built into its saved networks and optimisers. Values compare by what
    they mean (``"auto"`` is ``"auto_1.0"``, ``1`` is ``1.0``, a tuple its list); a kind's option given for a
    level of the other family counts as changed (saved value None)."""
    changed = []
    for key, value in given.items():
        if value is None:
            continue
        level, option = key.split("_", 1)
        opts = saved[level]
        if option == "learner":
            same = value == opts["kind"]
            was = opts["kind"]
        elif option == "learner_kwargs":
            was = opts.get("learner_kwargs", {})
            same = _plain(value) == _plain(was)
        elif option not in opts:
            was, same = _NoneFor(opts["kind"]), False
        else:
            was = opts[option]
            same = _same_option(option, key, value, was)
        if not same:
            changed.append((key, was, value))
    return changed


class _NoneFor:
    """The saved value of an option a level's kind does not have, shown as such in ``load``'s refusal."""

    def __init__(self, kind: str) -> None:
        self.kind = kind

    def __repr__(self) -> str:
        return f"none, a {LEARNERS[self.kind].title} level"


def _plain(value: Any) -> Any:
    """A value as the model file's JSON holds it (tuples as lists), so that a given value compares with a saved one."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _same_option(option: str, key: str, given: Any, saved: Any) -> bool:
    if option == "ent_coef":
        return parse_ent_coef(given, key) == parse_ent_coef(saved, key)
    if option == "target_entropy":
        check_target_entropy(given, key)
        return given == saved if "auto" in (given, saved) else float(given) == float(saved)
    return check_float(key, given, 0.0) == float(saved)


def _checked_learner_kwargs(level: str, kind: str, kwargs: Any, shiro_code: bool = False) -> dict[str, Any]:
    """``{level}_learner_kwargs`` as a dict of the kind's own ``options`` (the hierarchy sets the others;
    ``shiro_code``: a SAC level run as SHIRO's code runs it, whose rule the hierarchy sets too)."""
    if not isinstance(kwargs, dict):
        raise ValueError(f"{level}_learner_kwargs must be a dict of learner options, got {kwargs!r}")
    cls = LEARNERS[kind]
    for key in kwargs:
        if shiro_code and key in hierarchy_fields(kind, shiro_code) and key not in hierarchy_fields(kind):
            raise ValueError(
                f"{level}_learner_kwargs sets {key!r}, which reference='shiro-code' sets for a SAC level "
                "(its policy delay is the hierarchy's policy_delay); use reference='paper' to choose it yourself"
            )
        if key == "n_critics":  # the one option every kind has, also a policy_kwargs entry: named here
            check_int(f"{level}_learner_kwargs' n_critics", kwargs[key])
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
    """``(actor layers, critic layers)`` from a list (both) or SB3's ``dict(pi=[...], qf=[...])``; anything else (an
    int, a string, a bool or non-positive width) is refused naming ``name`` and the expected form."""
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
        listed = isinstance(value, Sequence) and not isinstance(value, (str, bytes))
        listed = listed or (isinstance(value, np.ndarray) and value.ndim == 1)
        widths = listed and all(
            isinstance(w, (int, np.integer)) and not isinstance(w, (bool, np.bool_)) and w > 0 for w in value
        )
        if not widths:
            where, form = (f"[{part!r}]", "") if isinstance(net_arch, dict) else ("", " or dict(pi=[...], qf=[...])")
            raise ValueError(f"{name}{where} must be a list of positive layer widths{form}, e.g. [64, 64], got {value!r}")
        layers.append([int(w) for w in value])
    return layers[0], layers[1]


def level_spec(level: str, options: dict[str, Any], hierarchy: dict[str, Any], arch_name: str, arch: NetArch) -> LevelSpec:
    """The ``LevelSpec`` of ``level``: its ``resolve_levels`` entry ``options`` (kind, temperature or noise,
    ``learner_kwargs``, ``shiro_code``: ``SHIRO_CODE_SAC`` and, for a list ``arch`` of the paper's (300, 300),
    ``SHIRO_CODE_ACTOR`` actors; a ``pi``/``qf`` dict's ``pi`` is an explicit actor size and stays) over the
    fields the hierarchy sets for that kind (``hierarchy_fields``), taken from ``hierarchy`` (shared settings,
    sizes, half-range, activation, critics; absent ones keep the spec's defaults), with the nets ``arch`` (a list
    or a ``pi``/``qf`` dict, called ``arch_name`` in errors).
    A ``pi``/``qf`` dict and a CrossQ ``critic_net_arch`` that would both size the critics are refused."""
    kind, shiro_code = options["kind"], bool(options.get("shiro_code"))
    learner_kwargs = options.get("learner_kwargs", {})
    if isinstance(arch, dict) and learner_kwargs.get("critic_net_arch") is not None:
        raise ValueError(
            f"the {level} level's critics are sized twice: by {arch_name}['qf'] and by {level}_learner_kwargs' "
            "critic_net_arch; give one of them"
        )
    actor_layers, critic_layers = split_net_arch(arch, arch_name)
    if shiro_code and not isinstance(arch, dict) and tuple(actor_layers) == DEFAULT_NET_ARCH:
        actor_layers = list(SHIRO_CODE_ACTOR)  # the paper's size becomes that code's; other sizes, and a `pi`, stay
    given = {
        **hierarchy,
        **{k: v for k, v in options.items() if k not in ("kind", "learner_kwargs", "shiro_code")},
        **(SHIRO_CODE_SAC if shiro_code else {}),
        "net_arch": critic_layers,
        "actor_net_arch": actor_layers,
    }
    values = {name: given[name] for name in hierarchy_fields(kind, shiro_code) if name in given}
    return LevelSpec(kind=kind, **{**values, **learner_kwargs})
