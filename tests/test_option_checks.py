"""Every public option of ``HierarchicalSAC`` and ``LevelSpec`` is checked where the model is built: a bad value is
refused naming the keyword and the value (nothing truncated, turned into a default or dropped unread), and the
valid boundary values are taken."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.utils import LinearSchedule
from toy_env import OpenPlaneGoalEnv

from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.levels import SHIRO_CODE_ACTOR
from sb3_shiro.learners.spec import DEFAULT_KL_MULTIPLIER_LR, LevelSpec

th.set_num_threads(1)

TOY_KW = dict(subgoal_indices=[0, 1], subgoal_limits=[5, 5], buffer_size=100, policy_kwargs=dict(net_arch=[8]))


def model(**kw) -> HierarchicalSAC:
    return HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv(), **{**TOY_KW, **kw})


def spec(**kw) -> LevelSpec:
    return LevelSpec(
        **{**dict(kind="sac", obs_dim=4, action_dim=2, net_arch=[8], gamma=0.99, actor_lr=1e-3, critic_lr=1e-3), **kw}
    )


# ------------------------------------------------------------------------------------------------
# 1. +code: an explicit actor size wins
def test_code_mode_keeps_an_explicit_pi():
    arch = dict(net_arch=dict(pi=[300, 300], qf=[300, 300]))
    code = model(variant="shiro-bl", reference="shiro-code", policy_kwargs=arch)
    for level in ("high", "low"):
        assert getattr(code.policy, level).spec.actor_layers == (300, 300)
        assert getattr(code.policy, level).spec.net_arch == (300, 300)
    # a level's own pi/qf dict wins for that level; the other keeps the code's size for the paper's list
    one = model(
        variant="shiro-bl",
        reference="shiro-code",
        policy_kwargs=dict(net_arch=[300, 300], low_net_arch=dict(pi=[300, 300], qf=[64])),
    )
    assert one.policy.high.spec.actor_layers == SHIRO_CODE_ACTOR and one.policy.high.spec.net_arch == (300, 300)
    assert one.policy.low.spec.actor_layers == (300, 300) and one.policy.low.spec.net_arch == (64,)


def test_code_mode_default_actor_is_the_codes():
    default = model(variant="shiro-bl", reference="shiro-code", policy_kwargs=None)
    for level in ("high", "low"):
        s = getattr(default.policy, level).spec
        assert s.actor_layers == SHIRO_CODE_ACTOR and s.net_arch == (300, 300)
    listed = model(variant="shiro-bl", reference="shiro-code", policy_kwargs=dict(net_arch=[300, 300]))
    assert listed.policy.high.spec.actor_layers == SHIRO_CODE_ACTOR, "a list of the paper's size is the default's"
    paper = model(variant="shiro-bl", policy_kwargs=dict(net_arch=[300, 300]))
    assert paper.policy.high.spec.actor_layers == (300, 300)


# ------------------------------------------------------------------------------------------------
# 2. counts: integers, at least their minimum; None is the default
COUNTS = {
    "buffer_size": 1,
    "batch_size": 1,
    "learning_starts": 0,
    "subgoal_freq": 1,
    "high_buffer_size": 1,
    "high_batch_size": 1,
    "high_train_freq": 1,
    "high_gradient_steps": 1,
    "policy_delay": 1,
    "n_candidates": 2,
    "kl_interval": 0,
    "kl_probe_size": 1,
}


@pytest.mark.parametrize("name", COUNTS)
@pytest.mark.parametrize("value", [2.5, 1.9, 3.9, math.nan, math.inf])
def test_non_integer_counts_are_refused(name, value):
    with pytest.raises(ValueError, match=f"{name} must be an integer, got {value!r}"):
        model(**{name: value})


@pytest.mark.parametrize("name", COUNTS)
@pytest.mark.parametrize("value", [True, "10", [3]])
def test_counts_of_another_type_are_refused(name, value):
    with pytest.raises(TypeError, match=f"{name} must be an integer, got"):
        model(**{name: value})


@pytest.mark.parametrize("name", COUNTS)
def test_counts_below_their_minimum_are_refused(name):
    minimum = COUNTS[name]
    with pytest.raises(ValueError, match=f"{name} must be >= {minimum}.*got {minimum - 1}"):
        model(**{name: minimum - 1})


def test_explicit_zero_is_not_the_default():
    for name in ("high_buffer_size", "high_batch_size", "high_train_freq"):
        with pytest.raises(ValueError, match=f"{name} must be >= 1, got 0"):
            model(**{name: 0})


def test_counts_at_their_minimum_and_numpy_integers_are_taken():
    m = model(learning_starts=0, subgoal_freq=1, high_gradient_steps=1, policy_delay=1, n_candidates=2, kl_interval=0)
    assert (m.learning_starts, m.subgoal_freq, m.high_train_freq, m.n_candidates, m.kl_interval) == (0, 1, 1, 2, 0)
    m = model(subgoal_freq=np.int64(5), n_candidates=np.int32(3), high_batch_size=np.int64(7), kl_probe_size=np.int64(9))
    assert (m.subgoal_freq, m.high_train_freq, m.n_candidates, m.high_batch_size, m.kl_probe_size) == (5, 5, 3, 7, 9)
    assert all(type(v) is int for v in (m.subgoal_freq, m.high_train_freq, m.n_candidates, m.high_batch_size))
    # None: the default named; a whole float (YAML's !!float 1e3) loses nothing
    m = model(high_buffer_size=None, high_batch_size=None, high_train_freq=None, buffer_size=1e3, batch_size=32)
    assert (m.high_buffer_size, m.high_batch_size, m.high_train_freq) == (1000, 32, 10)
    assert type(m.buffer_size) is int and type(m.high_buffer_size) is int


def test_set_kl_measurement_refuses_non_integers():
    m = model()
    with pytest.raises(ValueError, match="kl_probe_size must be an integer, got 3.5"):
        m.set_kl_measurement(probe_size=3.5)
    with pytest.raises(ValueError, match="kl_interval must be an integer, got 2.5"):
        m.set_kl_measurement(interval=2.5)
    with pytest.raises(TypeError, match="kl_interval must be an integer, got True"):
        m.set_kl_measurement(interval=True)
    m.set_kl_measurement(interval=np.int64(0), probe_size=1)
    assert (m.kl_interval, m.kl_probe_size) == (0, 1)


# ------------------------------------------------------------------------------------------------
# 3. switches: real bools
@pytest.mark.parametrize("name", ["off_policy_correction", "low_zero_xy", "flush_denormal"])
@pytest.mark.parametrize("value", ["no", "False", 0, 1, None])
def test_switches_must_be_bools(name, value):
    with pytest.raises(TypeError, match=f"{name} must be True or False, got {value!r}"):
        model(**{name: value})


def test_numpy_bools_are_taken():
    m = model(off_policy_correction=np.bool_(False), flush_denormal=np.bool_(True), low_zero_xy=np.bool_(False))
    assert m.off_policy_correction is False and m.flush_denormal is True and m.low_zero_xy is False


# ------------------------------------------------------------------------------------------------
# 4. gamma, tau, n_critics
@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(gamma=1.01), r"gamma must be a finite number in \[0, 1\], got 1.01"),
        (dict(gamma=-0.1), r"gamma must be a finite number in \[0, 1\], got -0.1"),
        (dict(gamma=math.nan), r"gamma must be a finite number in \[0, 1\], got nan"),
        (dict(tau=0.0), r"tau must be a finite number in \(0, 1\], got 0.0"),
        (dict(tau=1.5), r"tau must be a finite number in \(0, 1\], got 1.5"),
        (dict(tau=math.inf), r"tau must be a finite number in \(0, 1\], got inf"),
        (dict(policy_kwargs=dict(net_arch=[8], n_critics=0)), "policy_kwargs' n_critics must be >= 1, got 0"),
        (dict(policy_kwargs=dict(net_arch=[8], n_critics=1.5)), "policy_kwargs' n_critics must be an integer, got 1.5"),
        (dict(low_learner_kwargs=dict(n_critics=0)), "low_learner_kwargs' n_critics must be >= 1, got 0"),
        (dict(high_learner_kwargs=dict(n_critics=2.5)), "high_learner_kwargs' n_critics must be an integer, got 2.5"),
    ],
)
def test_discount_polyak_and_critics_are_checked(kw, match):
    with pytest.raises(ValueError, match=match):
        model(**kw)


def test_gamma_tau_n_critics_bounds_are_taken():
    m = model(gamma=0.0, tau=1.0, policy_kwargs=dict(net_arch=[8], n_critics=1))
    assert m.policy.high.spec.gamma == 0.0 and m.policy.low.spec.tau == 1.0 and m.policy.low.spec.n_critics == 1
    m = model(gamma=1, low_learner_kwargs=dict(n_critics=np.int64(3)))
    assert m.policy.low.spec.gamma == 1.0 and m.policy.low.spec.n_critics == 3 and m.policy.high.spec.n_critics == 2


@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(gamma=2.0), ValueError, r"gamma must be a finite number in \[0, 1\]"),
        (dict(tau=0), ValueError, r"tau must be a finite number in \(0, 1\]"),
        (dict(n_critics=0), ValueError, "n_critics must be >= 1, got 0"),
        (dict(n_critics=True), TypeError, "n_critics must be an integer"),
        (dict(ent_coef_learning_rate=0.0), ValueError, "ent_coef_learning_rate must be a finite number > 0"),
        (dict(target_entropy="bogus"), ValueError, "target_entropy must be 'auto' or a finite number, got 'bogus'"),
        (dict(policy_delay=1.5), ValueError, "policy_delay must be an integer, got 1.5"),
        (dict(n_quantiles="5"), TypeError, "n_quantiles must be an integer, got '5'"),
    ],
)
def test_level_spec_checks(kw, error, match):
    with pytest.raises(error, match=match):
        spec(**kw)


def test_level_spec_bounds_are_taken():
    s = spec(gamma=0.0, tau=1.0, n_critics=np.int64(1))
    assert s.gamma == 0.0 and s.tau == 1.0 and s.n_critics == 1 and type(s.n_critics) is int
    assert spec(gamma=1.0).gamma == 1.0


# ------------------------------------------------------------------------------------------------
# 5. shared settings that only some kinds read: checked whatever the variant
@pytest.mark.parametrize(
    "variant, kw, match",
    [
        ("shiro-bl", dict(target_policy_noise=-0.1), "target_policy_noise must be a finite number >= 0, got -0.1"),
        ("shiro-bl", dict(target_policy_noise=math.nan), "target_policy_noise must be a finite number >= 0, got nan"),
        ("shiro-bl", dict(target_noise_clip=math.inf), "target_noise_clip must be a finite number >= 0, got inf"),
        ("shiro-bl", dict(policy_delay=0), "policy_delay must be >= 1, got 0"),
        ("shiro-bl", dict(policy_delay=1.5), "policy_delay must be an integer, got 1.5"),
        ("hiro", dict(ent_coef_learning_rate=0.0), "ent_coef_learning_rate must be a finite number > 0, got 0.0"),
        ("hiro", dict(ent_coef_learning_rate=-1e-4), "ent_coef_learning_rate must be a finite number > 0, got -0.0001"),
        ("hiro", dict(ent_coef_learning_rate=math.nan), "ent_coef_learning_rate must be a finite number > 0, got nan"),
        ("shiro-bl", dict(high_learner="crossq", low_learner="tqc", critic_loss="l1"), "critic_loss 'l1' unknown"),
    ],
)
def test_unread_shared_settings_are_still_checked(variant, kw, match):
    with pytest.raises(ValueError, match=match):
        model(variant=variant, **kw)


@pytest.mark.parametrize(
    "variant, kw, named",
    [
        ("shiro-bl", dict(target_policy_noise=0.0), "target_policy_noise=0.0 applies to a TD3 level"),
        ("shiro-bl", dict(target_noise_clip=0.1), "target_noise_clip=0.1 applies to a TD3 level"),
        ("shiro-bl", dict(policy_delay=1), "policy_delay=1 applies to a TD3 level, or a SAC level with reference="),
        ("hiro", dict(ent_coef_learning_rate=1e-3), "ent_coef_learning_rate=0.001 applies to a SAC level (SAC, CrossQ"),
        ("shiro-hl", dict(ent_coef_learning_rate=1e-3), "with a learned temperature, and the high level is SAC (temperature"),
        ("shiro-bl+high=crossq+low=tqc", dict(critic_loss="mse"), "critic_loss='mse' applies to a SAC or TD3 level"),
        ("shiro-bl+high=crossq+low=crossq", dict(tau=0.01), "tau=0.01 applies to a SAC, TD3 or TQC level"),
    ],
)
def test_shared_settings_no_level_reads_are_refused_by_name(variant, kw, named):
    """A value other than the default that no level of the hierarchy would read is refused, naming the setting,
    what it applies to and the levels; the default itself, given, changes nothing and is taken."""
    with pytest.raises(ValueError, match=re.escape(named)):
        model(variant=variant, **kw)
    with pytest.raises(ValueError, match="no level reads it"):
        model(variant=variant, **kw)
    defaults = dict(target_policy_noise=0.2, target_noise_clip=0.5, policy_delay=2, ent_coef_learning_rate=3e-5)
    m = model(variant="shiro-bl", **defaults, critic_loss="huber", tau=0.005)
    assert (m.target_policy_noise, m.target_noise_clip, m.policy_delay) == (0.2, 0.5, 2)


def test_shared_settings_apply_where_one_level_reads_them():
    m = model(variant="shiro-hl", policy_delay=3, target_policy_noise=0.1)  # the TD3 low level reads them
    assert m.policy.low.policy_delay == 3 and m.policy.high.policy_delay == 1
    m = model(variant="shiro-bl", reference="shiro-code", policy_delay=3)  # SHIRO's code's SAC levels read it
    assert m.policy.low.policy_delay == 3 and m.policy.high.policy_delay == 3


# ------------------------------------------------------------------------------------------------
# 6. target entropy, warm-up, reward scales
def test_bad_target_entropy_is_named():
    with pytest.raises(ValueError, match="high_target_entropy must be 'auto' or a finite number, got 'bogus'"):
        model(high_target_entropy="bogus")
    with pytest.raises(ValueError, match="low_target_entropy must be 'auto' or a finite number, got inf"):
        model(variant="shiro-bl", low_target_entropy=math.inf)
    with pytest.raises(ValueError, match="high_ent_coef 'auto_x'"):
        model(high_ent_coef="auto_x")
    with pytest.raises(ValueError, match="low_noise_std must be a finite number >= 0, got -1.0"):
        model(variant="hiro", low_noise_std=-1.0)
    m = model(high_target_entropy=-1.5)
    assert m.policy.high.target_entropy == -1.5


def test_negative_learning_starts_is_refused():
    with pytest.raises(ValueError, match="learning_starts must be >= 0, got -1"):
        model(learning_starts=-1)
    assert model(learning_starts=0).learning_starts == 0


@pytest.mark.parametrize("name", ["high_reward_scale", "low_reward_scale"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_reward_scales_are_refused(name, value):
    with pytest.raises(ValueError, match=f"{name} must be a finite number, got {value!r}"):
        model(**{name: value})


def test_finite_reward_scales_are_taken():
    m = model(high_reward_scale=np.float32(0.5), low_reward_scale=0)
    assert (m.high_reward_scale, m.low_reward_scale) == (0.5, 0.0) and type(m.high_reward_scale) is float


# ------------------------------------------------------------------------------------------------
# SB3's own options, checked up front (SB3 fails late inside learn, or never trains)
@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(learning_rate=math.inf), ValueError, "learning_rate must be a finite number >= 0, got inf"),
        (dict(actor_learning_rate=math.nan), ValueError, "actor_learning_rate must be a finite number >= 0, got nan"),
        (dict(learning_rate=-1e-3), ValueError, "learning_rate must be a finite number >= 0, got -0.001"),
        (dict(learning_rate=True), TypeError, "learning_rate must be a number, got True"),
        (dict(learning_rate=lambda p: p - 0.5), ValueError, "learning_rate's value at progress_remaining=0 must be"),
        (dict(actor_learning_rate=lambda p: 1e-4 / p), ZeroDivisionError, "division by zero"),
        (dict(train_freq=0), ValueError, "train_freq must be >= 1, got 0"),
        (dict(train_freq=(0, "step")), ValueError, "train_freq must be >= 1, got 0"),
        (dict(train_freq=(1, "step", 2)), ValueError, "train_freq must be an int or a \\(count"),
        (dict(gradient_steps=0), ValueError, "gradient_steps must be >= 1, or -1 .* 0 never trains"),
        (dict(gradient_steps=-5), ValueError, "gradient_steps must be >= -1, got -5"),
        (dict(gradient_steps=1.5), ValueError, "gradient_steps must be an integer, got 1.5"),
        (dict(gradient_steps="2"), TypeError, "gradient_steps must be an integer, got '2'"),
        (dict(seed="0"), TypeError, "seed must be an integer, got '0'"),
        (dict(seed=2**32), ValueError, "seed must be below 2\\*\\*32"),
        (dict(verbose="yes"), TypeError, "verbose must be an integer, got 'yes'"),
        (dict(low_kl_coef=True), ValueError, "low_kl_coef must be a non-negative finite number"),
        (dict(low_kl_target=-1.0), ValueError, "low_kl_target must be a positive finite number"),
        (
            dict(low_kl_coef=1.0, low_kl_target=0.1),
            ValueError,
            "low_kl_coef \\(1.0\\) and low_kl_target \\(0.1\\) are alternatives",
        ),
    ],
)
def test_sb3_and_kl_options_are_checked_by_name(kw, error, match):
    with pytest.raises(error, match=match):
        model(**kw)


def test_valid_sb3_and_kl_options_are_taken_as_given():
    schedule = LinearSchedule(1e-3, 0.0, 1.0)  # rl-zoo3's lin_1e-3: 0 at the end
    m = model(learning_rate=schedule, gradient_steps=-1, train_freq=(1, "episode"), seed=np.int64(2**32 - 1), verbose=True)
    assert m.learning_rate is schedule and m.gradient_steps == -1 and m.train_freq.frequency == 1
    assert m.seed == 2**32 - 1 and type(m.seed) is int and m.verbose is True
    m = model(learning_rate=0.0, actor_learning_rate=0, low_kl_coef=np.float32(2))  # 0: rl-zoo3's enjoy loads with it
    assert m.low_kl_coef == 2.0 and type(m.low_kl_coef) is float and m.policy.low.spec.kl_coef == 2.0


def test_a_kl_multiplier_rate_without_a_target_is_refused_and_a_saved_one_loads(tmp_path):
    """Unused without low_kl_target: refused where the model is built (the default, in any float type, is taken);
    a model saved with one before this refusal still loads."""
    with pytest.raises(ValueError, match=r"low_kl_multiplier_lr=0.05 applies to the low level under low_kl_target, and no"):
        model(low_kl_multiplier_lr=0.05)
    m = model(low_kl_multiplier_lr=np.float32(DEFAULT_KL_MULTIPLIER_LR))
    m.low_kl_multiplier_lr = 0.05  # as a model of an earlier version saved it
    m.save(tmp_path / "m.zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert HierarchicalSAC.load(tmp_path / "m.zip").low_kl_multiplier_lr == 0.05
    with pytest.raises(ValueError, match="low_kl_multiplier_lr=0.02 applies to the low level under low_kl_target"):
        HierarchicalSAC.load(tmp_path / "m.zip", low_kl_multiplier_lr=0.02)


def test_learn_refuses_a_log_interval_below_one():
    with pytest.raises(ValueError, match="log_interval must be >= 1, got 0"):
        model(learning_starts=10).learn(60, log_interval=0)


# ------------------------------------------------------------------------------------------------
# load(**kwargs): SB3 sets them as attributes; the checks still apply, and the subgoals stay as saved
def test_load_checks_its_keywords_and_keeps_the_saved_subgoals(tmp_path):
    path = str(tmp_path / "m.zip")
    model(subgoal_freq=4).save(path)
    same = HierarchicalSAC.load(path, subgoal_freq=4, subgoal_indices=(0, 1), subgoal_limits=[5.0, 5.0], batch_size=32)
    assert (same.subgoal_freq, same.batch_size) == (4, 32)
    assert not hasattr(same, "subgoal_limits")
    for key, value in (("subgoal_freq", 5), ("subgoal_indices", [1]), ("subgoal_limits", [2.0, 2.0])):
        with pytest.raises(ValueError, match=f"load cannot change {key} \\(saved: "):
            HierarchicalSAC.load(path, **{key: value})
    with pytest.raises(ValueError, match="batch_size must be >= 1, got 0"):
        HierarchicalSAC.load(path, batch_size=0)
    one = str(tmp_path / "one.zip")
    model(subgoal_indices=[0], subgoal_limits=5).save(one)  # one number: saved as a list, taken again as given
    assert HierarchicalSAC.load(one, subgoal_indices=(0,), subgoal_limits=5.0).subgoal_high == [5.0]
    # rl-zoo3's enjoy loads with a learning rate of 0
    assert HierarchicalSAC.load(one, custom_objects={"learning_rate": 0.0}).learning_rate == 0.0


@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(kl_interval=-1), ValueError, "kl_interval must be >= 0, got -1"),
        (dict(kl_interval=2.5), ValueError, "kl_interval must be an integer, got 2.5"),
        (dict(kl_probe_size=0), ValueError, "kl_probe_size must be >= 1, got 0"),
        (dict(kl_probe_size="64"), TypeError, "kl_probe_size must be an integer, got '64'"),
    ],
)
def test_load_checks_the_kl_measurement_keywords(tmp_path, kw, error, match):
    """rl-zoo3 passes a run's hyperparameters to load: a bad KL interval would switch the logging off silently."""
    path = str(tmp_path / "m.zip")
    model().save(path)
    with pytest.raises(error, match=match):
        HierarchicalSAC.load(path, **kw)
    loaded = HierarchicalSAC.load(path, kl_interval=np.int64(3), kl_probe_size=32.0)
    assert (loaded.kl_interval, loaded.kl_probe_size) == (3, 32) and type(loaded.kl_probe_size) is int


def test_load_takes_the_saved_levels_keywords_and_refuses_changed_ones(tmp_path):
    """SB3 would set them as attributes that nothing reads (the levels are built in the constructor): equal to the
    saved ones (by meaning) they are taken, as the zoo passes a run's hyperparameters again; changed, refused."""
    path = str(tmp_path / "m.zip")
    model(variant="shiro-hl-learned", low_noise_std=0.5).save(path)
    same = HierarchicalSAC.load(
        path,
        high_learner="sac",
        high_ent_coef="auto",  # "auto_1.0" by meaning
        high_target_entropy=None,  # not given
        low_noise_std=np.float32(0.5),
        low_learner_kwargs={},
        reference="paper",
        low_zero_xy=False,
    )
    assert same.level_options["high"]["ent_coef"] == "auto_1.0" and same.level_options["low"]["noise_std"] == 0.5
    assert not hasattr(same, "high_ent_coef") and not hasattr(same, "low_learner")
    refused = [
        (dict(high_ent_coef=0.5), "high_ent_coef (saved: 'auto_1.0', given: 0.5)"),
        (dict(high_learner="td3"), "high_learner (saved: 'sac', given: 'td3')"),
        (dict(low_learner="crossq"), "low_learner (saved: 'td3', given: 'crossq')"),
        (dict(high_noise_std=1.0), "high_noise_std (saved: none, a SAC level, given: 1.0)"),
        (dict(low_noise_std=1.0), "low_noise_std (saved: 0.5, given: 1.0)"),
        (dict(high_target_entropy=-3), "high_target_entropy (saved: 'auto', given: -3)"),
        (dict(low_learner_kwargs={"x": 1}), "low_learner_kwargs (saved: {}, given: {'x': 1})"),
        (dict(reference="shiro-code"), "reference (saved: 'paper', given: 'shiro-code')"),
        (dict(low_zero_xy=True), "low_zero_xy (saved: False, given: True)"),
    ]
    for kw, named in refused:
        with pytest.raises(ValueError, match=re.escape(f"load cannot change {named}")):
            HierarchicalSAC.load(path, **kw)
    with pytest.raises(ValueError, match=re.escape("high_ent_coef 'bogus': expected 'auto', 'auto_<float>' or a float")):
        HierarchicalSAC.load(path, high_ent_coef="bogus")
    with pytest.raises(TypeError, match=re.escape("load got keywords that are no option of HierarchicalSAC: ['gama']")):
        HierarchicalSAC.load(path, gama=0.5)


@pytest.mark.parametrize(
    "key, value",
    [("optimizer_class", th.optim.SGD), ("optimizer_kwargs", {"eps": 1e-5}), ("share_features_extractor", True)],
)
def test_sb3_policy_kwargs_the_levels_do_not_take_are_refused_by_name(key, value):
    """Each level's learner builds its own Adam optimisers and MLPs: SB3's policy options for them would be
    dropped, so they are refused, naming the keyword."""
    with pytest.raises(TypeError, match=f"unexpected keyword argument '{key}'"):
        model(policy_kwargs={"net_arch": [8], key: value})


# ------------------------------------------------------------------------------------------------
# LevelSpec's own checks: every refusal's whole message, the first and last legal value, the normal forms
def refused(message: str, **kw) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        spec(**kw)


@pytest.mark.parametrize(
    "field, bad, choices",
    [
        ("ent_coef_loss", "alpha2", ("log_alpha", "alpha")),
        ("actor_q", "max", ("min", "first")),
        ("actor_init", "orthogonal", ("default", "xavier")),
    ],
)
def test_level_spec_choices_take_each_rule_and_refuse_others(field, bad, choices):
    for good in choices:
        assert getattr(spec(**{field: good}), field) == good
    refused(f"{field} must be one of {choices}, got {bad!r}", **{field: bad})


def test_level_spec_kl_options():
    assert (spec(kl_coef=0.0, kl_target=1e-3).kl_target, spec(kl_coef=2).kl_coef) == (1e-3, 2.0)
    refused("kl_target must be a positive finite number or None, got 0.0", kl_target=0.0)
    refused(
        "kl_coef (0.5) and kl_target (0.1) are alternatives: a fixed penalty coefficient or a multiplier learned to "
        "meet the target; set one of them",
        kl_coef=0.5,
        kl_target=0.1,
    )
    refused("kl_multiplier_lr must be a positive finite number, got 0.0", kl_multiplier_lr=0.0)
    refused("kl_multiplier_lr must be a positive finite number, got 'fast'", kl_multiplier_lr="fast")
    from sb3_shiro.learners.spec import check_kl_options

    with pytest.raises(ValueError, match=r"^low_kl_target must be a positive"):
        check_kl_options(0.0, -1.0, 1e-2, prefix="low_")
    coefs = check_kl_options(np.float32(0.5), None, 1)
    assert coefs == (0.5, None, 1.0) and [type(v) for v in coefs] == [float, type(None), float]
    assert [type(v) for v in check_kl_options(0, 2, 1)] == [float, float, float]


def test_level_spec_temperature_forms():
    s = spec(ent_coef="auto_0.25")
    assert (s.ent_coef_start, s.learns_ent_coef, s.ent_coef) == (0.25, True, "auto_0.25")
    s = spec(ent_coef="0.5")
    assert (s.ent_coef_start, s.learns_ent_coef) == (0.5, False), "a number as text is a constant"
    assert (spec(ent_coef="auto").ent_coef_start, spec(ent_coef=2).learns_ent_coef) == (1.0, False)
    refused("ent_coef must be a positive finite number, got 0.0", ent_coef=0.0)
    refused("ent_coef must be a positive finite number, got 'auto_0'", ent_coef="auto_0")
    refused("ent_coef must be a positive finite number, got 'inf'", ent_coef="inf")
    with pytest.raises(TypeError, match=r"^ent_coef must be a number, got True \(bool\)$"):
        spec(ent_coef=True)


def test_level_spec_layers_are_int_tuples():
    s = spec(critic_net_arch=[np.int64(16), 8])
    assert s.critic_net_arch == (16, 8) and all(type(w) is int for w in s.critic_net_arch)
    assert spec(critic_net_arch=None).critic_net_arch is None
    with pytest.raises(ValueError, match=r"^critic_net_arch must be an integer, got 1\.5"):
        spec(critic_net_arch=[16, 1.5])


def test_level_spec_batch_norm_and_adam_bounds():
    assert spec(batch_norm_momentum=1.0).batch_norm_momentum == 1.0
    refused("batch_norm_momentum must lie in (0, 1], got 0.0", batch_norm_momentum=0.0)
    refused("batch_norm_momentum must lie in (0, 1], got 1.5", batch_norm_momentum=1.5)
    assert spec(batch_norm_eps=1e-12).batch_norm_eps == 1e-12
    refused("batch_norm_eps must be a positive finite number, got 0.0", batch_norm_eps=0.0)
    refused("batch_norm_eps must be a positive finite number, got inf", batch_norm_eps=math.inf)
    s = spec(adam_betas=[0, 0.999])
    assert s.adam_betas == (0.0, 0.999) and type(s.adam_betas) is tuple
    refused("adam_betas must be two numbers in [0, 1), got (0.9, 1.0)", adam_betas=(0.9, 1.0))
    refused("adam_betas must be two numbers in [0, 1), got (0.9,)", adam_betas=(0.9,))
    refused("adam_betas must be two numbers in [0, 1), got (0.5, 1.5)", adam_betas=(0.5, 1.5))


def test_level_spec_quantiles_and_sequences():
    assert spec(kind="tqc", n_quantiles=5, top_quantiles_to_drop_per_net=4).top_quantiles_to_drop_per_net == 4
    assert spec(kind="tqc", top_quantiles_to_drop_per_net=0).top_quantiles_to_drop_per_net == 0
    refused(
        "top_quantiles_to_drop_per_net (5) must be below n_quantiles (5): the target needs at least one quantile per critic",
        kind="tqc",
        n_quantiles=5,
        top_quantiles_to_drop_per_net=5,
    )
    s = spec(net_arch=[8, 8], actor_net_arch=[4], half_range=[1, 2])
    assert (s.net_arch, s.actor_net_arch, s.half_range) == ((8, 8), (4,), (1.0, 2.0))
    assert type(s.half_range[0]) is float and spec(half_range=None).half_range is None
