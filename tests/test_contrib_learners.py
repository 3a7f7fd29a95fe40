"""CrossQ and TQC learners in the hierarchy: sb3-contrib's defaults, BatchRenorm modes and running statistics,
the policy delay, option errors, the off-policy correction against a row-by-row reference, both kinds at either
level on the point maze and the Ant maze, per-level options by family, learner kwargs, save/load, subgoals in the
achieved goal and SB3's net_arch dict."""

from __future__ import annotations

import copy
import inspect
import math

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.torch_layers import BatchRenorm
from sb3_contrib.crossq.policies import CrossQPolicy
from sb3_contrib.tqc.policies import TQCPolicy
from sb3_contrib.tqc.tqc import TQC
from sb3_match import random_batch
from stable_baselines3.common.env_util import make_vec_env
from test_correction import IDX, LAYOUT, _random_batch, _ref_candidates, _ref_scores, segment_sample
from test_hsac import _rollout_actions, point_model, point_vec
from toy_env import OpenPlaneGoalEnv

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.hsac import HierarchicalSAC, correction
from sb3_shiro.hsac.correction import SegmentRows, relabel_subgoals, resolve_fitness, score_candidates
from sb3_shiro.hsac.policies import LowInputLayout
from sb3_shiro.learners import LEARNER_KINDS, LEARNERS, make_learner
from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.crossq import CrossQLearner
from sb3_shiro.learners.networks import eval_mode
from sb3_shiro.learners.spec import LevelSpec
from sb3_shiro.learners.tqc import TQCLearner

th.set_num_threads(1)

OBS_DIM, ACT_DIM = 5, 2
TOY_KW = dict(subgoal_indices=[0, 1], subgoal_limits=[5, 5], buffer_size=100, policy_kwargs=dict(net_arch=[8]))


def _crossq(obs_dim=OBS_DIM, net_arch=(16, 16), **kw) -> CrossQLearner:
    return CrossQLearner(LevelSpec("crossq", obs_dim, ACT_DIM, list(net_arch), 0.99, 1e-3, 1e-3, **kw))


def _tqc(obs_dim=OBS_DIM, net_arch=(16, 16), **kw) -> TQCLearner:
    return TQCLearner(LevelSpec("tqc", obs_dim, ACT_DIM, list(net_arch), 0.99, 1e-3, 1e-3, **kw))


def _batch(n=32, seed=0) -> LevelBatch:
    return random_batch(seed, n, OBS_DIM, ACT_DIM)


def _norms(module) -> list[BatchRenorm]:
    return [m for m in module.modules() if isinstance(m, BatchRenorm)]


def _norm_state(module) -> list[th.Tensor]:
    return [t.clone() for m in _norms(module) for t in (m.ra_mean, m.ra_var, m.steps)]


def _randomise_norms(module, seed=0) -> None:
    """Running statistics and affine weights far from the identity, so that eval mode visibly uses them."""
    g = th.Generator().manual_seed(seed)
    with th.no_grad():
        for m in _norms(module):
            m.ra_mean.copy_(th.randn(m.num_features, generator=g))
            m.ra_var.copy_(th.rand(m.num_features, generator=g) * 3 + 0.2)
            m.scale.copy_(th.rand(m.num_features, generator=g) + 0.5)
            m.bias.copy_(th.randn(m.num_features, generator=g) * 0.3)


def _params(module) -> list[th.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def _same(a, b) -> bool:
    return all(th.equal(x, y) for x, y in zip(a, b))


# ------------------------------------------------------------------------------------------------
# kinds, defaults
def test_kinds_and_families():
    assert LEARNER_KINDS == ("sac", "td3", "crossq", "tqc")
    assert [LEARNERS[k].family for k in LEARNER_KINDS] == ["sac", "td3", "sac", "sac"]
    common = dict(obs_dim=OBS_DIM, action_dim=ACT_DIM, net_arch=[8], gamma=0.99, actor_lr=1e-3, critic_lr=1e-3)
    assert isinstance(make_learner(LevelSpec("crossq", **common)), CrossQLearner)
    assert isinstance(make_learner(LevelSpec("tqc", **common)), TQCLearner)
    with pytest.raises(ValueError, match="learner kind 'droq' unknown"):
        make_learner(LevelSpec("droq", **common))


def _default(cls, name):
    return inspect.signature(cls).parameters[name].default


def test_crossq_defaults_are_sb3_contribs():
    learner = _crossq()
    assert learner.policy_delay == _default(__import__("sb3_contrib").CrossQ, "policy_delay") == 3
    assert learner.critic_loss_kind == "mse"  # sb3-contrib: 0.5 * sum of the critics' MSE
    for name in ("batch_norm_momentum", "batch_norm_eps", "renorm_warmup_steps"):
        assert _default(LevelSpec, name) == _default(CrossQPolicy, name), name
    norms = _norms(learner.actor) + _norms(learner.critic)
    assert len(_norms(learner.actor)) == 3 and len(_norms(learner.critic)) == 2 * 3  # before every linear layer
    assert all(m.momentum == 0.01 and m.eps == 0.001 and m.warmup_steps == 100_000 for m in norms)
    # sb3-contrib's policy: Adam betas (0.5, 0.999) for actor and critic; plain Adam for the temperature
    assert learner.actor_optimizer.param_groups[0]["betas"] == (0.5, 0.999)
    assert learner.critic_optimizer.param_groups[0]["betas"] == (0.5, 0.999)
    assert learner.ent_coef_optimizer.param_groups[0]["betas"] == (0.9, 0.999)
    assert learner.critic_target is None and "critic_target" not in dict(learner.named_children())
    assert learner.temperature == 1.0 and learner.learn_ent_coef  # "auto", as sb3-contrib
    # the actor's trunk ends with a BatchRenorm layer before its heads, as sb3-contrib's latent_pi
    assert isinstance(learner.actor.trunk[0], BatchRenorm) and isinstance(learner.actor.trunk[-1], BatchRenorm)


def test_tqc_defaults_are_sb3_contribs():
    learner = _tqc()
    assert learner.n_quantiles == _default(TQCPolicy, "n_quantiles") == 25
    assert learner.top_quantiles_to_drop_per_net == _default(TQC, "top_quantiles_to_drop_per_net") == 2
    assert learner.critic.n_critics == _default(TQCPolicy, "n_critics") == 2
    assert learner.n_target_quantiles == 2 * (25 - 2)
    assert learner.critic(th.zeros(4, OBS_DIM), th.zeros(4, ACT_DIM)).shape == (2, 4, 25)
    assert learner.critic_loss_kind == "quantile_huber" and learner.critic_target is not None


# ------------------------------------------------------------------------------------------------
# BatchRenorm modes and statistics, policy delay
def test_crossq_update_does_not_depend_on_the_mode_it_finds():
    """The update sets every BatchRenorm mode itself (sb3-contrib's order) and leaves them all in eval mode."""
    a = _crossq(renorm_warmup_steps=1)
    b = copy.deepcopy(a)
    a.train(True)
    b.train(False)
    for step in range(4):
        for learner in (a, b):
            th.manual_seed(step)
            learner.update(_batch(seed=step))
            assert not any(m.training for m in _norms(learner))
    assert _same(_params(a), _params(b)) and _same(_norm_state(a), _norm_state(b))


def test_crossq_running_statistics_move_only_in_updates():
    learner = _crossq()
    _randomise_norms(learner)
    obs = _batch().obs
    before = _norm_state(learner)
    learner.train(True)  # acting and the KL probe must not use (or move) the batch statistics even so
    with th.no_grad():
        stats = learner.policy_stats(obs)
        learner.act(obs[:1], deterministic=True)
    assert _same(before, _norm_state(learner))
    assert all(m.training for m in learner.modules()), "policy_stats restores the modes it found"
    with th.no_grad(), eval_mode(learner.actor):
        single = learner.policy_stats(obs[:1])  # one row alone: only the running statistics can normalise it
    assert th.allclose(single[0], stats[0][:1], atol=1e-6) and th.allclose(single[1], stats[1][:1], atol=1e-6)

    actor_steps = [int(m.steps) for m in _norms(learner.actor)]
    learner.update(_batch())  # update 1 of policy_delay 3: the critic's statistics move, the actor's do not
    assert [int(m.steps) for m in _norms(learner.actor)] == actor_steps
    assert all(int(m.steps) == 1 for m in _norms(learner.critic))
    learner.update(_batch(seed=1))
    learner.update(_batch(seed=2))  # the actor's update
    assert [int(m.steps) for m in _norms(learner.actor)] == [s + 1 for s in actor_steps]
    assert all(int(m.steps) == 3 for m in _norms(learner.critic))


def test_crossq_policy_delay_schedules_actor_and_temperature():
    learner = _crossq(policy_delay=2, ent_coef="auto_0.5")
    schedule = []
    for step in range(6):
        assert learner.updates_actor_next == (step % 2 == 1)
        actor, alpha = _params(learner.actor), learner.temperature
        out = learner.update(_batch(seed=step))
        moved = not _same(actor, _params(learner.actor))
        schedule.append(moved)
        assert moved == ("actor_loss" in out) == ("ent_coef_loss" in out) == (learner.temperature != alpha)
    assert schedule == [False, True] * 3 and learner.actor_updates == 3


@pytest.mark.parametrize(
    "make, kw, match",
    [
        (_crossq, dict(policy_delay=0), "policy_delay"),
        (_crossq, dict(batch_norm_momentum=0.0), "batch_norm_momentum"),
        (_crossq, dict(batch_norm_momentum=1.5), "batch_norm_momentum"),
        (_crossq, dict(batch_norm_eps=0.0), "batch_norm_eps"),
        (_crossq, dict(renorm_warmup_steps=-1), "renorm_warmup_steps"),
        (_crossq, dict(adam_betas=(0.5,)), "adam_betas"),
        (_crossq, dict(adam_betas=(0.5, 1.0)), "adam_betas"),
        (_crossq, dict(critic_net_arch=[64, 0]), "critic_net_arch"),
        (_crossq, dict(critic_loss="quantile_huber"), "critic_loss"),
        (_crossq, dict(ent_coef="auto_x"), "ent_coef"),
        (_tqc, dict(n_quantiles=0), "n_quantiles"),
        (_tqc, dict(top_quantiles_to_drop_per_net=-1), "top_quantiles_to_drop_per_net"),
        (_tqc, dict(n_quantiles=3, top_quantiles_to_drop_per_net=3), "below n_quantiles"),
    ],
)
def test_bad_options_raise(make, kw, match):
    with pytest.raises(ValueError, match=match):
        make(**kw)


def test_kl_of_a_crossq_actor_update():
    learner = _crossq(policy_delay=1)
    probe = _batch(64, seed=5).obs
    with th.no_grad():
        before = learner.policy_stats(probe)
        assert float(learner.kl(before, learner.policy_stats(probe))) == 0.0
    learner.update(_batch())
    with th.no_grad():
        kl = float(learner.kl(before, learner.policy_stats(probe)))
    assert math.isfinite(kl) and kl > 0


# ------------------------------------------------------------------------------------------------
# the off-policy correction
@pytest.mark.parametrize("chunk_rows", [1, 10_000])
@pytest.mark.parametrize("fitness", ["mean", "log_prob"])
def test_crossq_correction_equals_loop_reference(fitness, chunk_rows, monkeypatch):
    """A BatchRenorm first layer cannot be split: the concatenated inputs are scored in eval mode (running
    statistics, left untouched), as row by row, whatever mode the actor was in."""
    monkeypatch.setattr(correction, "CPU_CHUNK_ROWS", chunk_rows)
    th.manual_seed(0)
    low = _crossq(obs_dim=3 + 2, net_arch=(16, 8))
    _randomise_norms(low.actor)
    low.train(True)
    subgoals, seg_obs, seg_actions, seg_len, next_obs = _random_batch(b=5)
    cands = _ref_candidates(subgoals, seg_obs[:, 0, IDX], next_obs[:, IDX], correction_low(), correction_high(), 7, seed=3)
    before = _norm_state(low)
    batched = score_candidates(low, LAYOUT, cands, SegmentRows(seg_obs, seg_actions, seg_len), fitness)
    assert _same(before, _norm_state(low)) and all(m.training for m in low.modules())
    with eval_mode(low.actor):
        ref = _ref_scores(low, cands, seg_obs, seg_actions, seg_len, fitness)
    assert th.allclose(batched.double(), ref, rtol=1e-4, atol=1e-3)
    # the running statistics matter: with them reset the scores change
    fresh = copy.deepcopy(low)
    for m in _norms(fresh.actor):
        m.ra_mean.zero_()
        m.ra_var.fill_(1.0)
    assert not th.allclose(
        batched, score_candidates(fresh, LAYOUT, cands, SegmentRows(seg_obs, seg_actions, seg_len), fitness), rtol=1e-3
    )
    best, _ = correction.fast_scores(low, LAYOUT, cands, SegmentRows(seg_obs, seg_actions, seg_len), fitness)
    assert best.tolist() == ref.argmax(1).tolist()


def correction_low() -> th.Tensor:
    return th.tensor([-5.0, -5.0])


def correction_high() -> th.Tensor:
    return th.tensor([5.0, 5.0])


def test_tqc_correction_equals_loop_reference():
    th.manual_seed(0)
    low = _tqc(obs_dim=3 + 2, net_arch=(16, 8))
    subgoals, seg_obs, seg_actions, seg_len, next_obs = _random_batch(b=6, seed=4)
    th.manual_seed(11)
    res = relabel_subgoals(
        low,
        LAYOUT,
        segment_sample(subgoals, seg_obs, seg_actions, seg_len, next_obs),
        (correction_low(), correction_high()),
        10,
        "log_prob",
    )
    cands = _ref_candidates(subgoals, seg_obs[:, 0, IDX], next_obs[:, IDX], correction_low(), correction_high(), 10, seed=11)
    ref = _ref_scores(low, cands, seg_obs, seg_actions, seg_len, "log_prob")
    assert res.best_index.tolist() == ref.argmax(1).tolist()


def test_resolve_fitness_by_family():
    for learner in (_crossq(), _tqc()):
        assert resolve_fitness("auto", learner) == "log_prob"
        assert resolve_fitness("mean", learner) == "mean"


# ------------------------------------------------------------------------------------------------
# in the hierarchy
@pytest.mark.parametrize(
    "high, low", [("crossq", "tqc"), ("tqc", "crossq"), ("td3", "crossq"), ("sac", "tqc"), ("crossq", "td3"), ("tqc", "sac")]
)
def test_kinds_train_at_either_level_on_point_maze(high, low):
    model = point_model(high_learner=high, low_learner=low, kl_interval=2)
    assert (model.policy.high.kind, model.policy.low.kind) == (high, low)
    temps = {lvl: getattr(model.policy, lvl).temperature for lvl in ("high", "low")}
    model.learn(400)
    high_l, low_l = model.policy.high, model.policy.low
    assert low_l.n_updates == (400 - 100) // 2 and high_l.n_updates == low_l.n_updates // 5
    assert model._correction_fitness == ("mean" if low == "td3" else "log_prob")
    assert model.last_low_kl is not None and model.last_low_kl > 0 and math.isfinite(model.last_low_kl)
    for lvl, learner in (("high", high_l), ("low", low_l)):
        if learner.family == "sac":  # learned ("auto") temperature: it moves
            assert learner.temperature != temps[lvl] and math.isfinite(learner.temperature)
        assert all(th.isfinite(p).all() for p in learner.parameters())
    # evaluation does not move the running statistics (BatchRenorm in eval mode)
    before = _norm_state(model.policy)
    actions, _ = model.predict(model.env.reset(), deterministic=True)
    model.predict(model.env.reset(), deterministic=False)
    assert actions.shape == (2, 2) and np.all(np.abs(actions) <= 1)
    assert _same(before, _norm_state(model.policy))


@pytest.mark.parametrize("high, low", [("crossq", "tqc"), ("tqc", "crossq")])
def test_kinds_train_at_either_level_on_the_ant_maze(high, low):
    env = make_vec_env("ShiroAntMaze-v0", n_envs=1, seed=0)
    model = HierarchicalSAC(
        "GoalMlp",
        env,
        high_learner=high,
        low_learner=low,
        learning_starts=100,
        batch_size=16,
        buffer_size=1000,
        kl_interval=2,
        kl_probe_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        seed=0,
    )
    model.learn(250)
    assert model.policy.low.n_updates == 150 and model.policy.high.n_updates == 15
    assert model.last_low_kl is not None and math.isfinite(model.last_low_kl)
    assert all(math.isfinite(v) for v in model.last_train_stats.values())


def test_level_options_follow_the_family():
    toy = OpenPlaneGoalEnv(max_steps=20)
    model = HierarchicalSAC("GoalMlp", toy, variant="shiro-bl-learned", high_learner="tqc", low_learner="crossq", **TOY_KW)
    # the preset's temperatures go to the SAC-family kinds that replace its SAC levels
    assert model.policy.high.temperature == pytest.approx(1.0) and model.policy.high.learn_ent_coef
    assert model.policy.low.temperature == pytest.approx(0.1) and model.policy.low.learn_ent_coef
    model = HierarchicalSAC(
        "GoalMlp", toy, variant="hiro", low_learner="tqc", low_ent_coef="auto_0.2", low_target_entropy=-1.0, **TOY_KW
    )
    assert model.policy.low.temperature == pytest.approx(0.2) and model.policy.low.target_entropy == -1.0
    with pytest.raises(ValueError, match="low_noise_std applies to a TD3 level, but the low level is CrossQ"):
        HierarchicalSAC("GoalMlp", toy, low_learner="crossq", low_noise_std=0.5, **TOY_KW)
    with pytest.raises(
        ValueError, match=r"high_ent_coef applies to a SAC level \(SAC, CrossQ or TQC\), but the high level is TD3"
    ):
        HierarchicalSAC("GoalMlp", toy, variant="hiro", high_ent_coef=0.5, **TOY_KW)


def test_learner_kwargs_and_what_the_hierarchy_sets():
    toy = OpenPlaneGoalEnv(max_steps=20)
    model = HierarchicalSAC(
        "GoalMlp",
        toy,
        high_learner="tqc",
        low_learner="crossq",
        critic_loss="huber",
        tau=0.01,
        gamma=0.9,
        learning_rate=2e-3,
        actor_learning_rate=3e-4,
        ent_coef_learning_rate=1e-4,
        high_learner_kwargs=dict(n_quantiles=5, top_quantiles_to_drop_per_net=1, n_critics=3),
        low_learner_kwargs=dict(critic_net_arch=[12], policy_delay=2, renorm_warmup_steps=10),
        **TOY_KW,
    )
    high, low = model.policy.high, model.policy.low
    assert (high.n_quantiles, high.top_quantiles_to_drop_per_net, high.critic.n_critics) == (5, 1, 3)
    assert high.tau == 0.01 and high.gamma == 0.9 and low.gamma == 0.9
    assert low.policy_delay == 2 and [q[1].out_features for q in low.critic.q_networks] == [12, 12]
    assert all(m.warmup_steps == 10 for m in _norms(low))
    assert low.critic_loss_kind == "mse", "critic_loss is for SAC and TD3 levels; CrossQ keeps sb3-contrib's MSE"
    for learner in (high, low):
        assert learner.critic_optimizer.param_groups[0]["lr"] == 2e-3 and learner.actor_optimizer.param_groups[0]["lr"] == 3e-4
        assert learner.ent_coef_optimizer.param_groups[0]["lr"] == 1e-4
    assert model.policy.low.spec.critic_net_arch == (12,)
    model = HierarchicalSAC("GoalMlp", toy, low_learner="crossq", low_learner_kwargs=dict(critic_loss="huber"), **TOY_KW)
    assert model.policy.low.critic_loss_kind == "huber"


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(low_learner="crossq", low_learner_kwargs=dict(gamma=0.5)), "sets 'gamma', which HierarchicalSAC sets"),
        (dict(low_learner="tqc", low_learner_kwargs=dict(ent_coef=0.5)), "sets 'ent_coef'"),
        (dict(variant="hiro", low_learner_kwargs=dict(policy_delay=3)), "sets 'policy_delay'.*TD3 level"),
        (dict(high_learner="sac", high_learner_kwargs=dict(critic_loss="mse")), "sets 'critic_loss'.*SAC level"),
        (dict(low_learner="crossq", low_learner_kwargs=dict(n_quantiles=5)), "'n_quantiles' is not an option of the CrossQ"),
        (dict(low_learner="tqc", low_learner_kwargs=dict(adam_betas=(0.5, 0.9))), "'adam_betas' is not an option of the TQC"),
        (dict(low_learner="tqc", low_learner_kwargs=[("n_quantiles", 5)]), "must be a dict"),
        (
            dict(low_learner="tqc", low_learner_kwargs=dict(n_quantiles=2, top_quantiles_to_drop_per_net=2)),
            "below n_quantiles",
        ),
    ],
)
def test_bad_learner_kwargs_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv(max_steps=20), **TOY_KW, **kw)


def test_save_load_round_trip_with_crossq_and_tqc(tmp_path):
    model = point_model(high_learner="tqc", low_learner="crossq", low_learner_kwargs=dict(critic_net_arch=[24])).learn(300)
    model.save(tmp_path / "model.zip")
    loaded = HierarchicalSAC.load(tmp_path / "model.zip", env=point_vec(seed=1))
    assert (loaded.policy.high.kind, loaded.policy.low.kind) == ("tqc", "crossq")
    assert loaded.policy.low.critic.q_networks[0][1].out_features == 24
    for (a1, g1), (a2, g2) in zip(_rollout_actions(model), _rollout_actions(loaded)):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(g1, g2)
    for key, value in model.policy.state_dict().items():  # BatchRenorm running statistics and counters included
        other = loaded.policy.state_dict()[key]
        assert th.equal(value, other) if isinstance(value, th.Tensor) else value == other, key
    for lvl in ("high", "low"):
        src, dst = getattr(model.policy, lvl), getattr(loaded.policy, lvl)
        for name, opt in src.optimizers().items():
            assert str(opt.state_dict()) == str(dst.optimizers()[name].state_dict()), f"{lvl}.{name}"
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.policy.low.n_updates == model.policy.low.n_updates + 50


# ------------------------------------------------------------------------------------------------
# with subgoals in the achieved goal and SB3's net_arch dict
@pytest.mark.parametrize("kind", ["crossq", "tqc"])
def test_correction_with_subgoal_dims_outside_the_low_observation(kind):
    """subgoal_key='achieved_goal': the stored states are ``[observation, achieved_goal]`` and the low level reads the
    observation only (``low_obs_dim``); a CrossQ low level (unsplit BatchRenorm input) and a TQC one (split first
    layer) score and relabel as the row-by-row reference on those inputs."""
    from test_correction import OBS_DIM as CORR_OBS
    from test_correction import C, K

    th.manual_seed(0)
    low = _crossq(obs_dim=CORR_OBS + K, net_arch=(16, 8)) if kind == "crossq" else _tqc(obs_dim=CORR_OBS + K, net_arch=(16, 8))
    _randomise_norms(low.actor)
    subgoals, seg_obs, seg_actions, seg_len, next_obs = _random_batch(b=6, seed=5)
    g = th.Generator().manual_seed(6)
    achieved, next_achieved = th.randn(6, C, K, generator=g) * 3, th.randn(6, K, generator=g) * 3
    states, next_states = th.cat([seg_obs, achieved], -1), th.cat([next_obs, next_achieved], -1)
    idx = th.tensor([CORR_OBS, CORR_OBS + 1])  # the achieved goal's dims within a state
    lo, hi = correction_low(), correction_high()
    cands = _ref_candidates(subgoals, achieved[:, 0], next_achieved, lo, hi, 7, seed=3)
    with eval_mode(low.actor):
        ref = _ref_scores(low, cands, states, seg_actions, seg_len, "log_prob", idx=idx, low_obs_dim=CORR_OBS)
    scores = score_candidates(low, LowInputLayout(idx, CORR_OBS), cands, SegmentRows(states, seg_actions, seg_len), "log_prob")
    assert th.allclose(scores.double(), ref, rtol=1e-4, atol=1e-3)
    th.manual_seed(11)
    ref_cands = _ref_candidates(subgoals, achieved[:, 0], next_achieved, lo, hi, 10, seed=11)
    with eval_mode(low.actor):
        ref_best = _ref_scores(low, ref_cands, states, seg_actions, seg_len, "log_prob", idx=idx, low_obs_dim=CORR_OBS).argmax(
            1
        )
    th.manual_seed(11)
    res = relabel_subgoals(
        low,
        LowInputLayout(idx, CORR_OBS),
        segment_sample(subgoals, states, seg_actions, seg_len, next_states),
        (lo, hi),
        10,
        "log_prob",
    )
    assert res.best_index.tolist() == ref_best.tolist()


def test_crossq_and_tqc_levels_with_subgoals_in_the_achieved_goal():
    """The high level (TQC) reads ``[observation, achieved_goal, desired_goal]``, the low level (CrossQ) ``[observation,
    subgoal]``; both train, with the correction, and ``predict`` carries a subgoal taken from the achieved goal."""
    from stable_baselines3.common.vec_env import DummyVecEnv
    from test_goal_envs import ACHIEVED, HiddenXYEnv

    model = HierarchicalSAC(
        "GoalMlp",
        DummyVecEnv([lambda: HiddenXYEnv(max_steps=12)]),
        high_learner="tqc",
        low_learner="crossq",
        learning_starts=40,
        batch_size=8,
        buffer_size=500,
        subgoal_freq=3,
        kl_interval=2,
        kl_probe_size=8,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
        **ACHIEVED,
    )
    high, low = model.policy.high, model.policy.low
    assert (high.obs_dim, low.obs_dim) == (2 + 2 + 2, 2 + 2)
    model.learn(160)
    assert low.n_updates == 120 and high.n_updates == 120 // 3
    assert model._correction_fitness == "log_prob" and math.isfinite(model.last_low_kl)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())
    obs = model.env.reset()
    action, (subgoal, *_) = model.predict(obs, deterministic=True)
    assert action.shape == (1, 2) and subgoal.shape == (1, 2) and np.all(np.abs(subgoal) <= 5.0)
    moved = {**obs, "achieved_goal": obs["achieved_goal"] + 3.0}  # the high level reads the achieved goal
    assert not np.allclose(model.predict(moved, deterministic=True)[1][0], subgoal)


def _widths(module) -> list[int]:
    return [m.out_features for m in module.modules() if isinstance(m, th.nn.Linear)]


def test_net_arch_dict_sizes_crossq_and_tqc_actors_and_critics(tmp_path):
    toy = OpenPlaneGoalEnv(max_steps=20)
    kw = {**TOY_KW, "policy_kwargs": dict(net_arch=dict(pi=[8], qf=[12, 6]))}
    model = HierarchicalSAC("GoalMlp", toy, high_learner="tqc", low_learner="crossq", **kw)
    high, low = model.policy.high, model.policy.low
    assert _widths(high.actor)[:-1] == [8] and _widths(low.actor)[:-1] == [8]  # trunk, then the mean/log-std head
    assert [layer.weight.shape[-1] for layer in high.critic.layers] == [12, 6, 25]  # 25 quantiles
    assert all(_widths(q) == [12, 6, 1] for q in low.critic.q_networks)
    model.save(tmp_path / "model.zip")
    loaded = HierarchicalSAC.load(tmp_path / "model.zip", env=toy)
    assert all(_widths(q) == [12, 6, 1] for q in loaded.policy.low.critic.q_networks)
    assert _widths(loaded.policy.low.actor)[:-1] == [8]
    # a list: actor and critics alike, unless CrossQ's critic_net_arch sizes its critics
    model = HierarchicalSAC("GoalMlp", toy, low_learner="crossq", low_learner_kwargs=dict(critic_net_arch=[20]), **TOY_KW)
    assert _widths(model.policy.low.actor)[:-1] == [8] and _widths(model.policy.low.critic.q_networks[0]) == [20, 1]
    with pytest.raises(
        ValueError, match=r"low level's critics are sized twice: by net_arch\['qf'\] and by low_learner_kwargs"
    ):
        HierarchicalSAC("GoalMlp", toy, low_learner="crossq", low_learner_kwargs=dict(critic_net_arch=[20]), **kw)
    with pytest.raises(ValueError, match=r"sized twice: by low_net_arch\['qf'\]"):
        HierarchicalSAC(
            "GoalMlp",
            toy,
            low_learner="crossq",
            low_learner_kwargs=dict(critic_net_arch=[20]),
            **{**TOY_KW, "policy_kwargs": dict(net_arch=[8], low_net_arch=dict(pi=[8], qf=[8]))},
        )
    with pytest.raises(ValueError, match="sets 'actor_net_arch', which HierarchicalSAC sets"):
        HierarchicalSAC("GoalMlp", toy, low_learner="tqc", low_learner_kwargs=dict(actor_net_arch=[4]), **TOY_KW)


def _constrained_kl(learner, batch: LevelBatch) -> float:
    """The constraint's KL of one update: between the acting policy just before the actor step and just after."""
    th.manual_seed(1)
    return float(learner.update(batch)["kl"])


@pytest.mark.parametrize("make", [lambda **kw: _crossq(policy_delay=1, **kw), _tqc], ids=["crossq", "tqc"])
def test_kl_constraint_shortens_crossq_and_tqc_actor_steps(make):
    """The low level's KL constraint acts on CrossQ's and TQC's actor steps as on SAC's: a larger soft
    coefficient gives a smaller KL per actor step, and a hard target's first step lands on the target. (For
    CrossQ this is the KL of the weights' step: the BatchRenorm running statistics that the update's forward
    pass moves change the acting policy too, and no step length controls them.)"""
    batch = _batch(seed=4)
    kls = []
    for coef in (1e-9, 10.0, 1e6):  # the gain per KL of these actors' steps is ~1e3-1e4: coefficients to match
        th.manual_seed(0)
        kls.append(_constrained_kl(make(kl_coef=coef), batch))
    assert kls[0] > kls[1] > kls[2] and kls[2] < 1e-2 * kls[0], kls
    th.manual_seed(0)
    assert _constrained_kl(make(kl_target=kls[0] / 4), batch) == pytest.approx(kls[0] / 4, rel=0.05)


def test_crossq_kl_constraint_is_taken_on_the_delayed_actor_updates():
    learner = _crossq(kl_coef=1.0)  # policy_delay 3: the actor moves on every third update
    outs = []
    for i in range(6):
        th.manual_seed(i)
        outs.append(learner.update(_batch(seed=i)))
    assert [("kl" in o) for o in outs] == [False, False, True, False, False, True]
