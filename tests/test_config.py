"""The settings table, the variant grammar and ``HierarchyConfig`` (``sb3_shiro.hsac.config``), called directly: the
names a variant takes and refuses, the levels' options a preset and the keywords make, the refusals of a value no
level reads (each message whole), the ``LevelSpec`` a level gets, what ``load`` counts as a change, and which saved
model a variant's name finds. No model is built: each test takes milliseconds."""

from __future__ import annotations

import re

import numpy as np
import pytest
from torch import nn

from sb3_shiro.hsac.config import (
    DEFAULTS,
    LEVEL_KEYWORDS,
    SETTING_OF,
    SETTINGS,
    SHARED_KEYWORDS,
    HierarchyConfig,
    LevelSetting,
    _auto_or_float,
    _checked_kl,
    _checked_learner_kwargs,
    _describe,
    _different,
    _ent_coef_text,
    _learned,
    _NoneFor,
    _plain,
    hierarchy_fields,
    parse_variant,
    split_variant,
)
from sb3_shiro.learners import LevelSpec

KINDS = ("sac", "td3", "crossq", "tqc")
KINDS_TEXT = "('sac', 'td3', 'crossq', 'tqc')"
PRESETS = ["hiro", "shiro-bl", "shiro-bl-learned", "shiro-hl", "shiro-hl-learned", "shiro-ll", "shiro-ll-learned"]
#: the shared settings' defaults, written out (the table takes them from ``LevelSpec`` and the TD3 learner)
SHARED_DEFAULTS = {
    "ent_coef_learning_rate": 3e-05,
    "tau": 0.005,
    "target_policy_noise": 0.2,
    "target_noise_clip": 0.5,
    "policy_delay": 2,
    "critic_loss": "huber",
    "low_kl_coef": 0.0,
    "low_kl_target": None,
    "low_kl_multiplier_lr": 0.01,
}
SAC_TEXT = "a SAC level (SAC, CrossQ or TQC)"
#: each level's options when none is given: a SAC-family level's temperature and target entropy, a TD3 level's noise
TD3 = {"kind": "td3", "noise_std": 1.0}


def sac(ent_coef="auto", kind="sac", **more):
    return {"kind": kind, "ent_coef": ent_coef, "target_entropy": "auto", **more}


def refused(message: str, error: type[Exception] = ValueError):
    return pytest.raises(error, match=f"^{re.escape(message)}$")


def config(variant: str = "hiro", reference: str | None = None, **keywords) -> HierarchyConfig:
    return HierarchyConfig.from_keywords(variant, reference, keywords)


# ------------------------------------------------------------------------------------------------
# the variant grammar
def test_a_preset_and_a_flat_baseline_have_no_keywords():
    for name in [*PRESETS, "sac", "tqc", "crossq"]:
        assert split_variant(name) == (name, {})
        assert parse_variant(name) == (name, {})


@pytest.mark.parametrize("level", ["high", "low"])
@pytest.mark.parametrize("kind", KINDS)
def test_each_level_modifier_sets_that_levels_learner(level, kind):
    assert split_variant(f"shiro-bl+{level}={kind}") == ("shiro-bl", {f"{level}_learner": kind})


def test_modifiers_combine_in_any_order():
    everything = {"high_learner": "crossq", "low_learner": "sac", "reference": "shiro-code"}
    assert split_variant("hiro+high=crossq+low=sac+code") == ("hiro", everything)
    assert split_variant("hiro+code+low=sac+high=crossq") == ("hiro", everything)
    assert parse_variant("shiro-bl+code") == ("shiro-bl", {"reference": "shiro-code"})
    assert parse_variant("hiro+low=tqc+high=sac") == ("hiro", {"low_learner": "tqc", "high_learner": "sac"})


@pytest.mark.parametrize("name", [None, 3, ["hiro"], b"hiro"])
def test_a_variant_must_be_a_name(name):
    with refused(f"variant must be a name, got {name!r}"):
        split_variant(name)
    with refused(f"variant must be a name, got {name!r}"):
        parse_variant(name)


UNKNOWN = (
    "unknown variant {!r}; a hierarchy is one of the presets ['hiro', 'shiro-bl', 'shiro-bl-learned', 'shiro-hl', "
    "'shiro-hl-learned', 'shiro-ll', 'shiro-ll-learned'], optionally followed by +high=KIND and/or +low=KIND "
    "(KIND: sac, td3, crossq, tqc) and/or +code (SHIRO's code); the command line and ablate also train the flat "
    "baselines ['sac', 'tqc', 'crossq'], with no modifier"
)


@pytest.mark.parametrize("name", ["nope", "", "HIRO", "hiro-", "+code", "sac+code", "tqc+high=td3", "crossq+low=sac"])
def test_an_unknown_preset_or_a_flat_baseline_with_modifiers_is_refused(name):
    with refused(UNKNOWN.format(name)):
        split_variant(name)


@pytest.mark.parametrize(
    "item", ["high", "high=", "=sac", "mid=sac", "high=ppo", "high:sac", "", "Code", "codes", "low=SAC", "high=sac=td3"]
)
def test_a_modifier_that_is_not_level_equals_kind_nor_code_is_refused(item):
    name = f"hiro+{item}"
    with refused(f"variant {name!r}: {item!r} is not high=KIND or low=KIND with KIND one of {KINDS_TEXT}, nor +code"):
        split_variant(name)


@pytest.mark.parametrize(
    "name, twice",
    [
        ("hiro+code+code", "gives +code twice"),
        ("hiro+code+high=sac+code", "gives +code twice"),
        ("hiro+high=sac+high=td3", "sets the high level twice"),
        ("hiro+low=sac+low=sac", "sets the low level twice"),
        ("hiro+low=tqc+high=sac+low=td3", "sets the low level twice"),
    ],
)
def test_a_modifier_given_twice_is_refused(name, twice):
    with refused(f"variant {name!r} {twice}"):
        split_variant(name)


def test_parse_variant_checks_the_hierarchy_a_name_describes():
    message = (
        "reference='shiro-code' (+code) runs the SAC levels as SHIRO's code does, and neither level is SAC "
        "(high td3, low td3); give one a SAC learner or use reference='paper'"
    )
    assert split_variant("hiro+code") == ("hiro", {"reference": "shiro-code"}), "the grammar alone takes it"
    with refused(f"variant 'hiro+code': {message}"):
        parse_variant("hiro+code")
    # a preset's temperature of a level the name gives a TD3 learner is the preset's, not a refusal
    assert parse_variant("shiro-hl+high=td3") == ("shiro-hl", {"high_learner": "td3"})


# ------------------------------------------------------------------------------------------------
# from_keywords: the preset, the modifiers and the keywords
PRESET_LEVELS = {
    "hiro": (TD3, TD3),
    "shiro-hl": (sac(1.0), TD3),
    "shiro-hl-learned": (sac("auto_1.0"), TD3),
    "shiro-ll": (TD3, sac(0.1)),
    "shiro-ll-learned": (TD3, sac("auto_0.1")),
    "shiro-bl": (sac(1.0), sac(0.1)),
    "shiro-bl-learned": (sac("auto_1.0"), sac("auto_0.1")),
}


@pytest.mark.parametrize("preset", PRESETS)
def test_each_presets_levels_and_the_shared_defaults(preset):
    high, low = PRESET_LEVELS[preset]
    assert config(preset) == HierarchyConfig(preset, "paper", {"high": high, "low": low}, SHARED_DEFAULTS)
    assert HierarchyConfig.from_keywords(preset) == config(preset), "no reference, no keywords: the defaults"
    assert {k: DEFAULTS[k] for k in SHARED_KEYWORDS} == SHARED_DEFAULTS


def test_per_level_keywords_override_the_preset_and_none_keeps_it():
    c = config(
        "shiro-bl",
        high_ent_coef=None,
        low_ent_coef="auto",
        low_target_entropy=-3,
        high_learner_kwargs={"n_critics": 3},
        low_learner_kwargs={},
        high_learner=None,
    )
    assert c.levels == {
        "high": sac(1.0, learner_kwargs={"n_critics": 3}),
        "low": {"kind": "sac", "ent_coef": "auto", "target_entropy": -3.0},
    }
    assert type(c.levels["low"]["target_entropy"]) is float
    assert config("hiro", low_noise_std=0.3, high_noise_std=2).levels == {
        "high": {"kind": "td3", "noise_std": 2.0},
        "low": {"kind": "td3", "noise_std": 0.3},
    }


def test_a_learner_keyword_or_modifier_changes_the_kind_and_the_kinds_own_defaults_apply():
    # the preset's high temperature goes with the level to TQC; the low level's SAC takes LevelSpec's defaults
    expected = {"high": sac(1.0, kind="tqc"), "low": sac()}
    assert config("shiro-hl", high_learner="tqc", low_learner="sac").levels == expected
    assert config("shiro-hl+high=tqc+low=sac").levels == expected
    assert config("shiro-hl+high=tqc", low_learner="sac").levels == expected
    # a TD3 level keeps no temperature of the preset's
    assert config("shiro-bl", high_learner="td3").levels == {"high": TD3, "low": sac(0.1)}
    assert config("hiro", low_learner="crossq").levels == {"high": TD3, "low": sac(kind="crossq")}


def test_unknown_keywords_are_refused_by_name():
    everything = (*LEVEL_KEYWORDS, *SHARED_KEYWORDS)
    with refused(f"not settings of a hierarchy's levels: ['alpha', 'gamma']; they are {everything}"):
        config("hiro", gamma=0.9, tau=0.01, alpha=1.0)
    assert everything == (
        "high_learner",
        "high_learner_kwargs",
        "low_learner",
        "low_learner_kwargs",
        "high_ent_coef",
        "low_ent_coef",
        "high_target_entropy",
        "low_target_entropy",
        "high_noise_std",
        "low_noise_std",
        "ent_coef_learning_rate",
        "tau",
        "target_policy_noise",
        "target_noise_clip",
        "policy_delay",
        "critic_loss",
        "low_kl_coef",
        "low_kl_target",
        "low_kl_multiplier_lr",
    )


@pytest.mark.parametrize("name", ["sac", "tqc", "crossq"])
def test_a_flat_baseline_is_not_a_hierarchy(name):
    with refused(
        f"variant {name!r} is a flat baseline, not a hierarchy: the command line trains it (train --variant {name}), "
        f"or use SB3's / sb3-contrib's own class; a HierarchicalSAC preset is one of {PRESETS}"
    ):
        config(name)


def test_a_keyword_the_name_implies_may_be_given_alike_but_not_otherwise():
    assert config("hiro+high=sac", high_learner="sac").levels["high"] == sac()
    assert config("hiro+high=sac", high_learner=None).levels["high"] == sac()
    assert config("hiro+low=sac+code", "shiro-code").reference == "shiro-code"
    with refused("variant 'hiro+high=sac' sets high_learner='sac', and high_learner='td3' is given too"):
        config("hiro+high=sac", high_learner="td3")
    with refused("variant 'hiro+low=tqc' sets low_learner='tqc', and low_learner='crossq' is given too"):
        config("hiro+low=tqc", low_learner="crossq")
    with refused("variant 'hiro+low=sac+code' sets reference='shiro-code', and reference='paper' is given too"):
        config("hiro+low=sac+code", "paper")


def test_the_reference_defaults_to_the_paper_and_an_unknown_one_is_refused():
    assert config("shiro-hl").reference == "paper"
    assert config("shiro-hl", "paper").reference == "paper"
    assert config("shiro-hl", "shiro-code").reference == "shiro-code"
    assert config("shiro-hl+code").reference == "shiro-code"
    for reference in ("code", "Paper", ""):
        with refused(f"reference {reference!r} unknown; choose one of ('paper', 'shiro-code')"):
            config("shiro-hl", reference)


def test_an_unknown_learner_is_refused_by_name():
    with refused(f"high_learner 'ppo' unknown; choose one of {KINDS_TEXT}"):
        config("hiro", high_learner="ppo")
    with refused(f"high_learner ['sac'] unknown; choose one of {KINDS_TEXT}"):
        config("hiro", high_learner=["sac"])
    with refused(f"low_learner 'SAC' unknown; choose one of {KINDS_TEXT}"):
        config("shiro-hl", low_learner="SAC")


def test_shared_settings_are_checked_and_kept_by_keyword():
    c = config("shiro-hl-learned", tau=1, policy_delay=None, ent_coef_learning_rate=1e-4, critic_loss="mse")
    assert c.shared == {
        **SHARED_DEFAULTS,
        "tau": 1.0,
        "policy_delay": None,
        "ent_coef_learning_rate": 1e-4,
        "critic_loss": "mse",
    }
    assert type(c.shared["tau"]) is float
    assert config("hiro", policy_delay=3.0, target_noise_clip=0).shared["policy_delay"] == 3
    with refused("tau must be a finite number in (0, 1], got 0"):
        config("hiro", tau=0)
    with refused("critic_loss 'l1' unknown; choose one of ('huber', 'mse')"):
        config("hiro", critic_loss="l1")
    with refused("policy_delay must be an integer, got 1.5"):
        config("hiro", policy_delay=1.5)


def test_the_low_kl_settings_are_checked_together():
    c = config("hiro", low_kl_target=1, low_kl_multiplier_lr=0.5)
    assert (c.shared["low_kl_coef"], c.shared["low_kl_target"], c.shared["low_kl_multiplier_lr"]) == (0.0, 1.0, 0.5)
    assert type(c.shared["low_kl_target"]) is float
    assert type(config("hiro", low_kl_coef=1).shared["low_kl_coef"]) is float
    with refused(
        "low_kl_coef (0.1) and low_kl_target (0.2) are alternatives: a fixed penalty coefficient or a multiplier "
        "learned to meet the target; set one of them"
    ):
        config("hiro", low_kl_coef=0.1, low_kl_target=0.2)
    with refused("low_kl_coef must be a non-negative finite number (0: no penalty), got -1"):
        config("hiro", low_kl_coef=-1)


def test_checked_kl_keeps_the_other_settings_and_returns_floats():
    shared = {"tau": 0.5, "low_kl_coef": 1, "low_kl_target": None, "low_kl_multiplier_lr": 2}
    assert _checked_kl(shared) == {"tau": 0.5, "low_kl_coef": 1.0, "low_kl_target": None, "low_kl_multiplier_lr": 2.0}
    checked = _checked_kl({"low_kl_coef": 0, "low_kl_target": 3, "low_kl_multiplier_lr": 1})
    assert [type(v) for v in checked.values()] == [float, float, float]
    with refused("low_kl_multiplier_lr must be a positive finite number, got 0"):
        _checked_kl({"low_kl_coef": 0, "low_kl_target": None, "low_kl_multiplier_lr": 0})


def test_a_per_level_setting_of_the_other_family_is_refused():
    with refused(f"high_ent_coef applies to {SAC_TEXT}, but the high level is TD3"):
        config("hiro", high_ent_coef=0.5)
    with refused(f"low_target_entropy applies to {SAC_TEXT}, but the low level is TD3"):
        config("shiro-hl", low_target_entropy=-1)
    with refused("low_noise_std applies to a TD3 level, but the low level is SAC"):
        config("shiro-ll", low_noise_std=0.5)
    with refused("high_noise_std applies to a TD3 level, but the high level is CrossQ"):
        config("hiro", high_learner="crossq", high_noise_std=1.0)
    # named where the high level is resolved: before the low level's learner, and the KL settings, are checked
    with refused(f"high_ent_coef applies to {SAC_TEXT}, but the high level is TD3"):
        config("hiro", high_ent_coef=0.5, low_learner="ppo", low_kl_coef=-1)


def test_per_level_settings_are_checked_by_keyword():
    with refused("high_ent_coef must be a positive finite number, got 0"):
        config("shiro-hl", high_ent_coef=0)
    with refused("low_ent_coef 'bad': expected 'auto', 'auto_<float>' or a float"):
        config("shiro-ll", low_ent_coef="bad")
    with refused("low_noise_std must be a finite number >= 0, got -0.1"):
        config("hiro", low_noise_std=-0.1)
    assert config("hiro", low_noise_std=0).levels["low"]["noise_std"] == 0.0


def test_shiro_code_runs_the_sac_levels_only():
    assert config("shiro-hl", "shiro-code").levels == {"high": sac(1.0, shiro_code=True), "low": TD3}
    assert config("shiro-bl+code").levels == {"high": sac(1.0, shiro_code=True), "low": sac(0.1, shiro_code=True)}
    assert config("hiro+high=tqc+low=sac+code").levels == {"high": sac(kind="tqc"), "low": sac(shiro_code=True)}
    assert "shiro_code" not in config("shiro-bl").levels["high"]


@pytest.mark.parametrize(
    "variant, kinds", [("hiro+high=tqc", "high tqc, low td3"), ("hiro+low=crossq", "high td3, low crossq")]
)
def test_shiro_code_without_a_sac_level_is_refused(variant, kinds):
    with refused(
        "reference='shiro-code' (+code) runs the SAC levels as SHIRO's code does, and neither level is SAC "
        f"({kinds}); give one a SAC learner or use reference='paper'"
    ):
        config(variant, "shiro-code")


def test_learner_kwargs_are_kept_where_not_empty():
    c = config("hiro", high_learner="crossq", high_learner_kwargs={"critic_net_arch": [64]}, low_learner_kwargs={})
    assert c.levels["high"] == sac(kind="crossq", learner_kwargs={"critic_net_arch": [64]})
    assert c.levels["low"] == TD3
    with refused("low_learner_kwargs must be a dict of learner options, got [1]"):
        config("hiro", low_learner_kwargs=[1])


def test_a_sac_level_run_as_shiros_code_takes_no_learner_kwargs_of_that_codes_rule():
    message = (
        "{}_learner_kwargs sets 'policy_delay', which reference='shiro-code' sets for a SAC level (its policy delay is "
        "the hierarchy's policy_delay); use reference='paper' to choose it yourself"
    )
    with refused(message.format("high")):
        config("shiro-hl", "shiro-code", high_learner_kwargs={"policy_delay": 3})
    with refused(message.format("low")):
        config("shiro-bl+code", low_learner_kwargs={"policy_delay": 1})
    assert config("shiro-hl", high_learner_kwargs={"policy_delay": 3}).levels["high"]["learner_kwargs"] == {"policy_delay": 3}
    # a TQC level beside the SAC one is not run as SHIRO's code: its policy delay is its own
    tqc = config("hiro+high=tqc+low=sac+code", high_learner_kwargs={"policy_delay": 3})
    assert tqc.levels["high"]["learner_kwargs"] == {"policy_delay": 3}


# ------------------------------------------------------------------------------------------------
# a value that no level reads
def test_a_target_entropy_of_a_constant_temperature_is_unused():
    with refused(
        f"high_target_entropy=-1 applies to {SAC_TEXT} with a learned temperature, and the high level is SAC "
        "(temperature constant at 1.0): it would be unused"
    ):
        config("shiro-hl", high_target_entropy=-1)
    with refused(
        f"low_target_entropy='auto' applies to {SAC_TEXT} with a learned temperature, and the low level is SAC run as "
        "SHIRO's code (temperature constant at 0.1): it would be unused"
    ):
        config("shiro-ll", "shiro-code", low_target_entropy="auto")
    assert config("shiro-hl-learned", high_target_entropy=-1).levels["high"]["target_entropy"] == -1.0
    assert config("shiro-hl", high_ent_coef="auto", high_target_entropy=-2).levels["high"]["target_entropy"] == -2.0


def test_a_shared_setting_is_refused_where_no_level_reads_it_unless_at_its_default():
    crossq = "hiro+high=crossq+low=crossq"
    with refused(
        "tau=0.01 applies to a SAC, TD3 or TQC level, and the high level is CrossQ (temperature learned from 1.0) and "
        "the low level is CrossQ (temperature learned from 1.0): no level reads it (leave it at its default, 0.005)"
    ):
        config(crossq, tau=0.01)
    assert config(crossq, tau=0.005).shared["tau"] == 0.005
    assert config(crossq, tau=np.float32(0.005)).shared["tau"] == float(np.float32(0.005)), "the default in float32"
    assert config("hiro+high=crossq", tau=0.01).shared["tau"] == 0.01, "the low TD3 level reads it"
    with refused(
        f"ent_coef_learning_rate=0.0001 applies to {SAC_TEXT} with a learned temperature, and the high level is SAC "
        "(temperature constant at 1.0) and the low level is TD3: no level reads it (leave it at its default, 3e-05)"
    ):
        config("shiro-hl", ent_coef_learning_rate=1e-4)
    assert config("shiro-hl-learned", ent_coef_learning_rate=1e-4).shared["ent_coef_learning_rate"] == 1e-4
    with refused(
        "critic_loss='mse' applies to a SAC or TD3 level, and the high level is TQC (temperature learned from 1.0) and "
        "the low level is CrossQ (temperature learned from 1.0): no level reads it (leave it at its default, 'huber')"
    ):
        config("hiro+high=tqc+low=crossq", critic_loss="mse")


def test_policy_delay_is_read_by_td3_levels_and_by_sac_levels_run_as_shiros_code():
    with refused(
        "policy_delay=3 applies to a TD3 level, or a SAC level with reference='shiro-code' (+code), and the high level is "
        "SAC (temperature constant at 1.0) and the low level is SAC (temperature constant at 0.1): no level reads it "
        "(leave it at its default, 2)"
    ):
        config("shiro-bl", policy_delay=3)
    assert config("shiro-bl", "shiro-code", policy_delay=3).shared["policy_delay"] == 3
    assert config("shiro-hl", policy_delay=3).shared["policy_delay"] == 3


def test_a_kl_multiplier_rate_needs_a_kl_target():
    with refused(
        "low_kl_multiplier_lr=0.02 applies to the low level under low_kl_target, and no low_kl_target is set: "
        "it would be unused"
    ):
        config("hiro", low_kl_multiplier_lr=0.02)
    assert config("hiro", low_kl_multiplier_lr=0.01, low_kl_target=None).shared == SHARED_DEFAULTS, "its default"
    assert config("hiro", low_kl_target=0.1, low_kl_multiplier_lr=0.02).shared["low_kl_multiplier_lr"] == 0.02


def test_refuse_unread_takes_what_is_read_and_none():
    c = config("shiro-hl-learned")
    c.refuse_unread({})
    c.refuse_unread({"high_ent_coef": None, "low_noise_std": None, "high_noise_std": None, "low_ent_coef": None})
    c.refuse_unread({"high_ent_coef": 0.3, "high_target_entropy": -1.0, "low_noise_std": 0.1, "tau": 0.1})
    c.refuse_unread({"low_kl_coef": 0.0, "low_kl_target": None, "low_kl_multiplier_lr": 0.01})
    c.refuse_unread({"low_kl_coef": 0.5, "target_policy_noise": 0.1, "ent_coef_learning_rate": 1e-3})


def test_refuse_unread_goes_on_past_what_it_takes():
    c = config("shiro-hl")
    with refused("high_noise_std applies to a TD3 level, but the high level is SAC"):
        c.refuse_unread({"low_noise_std": None, "high_ent_coef": 0.5, "high_noise_std": 1.0})
    with refused(
        "low_kl_multiplier_lr=0.5 applies to the low level under low_kl_target, and no low_kl_target is set: "
        "it would be unused"
    ):
        c.refuse_unread({"low_kl_coef": 0.0, "low_kl_target": None, "tau": 0.1, "low_kl_multiplier_lr": 0.5})


def test_a_shared_settings_need_reads_the_shared_settings(monkeypatch):
    flagged = LevelSetting("flagged", KINDS, 0.0, "", needs=(lambda options, shared: shared["tau"] > 0.01, "fast"))
    monkeypatch.setitem(SETTING_OF, "flagged", flagged)
    config("hiro", tau=0.1).refuse_unread({"flagged": 1.0})
    with refused(
        "flagged=1.0 applies to a SAC, TD3, CrossQ or TQC level fast, and the high level is TD3 and the low level is "
        "TD3: no level reads it (leave it at its default, 0.0)"
    ):
        config("hiro").refuse_unread({"flagged": 1.0})


def test_refuse_unread_names_a_per_level_setting_of_the_other_family():
    c = config("shiro-hl")
    with refused("high_noise_std applies to a TD3 level, but the high level is SAC"):
        c.refuse_unread({"high_noise_std": 1.0})  # a per-level value is refused at any value
    with refused(f"low_ent_coef applies to {SAC_TEXT}, but the low level is TD3"):
        c.refuse_unread({"low_ent_coef": "auto"})
    with refused(f"low_target_entropy applies to {SAC_TEXT}, but the low level is TD3"):
        c.refuse_unread({"low_target_entropy": "auto"})


def test_refuse_unread_of_a_saved_model_with_a_kl_target():
    levels = {"high": TD3, "low": sac(kind="tqc")}
    saved = HierarchyConfig.from_saved("hiro+low=tqc", "paper", levels, {"low_kl_target": 0.05})
    saved.refuse_unread({"low_kl_multiplier_lr": 0.5, "tau": 0.2})
    unset = HierarchyConfig.from_saved("hiro+low=tqc", "paper", levels, {})
    with refused(
        "low_kl_multiplier_lr=0.5 applies to the low level under low_kl_target, and no low_kl_target is set: "
        "it would be unused"
    ):
        unset.refuse_unread({"low_kl_multiplier_lr": 0.5})
    unset.refuse_unread({"low_kl_multiplier_lr": np.float32(0.01)})


# ------------------------------------------------------------------------------------------------
# from_saved
def test_from_saved_keeps_the_levels_and_checks_the_shared_settings():
    levels = {"high": sac(1.0, shiro_code=True), "low": TD3}
    c = HierarchyConfig.from_saved("shiro-hl+code", "shiro-code", levels, {"tau": 0.01, "low_kl_coef": 1})
    assert c == HierarchyConfig("shiro-hl", "shiro-code", levels, {**SHARED_DEFAULTS, "tau": 0.01, "low_kl_coef": 1.0})
    assert c.levels is levels
    assert HierarchyConfig.from_saved("hiro", "paper", levels, {}).shared == SHARED_DEFAULTS
    with refused("tau must be a finite number in (0, 1], got 2"):
        HierarchyConfig.from_saved("hiro", "paper", levels, {"tau": 2})
    with refused("critic_loss 'l1' unknown; choose one of ('huber', 'mse')"):
        HierarchyConfig.from_saved("hiro", "paper", levels, {"critic_loss": "l1"})
    with refused(
        "low_kl_coef (0.5) and low_kl_target (0.1) are alternatives: a fixed penalty coefficient or a multiplier "
        "learned to meet the target; set one of them"
    ):
        HierarchyConfig.from_saved("hiro", "paper", levels, {"low_kl_coef": 0.5, "low_kl_target": 0.1})


# ------------------------------------------------------------------------------------------------
# level_spec
SIZES = {"obs_dim": 7, "action_dim": 3, "half_range": (2.0, 0.5, 4.0)}
COMMON = {"gamma": 0.9, "actor_lr": 1e-3, "critic_lr": 2e-3, "activation_fn": nn.Tanh, "n_critics": 3}
#: shared settings none of which is its default
SHARED = dict(
    tau=0.02,
    ent_coef_learning_rate=1e-4,
    target_policy_noise=0.3,
    target_noise_clip=0.7,
    policy_delay=4,
    critic_loss="mse",
    low_kl_coef=0.25,
)


def spec(c: HierarchyConfig, level: str, layers=((32, 16), (64,)), explicit_actor: bool = False) -> LevelSpec:
    return c.level_spec(level, SIZES, COMMON, layers, "net_arch", explicit_actor)


def expected(kind: str, actor=(32, 16), critic=(64,), **values) -> LevelSpec:
    base = dict(kind=kind, obs_dim=7, action_dim=3, net_arch=critic, actor_net_arch=actor, **COMMON)
    return LevelSpec(**{**base, **values})


def test_a_sac_level_takes_its_temperature_and_the_sac_familys_shared_settings():
    sac_shared = dict(tau=0.02, ent_coef_learning_rate=1e-4, critic_loss="mse")
    high = spec(config("shiro-hl-learned", high_target_entropy=-2, **SHARED), "high")
    assert high == expected("sac", ent_coef="auto_1.0", target_entropy=-2.0, **sac_shared)
    assert high.half_range is None and high.policy_delay is None and high.kl_coef == 0.0
    low = spec(config("shiro-ll-learned", **SHARED), "low")
    assert low == expected("sac", ent_coef="auto_0.1", kl_coef=0.25, **sac_shared)


def test_a_td3_level_takes_its_noise_half_range_and_the_td3_shared_settings():
    td3 = dict(tau=0.02, target_policy_noise=0.3, target_noise_clip=0.7, policy_delay=4, critic_loss="mse")
    high = spec(config("shiro-ll-learned", high_noise_std=0.4, **SHARED), "high")
    assert high == expected("td3", half_range=(2.0, 0.5, 4.0), noise_std=0.4, **td3)
    assert high.kl_coef == 0.0 and high.ent_coef_learning_rate == LevelSpec.ent_coef_learning_rate
    low = spec(config("shiro-hl-learned", **SHARED), "low")
    assert low == expected("td3", half_range=(2.0, 0.5, 4.0), noise_std=1.0, kl_coef=0.25, **td3)


def test_crossq_and_tqc_levels_take_only_the_shared_settings_of_their_kind():
    c = config("hiro+high=crossq+low=tqc", low_kl_target=0.5, low_kl_multiplier_lr=0.2, ent_coef_learning_rate=1e-4)
    assert spec(c, "high") == expected("crossq", ent_coef="auto", ent_coef_learning_rate=1e-4)
    assert spec(c, "low") == expected("tqc", ent_coef_learning_rate=1e-4, kl_target=0.5, kl_multiplier_lr=0.2)
    assert spec(c, "high").critic_loss is None and spec(c, "high").kl_target is None


def test_learner_kwargs_reach_the_spec_and_win_over_the_common_values():
    c = config(
        "hiro+high=tqc+low=crossq",
        high_learner_kwargs={"n_critics": 5, "n_quantiles": 10, "policy_delay": 2},
        low_learner_kwargs={"critic_net_arch": [48, 48], "critic_loss": "huber"},
    )
    assert spec(c, "high") == expected("tqc", n_critics=5, n_quantiles=10, policy_delay=2)
    assert spec(c, "low") == expected("crossq", critic_net_arch=(48, 48), critic_loss="huber")


def test_shiro_codes_sac_level_gets_its_rule_and_its_actor_in_place_of_the_papers():
    c = config("shiro-hl", "shiro-code", policy_delay=3)
    paper = ((300, 300), (300, 300))
    rule = dict(ent_coef=1.0, critic_loss="huber", policy_delay=3, actor_q="first", ent_coef_loss="alpha", actor_init="xavier")
    assert spec(c, "high", paper) == expected("sac", (256, 256), (300, 300), **rule)
    assert spec(c, "high", ([300, 300], [300, 300])).actor_net_arch == (256, 256), "a list of the paper's size too"
    assert spec(c, "high", paper, explicit_actor=True) == expected("sac", (300, 300), (300, 300), **rule)
    assert c.level_spec("high", SIZES, COMMON, paper, "net_arch").actor_net_arch == (256, 256), "a list by default"
    assert spec(c, "high", ((64, 64), (300, 300))) == expected("sac", (64, 64), (300, 300), **rule)
    assert spec(c, "high", ((300,), (300, 300))).actor_net_arch == (300,)
    # the TD3 level beside it, and a SAC level of the paper's reference, keep the paper's size
    assert spec(c, "low", paper).actor_net_arch == (300, 300)
    assert spec(config("shiro-hl"), "high", paper).actor_net_arch == (300, 300)
    assert spec(config("shiro-hl"), "high", paper).actor_q == "min"


def test_a_qf_and_a_critic_net_arch_size_the_critics_twice():
    c = config("hiro+low=crossq", low_learner_kwargs={"critic_net_arch": [64]})
    with refused(
        "the low level's critics are sized twice: by low_net_arch['qf'] and by low_learner_kwargs' critic_net_arch; "
        "give one of them"
    ):
        c.level_spec("low", SIZES, COMMON, ((8,), (8,)), "low_net_arch", True)
    assert spec(c, "low").critic_net_arch == (64,), "a list sizes both nets: the kwargs' critic_net_arch wins"
    unset = config("hiro+low=crossq", low_learner_kwargs={"critic_net_arch": None})
    assert spec(unset, "low", explicit_actor=True).critic_net_arch is None


# ------------------------------------------------------------------------------------------------
# load_changes
def test_nothing_given_changes_nothing():
    c = config("shiro-hl-learned", high_learner_kwargs={"n_critics": 3})
    assert c.load_changes({}) == []
    assert c.load_changes({"high_learner": None, "low_noise_std": None, "high_ent_coef": None}, None) == []
    assert c.load_changes({"high_learner": None, "low_learner": "sac"}) == [("low_learner", "td3", "sac")]
    assert c.load_changes({}, "paper") == []
    assert c.load_changes({}, "shiro-code") == [("reference", "paper", "shiro-code")]


def test_a_learner_counts_as_changed_when_another_kind():
    c = config("shiro-hl")
    assert c.load_changes({"high_learner": "sac", "low_learner": "td3"}) == []
    assert c.load_changes({"high_learner": "tqc", "low_learner": "td3"}) == [("high_learner", "sac", "tqc")]
    assert c.load_changes({"low_learner": "sac"}, "shiro-code") == [
        ("reference", "paper", "shiro-code"),
        ("low_learner", "td3", "sac"),
    ]


def test_learner_kwargs_compare_as_the_model_file_holds_them():
    c = config("hiro+high=crossq", high_learner_kwargs={"critic_net_arch": [64, 64], "adam_betas": (0.9, 0.99)})
    assert c.load_changes({"high_learner_kwargs": {"critic_net_arch": (64, 64), "adam_betas": [0.9, 0.99]}}) == []
    given = {"critic_net_arch": (64,), "adam_betas": [0.9, 0.99]}
    assert c.load_changes({"high_learner_kwargs": given}) == [
        ("high_learner_kwargs", {"critic_net_arch": [64, 64], "adam_betas": (0.9, 0.99)}, given)
    ]
    assert c.load_changes({"low_learner_kwargs": {}}) == []
    assert c.load_changes({"low_learner_kwargs": {"n_critics": 3}}) == [("low_learner_kwargs", {}, {"n_critics": 3})]


def test_plain_is_the_model_files_json():
    assert _plain({1: (2, [3, (4,)]), "a": {"b": ()}}) == {"1": [2, [3, [4]]], "a": {"b": []}}
    assert _plain((1.5, "x", None)) == [1.5, "x", None]
    assert _plain(3) == 3 and _plain("ab") == "ab"


def test_an_option_of_the_other_family_counts_as_changed_and_shows_none():
    c = config("shiro-hl")
    (change,) = c.load_changes({"low_ent_coef": 0.1})
    assert change[0] == "low_ent_coef" and change[2] == 0.1 and repr(change[1]) == "none, a TD3 level"
    (change,) = c.load_changes({"high_noise_std": 1.0})
    assert change[0] == "high_noise_std" and change[2] == 1.0 and repr(change[1]) == "none, a SAC level"
    assert repr(_NoneFor("crossq")) == "none, a CrossQ level" and repr(_NoneFor("tqc")) == "none, a TQC level"


def test_a_temperature_compares_by_meaning():
    learned = config("shiro-hl-learned")
    for same in ("auto", "auto_1.0", "auto_1"):
        assert learned.load_changes({"high_ent_coef": same}) == [], same
    for other in (1.0, "auto_0.5", "1.0"):
        assert learned.load_changes({"high_ent_coef": other}) == [("high_ent_coef", "auto_1.0", other)], other
    constant = config("shiro-ll")
    assert constant.load_changes({"low_ent_coef": 0.1}) == []
    assert constant.load_changes({"low_ent_coef": np.float64(0.1)}) == []
    assert constant.load_changes({"low_ent_coef": 0.2}) == [("low_ent_coef", 0.1, 0.2)]
    assert constant.load_changes({"low_ent_coef": "auto_0.1"}) == [("low_ent_coef", 0.1, "auto_0.1")]
    with refused("low_ent_coef 'bad': expected 'auto', 'auto_<float>' or a float"):
        constant.load_changes({"low_ent_coef": "bad"})
    with refused("low_ent_coef must be a positive finite number, got -1"):
        constant.load_changes({"low_ent_coef": -1})
    # a bad saved temperature is named by the keyword too
    broken = HierarchyConfig.from_saved("shiro-ll", "paper", {"high": TD3, "low": sac("warm")}, {})
    with refused("low_ent_coef 'warm': expected 'auto', 'auto_<float>' or a float"):
        broken.load_changes({"low_ent_coef": 0.1})


def test_a_target_entropy_and_a_noise_compare_by_value():
    c = config("shiro-hl-learned", high_target_entropy=-3)
    assert c.load_changes({"high_target_entropy": -3}) == []
    assert c.load_changes({"high_target_entropy": np.float32(-3.0)}) == []
    assert c.load_changes({"high_target_entropy": "auto"}) == [("high_target_entropy", -3.0, "auto")]
    assert c.load_changes({"high_target_entropy": -2.5}) == [("high_target_entropy", -3.0, -2.5)]
    auto = config("shiro-hl-learned")
    assert auto.load_changes({"high_target_entropy": "auto"}) == []
    assert auto.load_changes({"high_target_entropy": -3}) == [("high_target_entropy", "auto", -3)]
    with refused("high_target_entropy must be 'auto' or a finite number, got 'x'"):
        auto.load_changes({"high_target_entropy": "x"})
    noise = config("shiro-hl", low_noise_std=0.5)
    assert noise.load_changes({"low_noise_std": 0.5}) == []
    assert noise.load_changes({"low_noise_std": 1}) == [("low_noise_std", 0.5, 1)]
    assert config("hiro").load_changes({"high_noise_std": 1, "low_noise_std": 1.0}) == []
    with refused("low_noise_std must be a finite number >= 0, got -1"):
        noise.load_changes({"low_noise_std": -1})
    with refused("low_noise_std must be a number, got True (bool)", TypeError):
        noise.load_changes({"low_noise_std": True})
    # a saved value as the model file's JSON holds it (an int) compares with the same float
    saved = HierarchyConfig.from_saved("hiro", "paper", {"high": {"kind": "td3", "noise_std": 2}, "low": TD3}, {})
    assert saved.load_changes({"high_noise_std": 2.0}) == []


# ------------------------------------------------------------------------------------------------
# same_variant
def test_same_variant_needs_the_same_preset():
    c = config("shiro-hl")
    assert c.same_variant("shiro-hl") and c.same_variant("shiro-hl", "shiro-hl")
    assert not c.same_variant("shiro-bl")
    assert not c.same_variant("shiro-hl", "hiro"), "the saved name's preset too"
    assert not c.same_variant("shiro-bl", "shiro-bl")


def test_same_variant_needs_the_names_modifiers_to_hold():
    c = config("shiro-hl+low=tqc+code")
    saved = "shiro-hl+low=tqc+code"
    assert c.same_variant(saved, saved)
    assert c.same_variant("shiro-hl+code+low=tqc", saved), "in any order"
    assert c.same_variant("shiro-hl+high=sac+low=tqc+code", saved), "a modifier that holds though not saved"
    assert not c.same_variant("shiro-hl+high=td3+low=tqc+code", saved)
    assert not c.same_variant("shiro-hl+low=sac+code", saved)
    assert not c.same_variant("shiro-hl+low=tqc", saved), "the saved name's +code is not in the name"
    assert not c.same_variant("shiro-hl+code", saved), "the saved name's +low=tqc is not in the name"
    assert not config("shiro-hl+low=tqc").same_variant("shiro-hl+low=tqc+code")


def test_a_model_saved_under_its_presets_name_is_found_by_the_name_that_states_its_settings():
    c = config("shiro-hl", "shiro-code", low_learner="tqc")
    assert c.same_variant("shiro-hl+low=tqc+code", "shiro-hl")
    assert c.same_variant("shiro-hl", "shiro-hl") and c.same_variant("shiro-hl")
    assert c.same_variant("shiro-hl+low=tqc+code"), "no saved name: the preset's"
    named = HierarchyConfig.from_saved("shiro-hl+low=tqc", "paper", {"high": sac(1.0), "low": sac(kind="tqc")}, {})
    assert named.same_variant("shiro-hl+low=tqc") and named.same_variant("shiro-hl"), "the config's preset alone"
    assert not named.same_variant("shiro-hl", "shiro-hl+low=tqc")


# ------------------------------------------------------------------------------------------------
# _different: numbers by value, to float32's precision
def test_different_compares_numbers_to_float32s_precision():
    assert not _different(0.005, 0.005)
    assert not _different(np.float32(0.005), 0.005)
    assert not _different(np.float32(3e-5), 3e-5)
    assert not _different(2, 2.0) and not _different(np.int64(2), 2)
    assert not _different(1.0 + 9e-7, 1.0) and not _different(1.0 - 9e-7, 1.0)
    assert _different(1.0 + 2e-6, 1.0) and _different(1.0 - 2e-6, 1.0)
    assert _different(0.006, 0.005) and _different(0.0, 1e-9) and _different(1e-9, 0.0)
    assert _different(3, 2) and _different(-0.005, 0.005)
    assert not _different(0.0, 0.0) and not _different(2**70, 2**70) and _different(2**70, 2)


def test_different_compares_none_and_text_as_they_are():
    assert not _different(None, None) and not _different("huber", "huber")
    assert _different(None, 0.1) and _different(0.1, None) and _different(0.0, None) and _different(None, 0.0)
    assert _different("mse", "huber") and _different("0.005", 0.005) and _different(0.005, "0.005")
    assert _different("auto", None) and _different(None, "auto")


# ------------------------------------------------------------------------------------------------
# _describe
def test_describe_names_the_kind_and_a_sac_levels_temperature():
    assert _describe("high", TD3) == "the high level is TD3"
    assert _describe("low", sac(0.1)) == "the low level is SAC (temperature constant at 0.1)"
    assert _describe("low", sac(1)) == "the low level is SAC (temperature constant at 1.0)"
    assert _describe("high", sac(kind="tqc")) == "the high level is TQC (temperature learned from 1.0)"
    assert _describe("high", sac("auto_0.5", kind="crossq")) == "the high level is CrossQ (temperature learned from 0.5)"
    assert (
        _describe("high", sac("auto_2", shiro_code=True))
        == "the high level is SAC run as SHIRO's code (temperature learned from 2.0)"
    )
    assert _describe("low", sac(0.2, shiro_code=False)) == "the low level is SAC (temperature constant at 0.2)"


# ------------------------------------------------------------------------------------------------
# the settings table
def test_each_setting_has_its_keywords():
    assert {s.field: s.keywords for s in SETTINGS} == {
        "ent_coef": ("high_ent_coef", "low_ent_coef"),
        "target_entropy": ("high_target_entropy", "low_target_entropy"),
        "noise_std": ("high_noise_std", "low_noise_std"),
        "ent_coef_learning_rate": ("ent_coef_learning_rate",),
        "tau": ("tau",),
        "target_policy_noise": ("target_policy_noise",),
        "target_noise_clip": ("target_noise_clip",),
        "policy_delay": ("policy_delay",),
        "critic_loss": ("critic_loss",),
        "kl_coef": ("low_kl_coef",),
        "kl_target": ("low_kl_target",),
        "kl_multiplier_lr": ("low_kl_multiplier_lr",),
    }
    assert all(SETTING_OF[k] is s for s in SETTINGS for k in s.keywords)


def test_a_settings_keyword_for_each_level():
    assert [SETTING_OF["high_ent_coef"].keyword(level) for level in ("high", "low")] == ["high_ent_coef", "low_ent_coef"]
    assert [SETTING_OF["tau"].keyword(level) for level in ("high", "low")] == ["tau", "tau"]
    assert SETTING_OF["low_kl_coef"].keyword("low") == "low_kl_coef"
    high_only = LevelSetting("x", ("sac",), None, "", levels=("high",))
    assert high_only.keyword("high") == "high_x" and high_only.keywords == ("high_x",)


def test_takes_is_the_kind_or_a_sac_level_run_as_shiros_code():
    tau, delay, noise = SETTING_OF["tau"], SETTING_OF["policy_delay"], SETTING_OF["high_noise_std"]
    assert [tau.takes({"kind": kind}) for kind in KINDS] == [True, True, False, True]
    assert [noise.takes({"kind": kind}) for kind in KINDS] == [False, True, False, False]
    assert [delay.takes({"kind": kind}) for kind in KINDS] == [False, True, False, False]
    assert delay.takes({"kind": "sac", "shiro_code": True}) and not delay.takes({"kind": "sac", "shiro_code": False})
    assert not tau.takes({"kind": "crossq", "shiro_code": True}), "only a setting of shiro_code_sac"
    assert SETTING_OF["low_kl_coef"].takes({"kind": "crossq"})


def test_reads_is_takes_and_what_the_setting_needs():
    entropy, rate = SETTING_OF["low_target_entropy"], SETTING_OF["ent_coef_learning_rate"]
    assert entropy.reads({"kind": "sac", "ent_coef": "auto"}, {})
    assert entropy.reads({"kind": "tqc", "ent_coef": "auto_0.1"}, {})
    assert entropy.reads({"kind": "sac"}, {}), "no temperature given: LevelSpec's, learned"
    assert not entropy.reads({"kind": "sac", "ent_coef": 0.1}, {})
    assert not entropy.reads({"kind": "td3"}, {}) and not rate.reads({"kind": "td3", "ent_coef": "auto"}, {})
    kl_rate = SETTING_OF["low_kl_multiplier_lr"]
    assert kl_rate.reads({"kind": "td3"}, {"low_kl_target": 0.1})
    assert not kl_rate.reads({"kind": "td3"}, {"low_kl_target": None})
    assert SETTING_OF["tau"].reads({"kind": "td3"}, {}) and not SETTING_OF["tau"].reads({"kind": "crossq"}, {})


def test_learned_is_whether_a_temperature_is_learned():
    assert _learned({"ent_coef": "auto"}, {}) and _learned({"ent_coef": "auto_0.3"}, {}) and _learned({}, {})
    assert not _learned({"ent_coef": 0.3}, {}) and not _learned({"ent_coef": 1}, {})


def test_the_command_lines_text_to_value():
    assert _ent_coef_text("auto") == "auto" and _ent_coef_text("auto_0.5") == "auto_0.5"
    assert _ent_coef_text("0.5") == 0.5 and type(_ent_coef_text("1")) is float
    assert _auto_or_float("auto") == "auto" and _auto_or_float("-3") == -3.0 and type(_auto_or_float("2")) is float
    with pytest.raises(ValueError):
        _auto_or_float("auto_1")


def test_check_refuses_what_the_spec_refuses_naming_the_keyword():
    loss = SETTING_OF["critic_loss"]
    assert loss.check("critic_loss", "mse") == "mse" and loss.check("critic_loss", "huber") == "huber"
    with refused("critic_loss 'l2' unknown; choose one of ('huber', 'mse')"):
        loss.check("critic_loss", "l2")
    with refused("critic_loss None unknown; choose one of ('huber', 'mse')"):
        loss.check("critic_loss", None)
    tau = SETTING_OF["tau"]
    assert tau.check("tau", 1) == 1.0 and type(tau.check("tau", 1)) is float and tau.check("tau", 1e-9) == 1e-9
    with refused("my_tau must be a finite number in (0, 1], got 1.01"):
        tau.check("my_tau", 1.01)
    with refused("high_ent_coef 'x': expected 'auto', 'auto_<float>' or a float"):
        SETTING_OF["high_ent_coef"].check("high_ent_coef", "x")
    assert SETTING_OF["high_ent_coef"].check("high_ent_coef", "auto_2") == "auto_2", "a temperature kept as given"
    assert SETTING_OF["policy_delay"].check("policy_delay", 2.0) == 2 and SETTING_OF["policy_delay"].check("p", None) is None
    with refused("ent_coef_learning_rate must be a finite number > 0, got 0"):
        SETTING_OF["ent_coef_learning_rate"].check("ent_coef_learning_rate", 0)


def test_the_kl_settings_are_left_to_their_joint_check():
    for keyword, value in (("low_kl_coef", -1.0), ("low_kl_target", 0), ("low_kl_multiplier_lr", "x")):
        assert SETTING_OF[keyword].check(keyword, value) == value


def test_which_levels_a_setting_applies_to_in_words():
    assert {s.field: s.applies_to for s in SETTINGS} == {
        "ent_coef": SAC_TEXT,
        "target_entropy": f"{SAC_TEXT} with a learned temperature",
        "noise_std": "a TD3 level",
        "ent_coef_learning_rate": f"{SAC_TEXT} with a learned temperature",
        "tau": "a SAC, TD3 or TQC level",
        "target_policy_noise": "a TD3 level",
        "target_noise_clip": "a TD3 level",
        "policy_delay": "a TD3 level, or a SAC level with reference='shiro-code' (+code)",
        "critic_loss": "a SAC or TD3 level",
        "kl_coef": "the low level",
        "kl_target": "the low level",
        "kl_multiplier_lr": "the low level under low_kl_target",
    }
    assert SETTING_OF["low_kl_multiplier_lr"].kinds_text == "the low level"
    assert SETTING_OF["low_target_entropy"].kinds_text == SAC_TEXT


@pytest.mark.parametrize(
    "kinds, text",
    [(("crossq",), "a CrossQ level"), (("tqc", "crossq"), "a TQC or CrossQ level"), (("td3",), "a TD3 level")],
)
def test_a_setting_of_one_or_two_kinds_names_them(kinds, text):
    assert LevelSetting("tau", kinds, None, "").kinds_text == text


# ------------------------------------------------------------------------------------------------
# hierarchy_fields and learner_kwargs
COMMON_FIELDS = ("obs_dim", "action_dim", "net_arch", "actor_net_arch", "gamma", "actor_lr", "critic_lr", "activation_fn")
KL_FIELDS = ("kl_coef", "kl_target", "kl_multiplier_lr")
SAC_FIELDS = ("ent_coef", "target_entropy", "ent_coef_learning_rate")


def test_the_fields_a_hierarchy_sets_for_each_kind():
    assert hierarchy_fields("sac") == (*COMMON_FIELDS, *SAC_FIELDS, "tau", "critic_loss", *KL_FIELDS)
    assert hierarchy_fields("sac", shiro_code=True) == (
        *COMMON_FIELDS,
        *SAC_FIELDS,
        "tau",
        "policy_delay",
        "critic_loss",
        *KL_FIELDS,
        "actor_q",
        "ent_coef_loss",
        "actor_init",
    )
    assert hierarchy_fields("td3") == (
        *COMMON_FIELDS,
        "noise_std",
        "tau",
        "target_policy_noise",
        "target_noise_clip",
        "policy_delay",
        "critic_loss",
        *KL_FIELDS,
        "half_range",
    )
    assert hierarchy_fields("crossq") == (*COMMON_FIELDS, *SAC_FIELDS, *KL_FIELDS)
    assert hierarchy_fields("tqc") == (*COMMON_FIELDS, *SAC_FIELDS, "tau", *KL_FIELDS)


def test_learner_kwargs_of_the_kinds_own_options_are_taken_as_a_copy():
    given = {"n_critics": 1, "actor_q": "first", "policy_delay": 3}
    taken = _checked_learner_kwargs("high", "sac", given)
    assert taken == given and taken is not given
    assert _checked_learner_kwargs("low", "crossq", {"critic_loss": "huber", "critic_net_arch": [8]}) == {
        "critic_loss": "huber",
        "critic_net_arch": [8],
    }
    assert _checked_learner_kwargs("low", "tqc", {"n_quantiles": 5}, shiro_code=False) == {"n_quantiles": 5}
    assert _checked_learner_kwargs("low", "sac", {"n_critics": 4}, shiro_code=True) == {"n_critics": 4}
    assert _checked_learner_kwargs("low", "td3", {}) == {}


@pytest.mark.parametrize("kwargs", [[("n_critics", 3)], None, "n_critics=3", 3])
def test_learner_kwargs_must_be_a_dict(kwargs):
    with refused(f"low_learner_kwargs must be a dict of learner options, got {kwargs!r}"):
        _checked_learner_kwargs("low", "sac", kwargs)


@pytest.mark.parametrize("key", ["policy_delay", "actor_q", "ent_coef_loss", "actor_init"])
def test_shiro_codes_rule_is_not_a_learner_kwarg(key):
    with refused(
        f"high_learner_kwargs sets {key!r}, which reference='shiro-code' sets for a SAC level (its policy delay is the "
        "hierarchy's policy_delay); use reference='paper' to choose it yourself"
    ):
        _checked_learner_kwargs("high", "sac", {"n_critics": 2, key: "x"}, shiro_code=True)


def test_n_critics_of_the_learner_kwargs_is_checked_by_name():
    assert _checked_learner_kwargs("high", "td3", {"n_critics": 1}) == {"n_critics": 1}
    assert _checked_learner_kwargs("high", "td3", {"n_critics": 2.0}) == {"n_critics": 2.0}
    with refused("high_learner_kwargs' n_critics must be >= 1, got 0"):
        _checked_learner_kwargs("high", "td3", {"n_critics": 0})
    with refused("low_learner_kwargs' n_critics must be an integer, got 1.5"):
        _checked_learner_kwargs("low", "sac", {"n_critics": 1.5})
    with refused("low_learner_kwargs' n_critics must be an integer, got '3' (str)", TypeError):
        _checked_learner_kwargs("low", "tqc", {"n_critics": "3"})


def test_a_field_the_hierarchy_sets_is_not_a_learner_kwarg():
    with refused("low_learner_kwargs sets 'tau', which HierarchicalSAC sets from its own keywords for a TD3 level"):
        _checked_learner_kwargs("low", "td3", {"n_critics": 2, "tau": 0.1})
    with refused("high_learner_kwargs sets 'ent_coef', which HierarchicalSAC sets from its own keywords for a SAC level"):
        _checked_learner_kwargs("high", "sac", {"ent_coef": 0.1})
    with refused("high_learner_kwargs sets 'half_range', which HierarchicalSAC sets from its own keywords for a TD3 level"):
        _checked_learner_kwargs("high", "td3", {"half_range": [1.0]})
    with refused("low_learner_kwargs sets 'obs_dim', which HierarchicalSAC sets from its own keywords for a CrossQ level"):
        _checked_learner_kwargs("low", "crossq", {"obs_dim": 3}, shiro_code=False)


def test_a_key_that_is_no_option_of_the_kind_is_refused_with_its_options():
    with refused("high_learner_kwargs: 'actor_q' is not an option of the TD3 learner; its options: ['n_critics']"):
        _checked_learner_kwargs("high", "td3", {"actor_q": "min"})
    with refused(
        "low_learner_kwargs: 'n_quantiles' is not an option of the SAC learner; its options: "
        "['actor_init', 'actor_q', 'ent_coef_loss', 'n_critics', 'policy_delay']"
    ):
        _checked_learner_kwargs("low", "sac", {"n_quantiles": 5})
    with refused(
        "low_learner_kwargs: 'critic_loss' is not an option of the TQC learner; its options: "
        "['n_critics', 'n_quantiles', 'policy_delay', 'top_quantiles_to_drop_per_net']"
    ):
        _checked_learner_kwargs("low", "tqc", {"critic_loss": "mse"})
