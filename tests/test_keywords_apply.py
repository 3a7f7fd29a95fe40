"""Every keyword of ``HierarchicalSAC.__init__`` applies or is refused: for each keyword and each level kind, a value
other than the default either changes something observable after a short ``learn()`` or raises a ``ValueError`` that
names the keyword. A keyword added later without a rule in ``RULES`` fails ``test_every_keyword_has_a_rule``."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import inspect
import io
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import GoalMlpPolicy, HierarchicalSAC
from sb3_shiro.common.denormals import flush_denormal_enabled
from sb3_shiro.hsac.config import DEFAULTS
from sb3_shiro.learners import LEARNER_KINDS

th.set_num_threads(1)
POINT = "ShiroPointMaze-v0"
STEPS = 60
#: The short run every rule is tried on: both levels of one kind, learned temperatures where the kind has them.
BASE = dict(learning_starts=30, batch_size=8, buffer_size=300, subgoal_freq=5, kl_interval=2, kl_probe_size=8, seed=0)
BASE["policy_kwargs"] = dict(net_arch=[4])


def base_variant(kind: str) -> str:
    return f"shiro-bl-learned+high={kind}+low={kind}"


class _Record(BaseCallback):
    """What ``learn`` did beyond the parameters: whether subnormals were flushed while it ran."""

    def _on_training_start(self) -> None:
        self.model.seen_flush_denormal = flush_denormal_enabled()

    def _on_step(self) -> bool:
        return True


def fingerprint(model: HierarchicalSAC) -> str:
    """A hash of what a short run leaves: both levels' parameters, buffers and optimiser states, both replay buffers,
    the counters, the KL measurements and probe, the last losses, the resolved correction settings, and what was
    printed."""
    h = hashlib.sha256()

    def add(value: Any) -> None:
        if isinstance(value, th.Tensor):
            h.update(str(tuple(value.shape)).encode() + value.detach().cpu().contiguous().numpy().tobytes())
        else:
            h.update(repr(value).encode())

    for level in ("high", "low"):
        learner = getattr(model.policy, level)
        for name, value in learner.state_dict().items():
            add(name)
            add(value)
        for name, opt in sorted(learner.optimizers().items()):
            for i, state in sorted(opt.state_dict()["state"].items()):
                for key, value in sorted(state.items()):
                    add((level, name, i, key))
                    add(value if isinstance(value, th.Tensor) else th.as_tensor(value))
    for buffer in (model.replay_buffer, model.high_replay_buffer):
        for field in buffer.FIELDS:
            add(getattr(buffer, field)[: buffer.size()])
    add((model.num_timesteps, model._n_updates, model.n_kl_measurements, model.last_low_kl, model.kl_probe))
    add(sorted(model.last_train_stats.items()))  # the losses: a Huber critic's steps can saturate where its loss does not
    add((model._correction_fitness, model._correction_precision, model.seen_flush_denormal, model.printed))
    return h.hexdigest()


@dataclasses.dataclass(frozen=True)
class Rule:
    """How to try a keyword: a value other than its default (per level kind), and what to look at."""

    value: Any
    observe: Callable[[HierarchicalSAC], Any] = fingerprint
    learn: bool = True

    def value_for(self, kind: str) -> Any:
        return self.value(kind) if callable(self.value) and not isinstance(self.value, type) else self.value


#: Keywords that take no other value worth trying here, and why.
EXEMPT = {
    "self": "not a keyword",
    "policy": "required (no default): 'GoalMlp' and GoalMlpPolicy are one policy; test_api checks both",
    "env": "required (no default)",
}
if not th.cuda.is_available():
    EXEMPT["device"] = "'cpu' is what 'auto' picks on a machine without a GPU; no other device exists here"

_OTHER = {"sac": "td3", "td3": "sac", "crossq": "tqc", "tqc": "crossq"}
RULES: dict[str, Rule] = {
    "variant": Rule(lambda kind: "shiro-hl" if kind == "td3" else "shiro-bl"),
    "reference": Rule("shiro-code"),
    "learning_rate": Rule(3e-3),
    "actor_learning_rate": Rule(3e-3),
    "ent_coef_learning_rate": Rule(1e-2),
    "buffer_size": Rule(40),
    "high_buffer_size": Rule(3),
    "learning_starts": Rule(20),
    "batch_size": Rule(4),
    "high_batch_size": Rule(4),
    "tau": Rule(0.05),
    "gamma": Rule(0.9),
    "train_freq": Rule(2),
    "gradient_steps": Rule(2),
    "subgoal_freq": Rule(3),
    "high_train_freq": Rule(2),
    "high_gradient_steps": Rule(2),
    "high_learner": Rule(lambda kind: _OTHER[kind]),
    "low_learner": Rule(lambda kind: _OTHER[kind]),
    "high_learner_kwargs": Rule(dict(n_critics=3)),
    "low_learner_kwargs": Rule(dict(n_critics=3)),
    "high_ent_coef": Rule(0.5),
    "low_ent_coef": Rule(0.05),
    "high_target_entropy": Rule(-1.0),
    "low_target_entropy": Rule(-1.0),
    "high_noise_std": Rule(0.3),
    "low_noise_std": Rule(0.3),
    "target_policy_noise": Rule(0.05),
    "target_noise_clip": Rule(0.1),
    "policy_delay": Rule(3),
    "critic_loss": Rule("mse"),
    "high_reward_scale": Rule(0.5),
    "low_reward_scale": Rule(2.0),
    "off_policy_correction": Rule(False),
    "n_candidates": Rule(4),
    # a TD3 low level's "auto" is already "mean"; its only other value is refused (no likelihood)
    "correction_fitness": Rule(lambda kind: "log_prob" if kind == "td3" else "mean"),
    # bfloat16 scores pick float32's winner here by design: what shows is the precision the correction runs in
    "correction_precision": Rule("bfloat16"),
    "subgoal_indices": Rule([0]),
    "subgoal_limits": Rule([5.0, 5.0]),
    "subgoal_key": Rule("achieved_goal"),
    "low_zero_xy": Rule(True),
    "low_next_subgoal": Rule("new"),
    "low_kl_coef": Rule(0.5),
    "low_kl_target": Rule(1e-3),
    "low_kl_multiplier_lr": Rule(0.05),
    "kl_interval": Rule(0),
    "kl_probe_size": Rule(4),
    "flush_denormal": Rule(False),
    "policy_kwargs": Rule(dict(net_arch=[6])),
    "stats_window_size": Rule(5, observe=lambda model: model.ep_info_buffer.maxlen),
    "tensorboard_log": Rule("TMP", observe=lambda model: model.tensorboard_log is not None and model.logger.dir),
    "verbose": Rule(1),
    "seed": Rule(1),
    "device": Rule("cpu", observe=lambda model: model.device.type),
    "_init_setup_model": Rule(False, observe=lambda model: getattr(model, "policy", None) is None, learn=False),
}


def build_and_run(kind: str, tmp_path, **kw: Any) -> HierarchicalSAC:
    """The short run of ``kind`` with ``kw`` over ``BASE``; what it printed is kept as ``model.printed``."""
    kw = {key: str(tmp_path / "tb") if value == "TMP" else value for key, value in kw.items()}
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        model = HierarchicalSAC("GoalMlp", POINT, **{"variant": base_variant(kind), **BASE, **kw})
        if kw.get("_init_setup_model", True):
            model.learn(STEPS, callback=_Record())
    model.printed = printed.getvalue()
    return model


def test_every_keyword_has_a_rule():
    keywords = set(inspect.signature(HierarchicalSAC.__init__).parameters)
    assert keywords - set(RULES) - set(EXEMPT) == set(), "keywords without a rule: add one to RULES"
    assert set(RULES) - keywords == set(), "rules of no keyword"


def test_the_signature_defaults_are_the_settings_table():
    """The level settings' defaults are written once (``hsac.config.SETTINGS``, from ``LevelSpec``): the signature's
    are the same values."""
    signature = inspect.signature(HierarchicalSAC.__init__).parameters
    assert {key: signature[key].default for key in DEFAULTS} == DEFAULTS


@pytest.mark.parametrize("kind", LEARNER_KINDS)
def test_every_keyword_applies_or_is_refused_by_name(kind, tmp_path):
    base = build_and_run(kind, tmp_path)
    unread = []
    for keyword, rule in RULES.items():
        if keyword in EXEMPT:
            continue
        value = rule.value_for(kind)
        assert value != inspect.signature(HierarchicalSAC.__init__).parameters[keyword].default, keyword
        try:
            model = build_and_run(kind, tmp_path / keyword, **{keyword: value})
        except ValueError as err:
            assert keyword in str(err), f"{keyword}={value!r} on {kind} levels is refused without naming it: {err}"
            continue
        if rule.observe(model) == rule.observe(base):
            unread.append(f"{keyword}={value!r}")
    assert not unread, f"on {kind} levels, taken and changing nothing observable: {', '.join(unread)}"


def test_policy_delay_on_an_all_sac_hierarchy_is_refused_naming_the_levels():
    with pytest.raises(
        ValueError, match=r"policy_delay=3 applies to a TD3 level, .* the high level is SAC .* no level reads it"
    ):
        HierarchicalSAC("GoalMlp", POINT, variant="shiro-bl-learned", policy_delay=3, **BASE)
    model = HierarchicalSAC("GoalMlp", POINT, variant="shiro-bl-learned+code", policy_delay=3, **BASE)
    assert model.policy.high.policy_delay == model.policy.low.policy_delay == 3, "SHIRO's code's SAC levels read it"


@pytest.mark.parametrize("name", ["shiro-hl-learned+code", "shiro-hl-learned+low=tqc", "hiro+high=sac+low=crossq+code"])
def test_a_variant_name_builds_the_model_its_keywords_and_the_command_line_build(name, tmp_path):
    """``HierarchicalSAC(variant=NAME)`` is the model the command line's run of NAME builds, and the model of the
    preset with the keywords the name's modifiers stand for."""
    from sb3_shiro.hsac.config import parse_variant
    from sb3_shiro.run_setup import build_env, build_model

    preset, keywords = parse_variant(name)
    common = dict(learning_starts=30, seed=0, policy_kwargs=dict(net_arch=[8]))
    by_name = HierarchicalSAC("GoalMlp", POINT, variant=name, **common).learn(STEPS)
    by_keywords = HierarchicalSAC("GoalMlp", POINT, variant=preset, **keywords, **common).learn(STEPS)
    config = dict(variant=name, env=POINT, seed=0, n_envs=1, learning_starts=30, device="auto", net_arch=[8])
    by_command_line = build_model(config, build_env(config)).learn(STEPS)
    for model in (by_keywords, by_command_line):
        assert model.level_options == by_name.level_options and model.reference == by_name.reference
        for level in ("high", "low"):
            ours, theirs = getattr(by_name.policy, level), getattr(model.policy, level)
            assert ours.spec == theirs.spec
            for (key, a), b in zip(ours.state_dict().items(), theirs.state_dict().values()):
                if isinstance(a, th.Tensor):
                    np.testing.assert_array_equal(a.numpy(), b.numpy(), err_msg=f"{level}.{key}")


def test_goal_mlp_by_class_is_the_alias():
    assert HierarchicalSAC.policy_aliases["GoalMlp"] is GoalMlpPolicy
