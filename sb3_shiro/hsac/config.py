"""A hierarchy's settings, each in one place: the variant grammar, one field per level setting, the two levels'
``LevelSpec``s, and what a saved model must match on ``load``.

* ``parse_variant`` reads ``PRESET[+high=KIND][+low=KIND][+code]`` for Python (``HierarchicalSAC(variant=...)``),
  the command line, the zoo and ``ablate`` alike.
* ``SETTINGS`` holds each setting of the levels' learners once (``LevelSetting``: its keyword, the ``LevelSpec``
  field it sets, its default, its check, the level kinds it applies to, its help); the command line's flags, a run's
  ``config.json`` and the zoo's sampler read it.
* ``HierarchyConfig`` is one hierarchy's: its preset, ``reference``, each level's options (what a model saves as
  ``level_options``) and the values of the shared settings. ``from_keywords`` merges the preset with the keywords
  given, checks them and refuses a value that no level would read, naming the setting, the level and the kinds it
  applies to; ``level_spec`` builds a level's ``LevelSpec``; ``load_changes`` says which of ``load``'s keywords
  would change the saved model, and ``same_variant`` whether a saved model is the variant a name asks for.

A keyword reaches its learner in four stops under one name (``low_ent_coef``: the keyword, the config's level
options, the ``LevelSpec`` field ``ent_coef``, the learner).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_shiro.common.checks import check_int
from sb3_shiro.hsac.levels import (
    CODE_MODIFIER,
    DEFAULT_NET_ARCH,
    FLAT_BASELINES,
    REFERENCES,
    SHIRO_CODE_ACTOR,
    SHIRO_CODE_SAC,
    VARIANTS,
)
from sb3_shiro.learners import LEARNER_KINDS, LEARNERS, SAC_FAMILY, TD3_FAMILY, LevelSpec, TD3Learner
from sb3_shiro.learners.base import CRITIC_LOSSES
from sb3_shiro.learners.spec import check_kl_options, check_setting, parse_ent_coef

LEVELS = ("high", "low")
#: The kinds with a Polyak-averaged target critic, which ``tau`` moves (CrossQ has none).
TARGET_KINDS = tuple(kind for kind, cls in LEARNERS.items() if cls.has_target_critic)
#: Where a level's settings come from besides ``SETTINGS``: its learner kind and its learner's own options.
LEARNER_KEYWORDS = tuple(f"{level}_{name}" for level in LEVELS for name in ("learner", "learner_kwargs"))


def _learned(options: Mapping[str, Any], shared: Mapping[str, Any]) -> bool:
    """Whether a SAC-family level's temperature is learned (``"auto"`` or ``"auto_<init>"``)."""
    return parse_ent_coef(options.get("ent_coef", LevelSpec.ent_coef))[1]


def _ent_coef_text(text: str) -> float | str:
    """A temperature from the command line: a number, or ``auto`` / ``auto_<init>`` kept as text."""
    return text if text.startswith("auto") else float(text)


def _auto_or_float(text: str) -> float | str:
    return text if text == "auto" else float(text)


@dataclass(frozen=True)
class LevelSetting:
    """One setting of the levels' learners.

    :param field: the ``LevelSpec`` field it sets, and its keyword's name: ``high_<field>`` and ``low_<field>``
        (``per_level``), ``low_<field>`` (a setting of the low level only) or ``<field>`` (one for both levels)
    :param kinds: the learner kinds whose spec takes it
    :param default: its value where not given (None: the variant's, else the ``LevelSpec``'s)
    :param help: what it sets (the command line adds the kinds that take it and the default)
    :param per_level: one keyword per level, or one for both
    :param levels: the levels it sets
    :param shiro_code_sac: a SAC level run as SHIRO's code runs it (``reference="shiro-code"``) takes it too
    :param needs: what a level of those kinds must also have to read it, and its words (None: nothing)
    :param metavar: the command line's name of its value
    :param parse: the command line's text to value (the check follows)
    :param expects: what ``parse`` takes, in words
    :param choices: the names it takes, where it takes a few
    """

    field: str
    kinds: tuple[str, ...]
    default: Any
    help: str
    per_level: bool = False
    levels: tuple[str, ...] = LEVELS
    shiro_code_sac: bool = False
    needs: tuple[Callable[[Mapping[str, Any], Mapping[str, Any]], bool], str] | None = None
    metavar: str = "X"
    parse: Callable[[str], Any] = float
    expects: str = "a number"
    choices: tuple[str, ...] | None = None

    def keyword(self, level: str) -> str:
        """The keyword that sets it for ``level``."""
        return f"{level}_{self.field}" if self.per_level or self.levels != LEVELS else self.field

    @property
    def keywords(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.keyword(level) for level in self.levels))

    def takes(self, options: Mapping[str, Any]) -> bool:
        """Whether the spec of a level with these options (``kind``, ``shiro_code``) takes it."""
        return options["kind"] in self.kinds or (self.shiro_code_sac and bool(options.get("shiro_code")))

    def reads(self, options: Mapping[str, Any], shared: Mapping[str, Any]) -> bool:
        """Whether such a level's learner reads it: it takes it, and meets ``needs``."""
        return self.takes(options) and (self.needs is None or self.needs[0](options, shared))

    def check(self, keyword: str, value: Any) -> Any:
        """``value`` checked as the ``LevelSpec`` checks its field (``choices``: one of them), naming ``keyword``."""
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"{keyword} {value!r} unknown; choose one of {self.choices}")
        # the KL settings have no check of their own there (returned as given): check_kl_options checks them together
        return check_setting(self.field, value, keyword)

    @property
    def applies_to(self) -> str:
        """The levels that read it, in words (``"a SAC level (SAC, CrossQ or TQC) with a learned temperature"``)."""
        return self.kinds_text if self.needs is None else f"{self.kinds_text} {self.needs[1]}"

    @property
    def kinds_text(self) -> str:
        """The levels whose spec takes it, in words (``"a TD3 level"``)."""
        if self.levels != LEVELS:
            text = "the low level"
        elif tuple(self.kinds) == SAC_FAMILY:
            text = "a SAC level (SAC, CrossQ or TQC)"
        elif tuple(self.kinds) == TD3_FAMILY:
            text = "a TD3 level"
        else:
            *others, last = [LEARNERS[kind].title for kind in self.kinds]
            text = f"a {', '.join(others)} or {last} level" if others else f"a {last} level"
        if self.shiro_code_sac:
            text += ", or a SAC level with reference='shiro-code' (+code)"
        return text


_LEARNED = (_learned, "with a learned temperature")
#: Each setting of the levels' learners, once.
SETTINGS: tuple[LevelSetting, ...] = (
    LevelSetting(
        "ent_coef",
        SAC_FAMILY,
        None,
        "the level's temperature: a number (constant), 'auto' or 'auto_<init>' (learned from init; default: the "
        "variant's, else 'auto')",
        per_level=True,
        metavar="ALPHA",
        parse=_ent_coef_text,
        expects="a number, 'auto' or 'auto_<init>'",
    ),
    LevelSetting(
        "target_entropy",
        SAC_FAMILY,
        None,
        "the level's target entropy of a learned temperature ('auto': minus its action dimension; default auto)",
        per_level=True,
        needs=_LEARNED,
        metavar="H",
        parse=_auto_or_float,
        expects="a number or 'auto'",
    ),
    LevelSetting(
        "noise_std",
        TD3_FAMILY,
        None,
        f"the level's exploration noise std, in its own units (default {LevelSpec.noise_std})",
        per_level=True,
        metavar="STD",
    ),
    LevelSetting(
        "ent_coef_learning_rate",
        SAC_FAMILY,
        LevelSpec.ent_coef_learning_rate,
        "Adam's learning rate of learned temperatures (on log alpha)",
        needs=_LEARNED,
        metavar="LR",
    ),
    LevelSetting("tau", TARGET_KINDS, LevelSpec.tau, "Polyak coefficient of the target networks"),
    LevelSetting(
        "target_policy_noise",
        TD3_FAMILY,
        LevelSpec.target_policy_noise,
        "target smoothing noise std, in the level's own units",
        metavar="STD",
    ),
    LevelSetting(
        "target_noise_clip",
        TD3_FAMILY,
        LevelSpec.target_noise_clip,
        "target smoothing noise clip, in the level's own units",
        metavar="C",
    ),
    LevelSetting(
        "policy_delay",
        TD3_FAMILY,
        TD3Learner.policy_delay,
        "critic updates per actor (and target, and temperature) update",
        shiro_code_sac=True,
        metavar="N",
        parse=int,
        expects="an integer",
    ),
    LevelSetting(
        "critic_loss",
        ("sac", "td3"),
        CRITIC_LOSSES[0],
        "the critics' loss: huber (HIRO's and SHIRO's code) or mse (SB3's)",
        parse=str,
        choices=CRITIC_LOSSES,
    ),
    LevelSetting(
        "kl_coef",
        LEARNER_KINDS,
        LevelSpec.kl_coef,
        "soft KL constraint: each actor step minimises its loss plus C * KL(pi_new || pi_old) (0: off)",
        levels=("low",),
        metavar="C",
    ),
    LevelSetting(
        "kl_target",
        LEARNER_KINDS,
        LevelSpec.kl_target,
        "hard KL constraint: a learned multiplier holds the mean KL per actor update at or below EPS (default: off)",
        levels=("low",),
        metavar="EPS",
    ),
    LevelSetting(
        "kl_multiplier_lr",
        LEARNER_KINDS,
        LevelSpec.kl_multiplier_lr,
        "Adam's learning rate of the hard KL constraint's multiplier (on its log)",
        levels=("low",),
        needs=(lambda options, shared: shared.get("low_kl_target") is not None, "under low_kl_target"),
        metavar="LR",
    ),
)
#: The setting of each keyword.
SETTING_OF: dict[str, LevelSetting] = {keyword: s for s in SETTINGS for keyword in s.keywords}
#: The settings with one keyword per level (a level's options hold them).
PER_LEVEL_SETTINGS = tuple(s for s in SETTINGS if s.per_level)
#: The per-level keywords (a kind, its learner's options, its own settings) that override the variant's preset.
LEVEL_KEYWORDS = (*LEARNER_KEYWORDS, *(k for s in PER_LEVEL_SETTINGS for k in s.keywords))
#: The keywords of the settings shared by both levels, or of the low level only: a model keeps them as attributes.
SHARED_KEYWORDS = tuple(k for s in SETTINGS if not s.per_level for k in s.keywords)
#: Each setting's default, by keyword (``HierarchicalSAC``'s signature gives the same: a test holds them equal).
DEFAULTS: dict[str, Any] = {k: s.default for k, s in SETTING_OF.items()}


# ------------------------------------------------------------------------------------------------
# the variant grammar
#: The level modifiers of a variant's name (``high=sac``), each with the level and the learner kind it sets.
LEVEL_MODIFIERS = {f"{level}={kind}": (level, kind) for level in LEVELS for kind in LEARNER_KINDS}


def split_variant(name: str) -> tuple[str, dict[str, str]]:
    """``PRESET[+high=KIND][+low=KIND][+code]`` -> (preset or flat baseline, the keywords its modifiers set:
    ``high_learner`` / ``low_learner`` = KIND, ``reference="shiro-code"`` for ``+code``); the grammar alone is
    checked (``parse_variant`` checks the hierarchy it names too)."""
    if not isinstance(name, str):
        raise ValueError(f"variant must be a name, got {name!r}")
    preset, *modifiers = name.split("+")
    if preset not in VARIANTS and not (preset in FLAT_BASELINES and not modifiers):
        raise ValueError(
            f"unknown variant {name!r}; a hierarchy is one of the presets {sorted(VARIANTS)}, optionally followed by "
            f"+high=KIND and/or +low=KIND (KIND: {', '.join(LEARNER_KINDS)}) and/or +{CODE_MODIFIER} (SHIRO's code); "
            f"the command line and ablate also train the flat baselines {list(FLAT_BASELINES)}, with no modifier"
        )
    keywords: dict[str, str] = {}
    for item in modifiers:
        if item == CODE_MODIFIER:
            if "reference" in keywords:
                raise ValueError(f"variant {name!r} gives +{CODE_MODIFIER} twice")
            keywords["reference"] = "shiro-code"
            continue
        if item not in LEVEL_MODIFIERS:
            raise ValueError(
                f"variant {name!r}: {item!r} is not high=KIND or low=KIND with KIND one of {LEARNER_KINDS}, "
                f"nor +{CODE_MODIFIER}"
            )
        level, kind = LEVEL_MODIFIERS[item]
        if f"{level}_learner" in keywords:
            raise ValueError(f"variant {name!r} sets the {level} level twice")
        keywords[f"{level}_learner"] = kind
    return preset, keywords


def parse_variant(name: str) -> tuple[str, dict[str, str]]:
    """``split_variant``, with the hierarchy the name describes checked as the model checks it (``+code`` needs a
    SAC level); ``ValueError`` names what is wrong. A flat baseline has no keywords."""
    preset, keywords = split_variant(name)
    if preset in VARIANTS:
        try:
            HierarchyConfig.from_keywords(name)
        except ValueError as err:
            raise ValueError(f"variant {name!r}: {err}") from None
    return preset, keywords


# ------------------------------------------------------------------------------------------------
# one hierarchy's settings
def _different(value: Any, default: Any) -> bool:
    """Whether a given value differs from a setting's default (numbers by value, to float32's precision: a YAML or
    numpy float32 of the default is the default)."""
    if any(v is None or isinstance(v, str) for v in (value, default)):
        return value != default
    return not np.allclose(np.float64(value), np.float64(default), rtol=1e-6, atol=0)


def _describe(level: str, options: Mapping[str, Any]) -> str:
    """``"the high level is SAC (temperature learned from 1.0)"``: a level's kind in words, for refusals."""
    cls = LEARNERS[options["kind"]]
    what = cls.title + (" run as SHIRO's code" if options.get("shiro_code") else "")
    if cls.family == "sac":
        start, learned = parse_ent_coef(options["ent_coef"])
        what += f" (temperature {'learned from' if learned else 'constant at'} {float(start)!r})"
    return f"the {level} level is {what}"


@dataclass(frozen=True)
class HierarchyConfig:
    """One hierarchy's settings: its ``preset``, ``reference``, each level's options (``levels``: kind, temperature
    or noise, ``learner_kwargs``, ``shiro_code``; what a model saves as ``level_options``) and the values of the
    shared settings (``shared``, by keyword: ``tau``, ``policy_delay``, ``low_kl_coef``, ...)."""

    preset: str
    reference: str
    levels: dict[str, dict[str, Any]]
    shared: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_keywords(
        cls, variant: str, reference: str | None = None, keywords: Mapping[str, Any] | None = None
    ) -> HierarchyConfig:
        """The settings of ``HierarchicalSAC(variant=..., reference=..., **keywords)``: the variant's preset and
        modifiers, overridden by the per-level keywords (``LEVEL_KEYWORDS``; None: the preset's), and the shared
        settings (``SHARED_KEYWORDS``; absent: their defaults), each checked; a value that no level reads is
        refused (a shared one where it differs from its default)."""
        keywords = dict(keywords or {})
        unknown = sorted(set(keywords) - set(LEVEL_KEYWORDS) - set(SHARED_KEYWORDS))
        if unknown:
            raise ValueError(
                f"not settings of a hierarchy's levels: {unknown}; they are {(*LEVEL_KEYWORDS, *SHARED_KEYWORDS)}"
            )
        preset, implied = split_variant(variant)
        if preset not in VARIANTS:
            raise ValueError(
                f"variant {variant!r} is a flat baseline, not a hierarchy: the command line trains it (train --variant "
                f"{variant}), or use SB3's / sb3-contrib's own class; a HierarchicalSAC preset is one of {sorted(VARIANTS)}"
            )
        given = {**keywords, "reference": reference}
        for key, value in implied.items():
            if given.get(key) is not None and given[key] != value:
                raise ValueError(f"variant {variant!r} sets {key}={value!r}, and {key}={given[key]!r} is given too")
        reference = implied.get("reference", reference if reference is not None else REFERENCES[0])
        if reference not in REFERENCES:
            raise ValueError(f"reference {reference!r} unknown; choose one of {REFERENCES}")
        explicit = {k: implied.get(k, keywords.get(k)) for k in LEVEL_KEYWORDS}
        shared = {k: SETTING_OF[k].check(k, keywords.get(k, DEFAULTS[k])) for k in SHARED_KEYWORDS}
        config = cls(preset, reference, _resolve_levels(preset, explicit, reference), _checked_kl(shared))
        config.refuse_unread({k: v for k, v in keywords.items() if k in SETTING_OF})
        return config

    @classmethod
    def from_saved(cls, variant: str, reference: str, levels: dict[str, dict[str, Any]], shared: Mapping[str, Any]):
        """The settings of a model from its attributes (``variant``, ``reference``, ``level_options`` and the shared
        settings, ``load``'s keywords set over the saved ones), the shared values checked."""
        checked = {k: SETTING_OF[k].check(k, shared.get(k, DEFAULTS[k])) for k in SHARED_KEYWORDS}
        return cls(split_variant(variant)[0], reference, levels, _checked_kl(checked))

    def refuse_unread(self, given: Mapping[str, Any]) -> None:
        """Refuse the settings of ``given`` (keyword -> value) that no level of this hierarchy reads: a per-level
        one given for its level (not None), a shared one that differs from its default."""
        for keyword, value in given.items():
            setting = SETTING_OF[keyword]
            if setting.per_level or setting.levels != LEVELS:
                if value is None or (not setting.per_level and not _different(value, setting.default)):
                    continue
                level = keyword.partition("_")[0]
                options = self.levels[level]
                if not setting.takes(options):  # the kind's family: the message these refusals always had
                    raise ValueError(
                        f"{keyword} applies to {setting.kinds_text}, but the {level} level is {LEARNERS[options['kind']].title}"
                    )
                if not setting.reads(options, self.shared):
                    why = _describe(level, options) if setting.per_level else "no low_kl_target is set"
                    raise ValueError(f"{keyword}={value!r} applies to {setting.applies_to}, and {why}: it would be unused")
            elif _different(value, setting.default) and not any(setting.reads(o, self.shared) for o in self.levels.values()):
                levels = " and ".join(_describe(level, self.levels[level]) for level in LEVELS)
                raise ValueError(
                    f"{keyword}={value!r} applies to {setting.applies_to}, and {levels}: no level reads it "
                    f"(leave it at its default, {setting.default!r})"
                )

    def level_spec(
        self,
        level: str,
        sizes: Mapping[str, Any],
        common: Mapping[str, Any],
        layers: tuple[Sequence[int], Sequence[int]],
        arch_name: str,
        explicit_actor: bool = False,
    ) -> LevelSpec:
        """The ``LevelSpec`` of ``level``: its kind, temperature or noise and ``learner_kwargs``; the shared settings
        its kind takes; SHIRO's code's SAC rule (``SHIRO_CODE_SAC``, and ``SHIRO_CODE_ACTOR`` actors in place of the
        paper's (300, 300) unless ``explicit_actor``: a ``pi``/``qf`` dict's ``pi`` stays); ``sizes`` (``obs_dim``,
        ``action_dim``, ``half_range``: a TD3 level's), ``common`` (what every level takes: ``gamma``, ``actor_lr``,
        ``critic_lr``, ``activation_fn``, ``n_critics``) and the nets' (actor, critic) ``layers`` (sized by the policy
        option ``arch_name``: a ``qf`` there and a CrossQ ``critic_net_arch`` are refused together)."""
        options = self.levels[level]
        kind, shiro_code = options["kind"], bool(options.get("shiro_code"))
        learner_kwargs = options.get("learner_kwargs", {})
        if explicit_actor and learner_kwargs.get("critic_net_arch") is not None:
            raise ValueError(
                f"the {level} level's critics are sized twice: by {arch_name}['qf'] and by {level}_learner_kwargs' "
                "critic_net_arch; give one of them"
            )
        actor, critic = (list(layer) for layer in layers)
        if shiro_code and not explicit_actor and tuple(actor) == DEFAULT_NET_ARCH:
            actor = list(SHIRO_CODE_ACTOR)  # the paper's size becomes that code's; other sizes, and a `pi`, stay
        values = {**common, "obs_dim": sizes["obs_dim"], "action_dim": sizes["action_dim"]}
        if LEARNERS[kind].family == "td3":
            values["half_range"] = sizes["half_range"]
        values.update({k: v for k, v in options.items() if k not in ("kind", "learner_kwargs", "shiro_code")})
        for setting in SETTINGS:
            if not setting.per_level and level in setting.levels and setting.takes(options):
                values[setting.field] = self.shared[setting.keyword(level)]
        if shiro_code:
            values.update(SHIRO_CODE_SAC)
        return LevelSpec(kind=kind, net_arch=critic, actor_net_arch=actor, **{**values, **learner_kwargs})

    def load_changes(self, given: Mapping[str, Any], reference: Any = None) -> list[tuple[str, Any, Any]]:
        """The per-level keywords of ``given`` (None: not given) and ``reference`` whose values differ from this
        saved model's, as ``(keyword, saved, given)``: what ``load`` must refuse, the levels' kinds and settings being
        built into the saved networks and optimisers. Values compare by meaning (``"auto"`` is ``"auto_1.0"``, ``1``
        is ``1.0``, a tuple its list); an option of the other family counts as changed (saved: none)."""
        changed = [("reference", self.reference, reference)] if reference not in (None, self.reference) else []
        for key, value in given.items():
            if value is None:
                continue
            level, option = key.split("_", 1)
            options = self.levels[level]
            if option == "learner":
                was, same = options["kind"], value == options["kind"]
            elif option == "learner_kwargs":
                was = options.get("learner_kwargs", {})
                same = _plain(value) == _plain(was)
            elif option not in options:
                was, same = _NoneFor(options["kind"]), False
            else:
                was = options[option]
                same = _same_option(option, key, value, was)
            if not same:
                changed.append((key, was, value))
        return changed

    def same_variant(self, name: str, saved_name: str | None = None) -> bool:
        """Whether this saved model (whose own name was ``saved_name``) is the variant ``name`` asks for: the same
        preset, each of the name's modifiers (``+high=KIND``, ``+low=KIND``, ``+code``) holding for the model, and
        each of the saved name's in ``name`` too (a model saved by an older version under its preset's name, its
        kinds and ``reference`` in its settings, is found by the name that states them)."""
        preset, implied = split_variant(name)
        saved_preset, saved_implied = split_variant(saved_name or self.preset)
        if preset != self.preset or saved_preset != self.preset:
            return False
        actual = {f"{level}_learner": self.levels[level]["kind"] for level in LEVELS}
        actual["reference"] = self.reference
        return all(actual[key] == value for key, value in implied.items()) and all(
            implied.get(key) == value for key, value in saved_implied.items()
        )


def _checked_kl(shared: dict[str, Any]) -> dict[str, Any]:
    """The shared settings with the low level's KL constraint checked as one (its three settings go together)."""
    coef, target, rate = check_kl_options(
        shared["low_kl_coef"], shared["low_kl_target"], shared["low_kl_multiplier_lr"], "low_"
    )
    return {**shared, "low_kl_coef": coef, "low_kl_target": target, "low_kl_multiplier_lr": rate}


def _resolve_levels(preset: str, explicit: Mapping[str, Any], reference: str) -> dict[str, dict[str, Any]]:
    """Each level's options (``kind``, its per-level settings, ``learner_kwargs``, and ``shiro_code`` for a SAC level
    that ``reference="shiro-code"`` runs as SHIRO's code does): the preset overridden by the explicit per-level
    keywords (None: the preset's), checked; a per-level setting of the other family's is refused."""
    merged = {**VARIANTS[preset], **{k: v for k, v in explicit.items() if v is not None}}
    levels: dict[str, dict[str, Any]] = {}
    for level in LEVELS:
        kind = merged[f"{level}_learner"]
        if kind not in LEARNER_KINDS:  # a tuple: an unhashable value is refused by name too
            raise ValueError(f"{level}_learner {kind!r} unknown; choose one of {LEARNER_KINDS}")
        options: dict[str, Any] = {"kind": kind}
        for setting in PER_LEVEL_SETTINGS:
            keyword = setting.keyword(level)
            if not setting.takes(options):
                if explicit.get(keyword) is not None:
                    raise ValueError(
                        f"{keyword} applies to {setting.kinds_text}, but the {level} level is {LEARNERS[kind].title}"
                    )
                continue
            value = merged.get(keyword)
            options[setting.field] = setting.check(keyword, getattr(LevelSpec, setting.field) if value is None else value)
        shiro_code = reference == "shiro-code" and kind == "sac"
        if shiro_code:
            options["shiro_code"] = True
        if merged.get(f"{level}_learner_kwargs") is not None:
            learner_kwargs = _checked_learner_kwargs(level, kind, merged[f"{level}_learner_kwargs"], shiro_code)
            if learner_kwargs:
                options["learner_kwargs"] = learner_kwargs
        levels[level] = options
    if reference == "shiro-code" and not any(options.get("shiro_code") for options in levels.values()):
        raise ValueError(
            "reference='shiro-code' (+code) runs the SAC levels as SHIRO's code does, and neither level is SAC "
            f"(high {levels['high']['kind']}, low {levels['low']['kind']}); give one a SAC learner or use reference='paper'"
        )
    return levels


def hierarchy_fields(kind: str, shiro_code: bool = False) -> tuple[str, ...]:
    """The ``LevelSpec`` fields that a hierarchy sets for a level of ``kind`` from its own keywords and the spaces:
    ``{level}_learner_kwargs`` may set only the kind's ``options`` among them."""
    options = {"kind": kind, "shiro_code": shiro_code}
    names = ["obs_dim", "action_dim", "net_arch", "actor_net_arch", "gamma", "actor_lr", "critic_lr", "activation_fn"]
    names += [s.field for s in SETTINGS if s.takes(options)]
    if LEARNERS[kind].family == "td3":
        names.append("half_range")
    if shiro_code:
        names += list(SHIRO_CODE_SAC)
    return tuple(names)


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
    """Whether a per-level setting given to ``load`` means the saved one (checked first, naming ``key``)."""
    if option == "ent_coef":
        return parse_ent_coef(given, key) == parse_ent_coef(saved, key)
    given = SETTING_OF[key].check(key, given)  # a float, or a target entropy's "auto"
    if "auto" in (given, saved):
        return given == saved
    return given == float(saved)
