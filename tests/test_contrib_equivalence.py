"""CrossQ and TQC level learners against sb3-contrib's own ``CrossQ`` / ``TQC``: the same initial weights
(copied into sb3-contrib's policy), the same transitions in its replay buffer, the same torch random state;
after 1 and several ``train()`` steps the losses, the temperature and every parameter and running
statistic agree to float32 tolerance (relative 1e-5, absolute 1e-6)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC, CrossQ
from stable_baselines3.common.logger import configure

from sb3_shiro.common.contrib_learners import CrossQLearner, TQCLearner
from sb3_shiro.common.learners import LevelBatch

th.set_num_threads(1)

OBS, ACT, B, N_TRANSITIONS, LR, GAMMA = 6, 3, 32, 200, 1e-3, 0.99
TOL = dict(rtol=1e-5, atol=1e-6)


class BoxEnv(gym.Env):
    """Spaces only: sb3-contrib builds its policy from them; the transitions are written to its buffer."""

    observation_space = spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (ACT,), np.float32)

    def reset(self, *, seed=None, options=None):
        return np.zeros(OBS, np.float32), {}

    def step(self, action):
        return np.zeros(OBS, np.float32), 0.0, False, False, {}


def fill_buffer(model) -> None:
    """The same random transitions (a tenth terminal) for every test."""
    rng = np.random.default_rng(0)
    for _ in range(N_TRANSITIONS):
        obs = rng.normal(size=(1, OBS)).astype(np.float32)
        next_obs = (obs + 0.3 * rng.normal(size=(1, OBS))).astype(np.float32)
        action = rng.uniform(-1, 1, size=(1, ACT)).astype(np.float32)
        done = rng.random(1) < 0.1
        model.replay_buffer.add(obs, next_obs, action, rng.normal(size=1).astype(np.float32), done, [{}])


def sample_batch(model, seed: int) -> LevelBatch:
    """The batch ``model.train()`` will draw after ``np.random.seed(seed)``."""
    np.random.seed(seed)
    data = model.replay_buffer.sample(B)
    return LevelBatch(data.observations, data.actions, data.rewards.squeeze(-1), data.next_observations,
                      data.dones.squeeze(-1))


def contrib_model(cls, **kwargs):
    model = cls("MlpPolicy", BoxEnv(), learning_rate=LR, batch_size=B, gamma=GAMMA, seed=0, device="cpu", **kwargs)
    model.set_logger(configure(None, []))
    # the tanh correction of the log-density: sb3 computes log(1 - tanh(u)^2 + 1e-6), our (SAC's) actor the exact
    # log(1 - tanh(u)^2) in a stable form; the 1e-6 shifts log-probabilities by up to ~1e-4 where |u| ~ 3, so
    # sb3's is set to 0 here, which leaves the same quantity computed two ways
    model.actor.action_dist.epsilon = 0.0
    fill_buffer(model)
    return model


def copy_actor(ours, theirs) -> None:
    """sb3-contrib's actor (trunk ``latent_pi``, heads ``mu`` and ``log_std``) into ours (one fused head)."""
    ours.trunk.load_state_dict(theirs.latent_pi.state_dict())
    with th.no_grad():
        ours.head.weight.copy_(th.cat([theirs.mu.weight, theirs.log_std.weight]))
        ours.head.bias.copy_(th.cat([theirs.mu.bias, theirs.log_std.bias]))


def stacked_to_plain(ens, plain_nets) -> None:
    """Our stacked critic's weights into separate ``nn.Sequential`` critics (EnsembleLinear computes x W + b)."""
    with th.no_grad():
        for i, net in enumerate(plain_nets):
            linears = [m for m in net if isinstance(m, th.nn.Linear)]
            for layer, lin in zip(ens.layers, linears):
                lin.weight.copy_(layer.weight[i].T)
                lin.bias.copy_(layer.bias[i, 0])


def assert_actor_matches(ours, theirs) -> None:
    for (name, a), (_, b) in zip(ours.trunk.state_dict().items(), theirs.latent_pi.state_dict().items()):
        assert th.allclose(a.float(), b.float(), **TOL), f"actor trunk {name}"
    assert th.allclose(ours.head.weight, th.cat([theirs.mu.weight, theirs.log_std.weight]), **TOL)
    assert th.allclose(ours.head.bias, th.cat([theirs.mu.bias, theirs.log_std.bias]), **TOL)


def assert_stacked_matches(ens, plain_nets) -> None:
    for i, net in enumerate(plain_nets):
        linears = [m for m in net if isinstance(m, th.nn.Linear)]
        for j, (layer, lin) in enumerate(zip(ens.layers, linears)):
            assert th.allclose(layer.weight[i].T, lin.weight, **TOL), f"critic {i} layer {j} weight"
            assert th.allclose(layer.bias[i, 0], lin.bias, **TOL), f"critic {i} layer {j} bias"


def step_both(ours, theirs, step: int) -> dict[str, th.Tensor]:
    """One update of each from the same batch and the same torch random state."""
    batch = sample_batch(theirs, seed=100 + step)
    th.manual_seed(step)
    out = ours.update(batch)
    np.random.seed(100 + step)
    th.manual_seed(step)
    theirs.train(gradient_steps=1, batch_size=B)
    return out


def assert_logged(out, theirs, keys) -> None:
    logged = theirs.logger.name_to_value
    for ours_key, their_key in keys:
        assert ours_key in out, ours_key
        assert float(out[ours_key]) == pytest.approx(logged[their_key], rel=1e-5, abs=1e-6), ours_key


@pytest.mark.parametrize("learned", [True, False])
@pytest.mark.parametrize("steps", [1, 7])
def test_crossq_matches_sb3_contrib(learned, steps):
    """Critic arch, renorm warm-up (2 steps: the renormalised branch runs), policy delay 3, learned or constant
    temperature: sb3-contrib's CrossQ defaults otherwise."""
    ent_coef = "auto_0.5" if learned else 0.3
    theirs = contrib_model(CrossQ, ent_coef=ent_coef, policy_kwargs=dict(
        net_arch=dict(pi=[32, 32], qf=[48, 48]), renorm_warmup_steps=2))
    ours = CrossQLearner(OBS, ACT, [32, 32], GAMMA, LR, LR, ent_coef=ent_coef, ent_coef_lr=LR, critic_net_arch=[48, 48],
                         renorm_warmup_steps=2)
    copy_actor(ours.actor, theirs.actor)
    for i, net in enumerate(ours.critic.q_networks):
        net.load_state_dict(getattr(theirs.critic, f"qf{i}").state_dict())
    if learned:
        with th.no_grad():
            ours.log_ent_coef.copy_(theirs.log_ent_coef[0])

    for step in range(1, steps + 1):
        out = step_both(ours, theirs, step)
        keys = [("critic_loss", "train/critic_loss"), ("ent_coef", "train/ent_coef")]
        if step % 3 == 0:
            keys.append(("actor_loss", "train/actor_loss"))
            if learned:
                keys.append(("ent_coef_loss", "train/ent_coef_loss"))
        else:
            assert "actor_loss" not in out, "the actor waits policy_delay (3) critic updates"
        assert_logged(out, theirs, keys)

    assert_actor_matches(ours.actor, theirs.actor)
    for i, net in enumerate(ours.critic.q_networks):
        for (name, a), (_, b) in zip(net.state_dict().items(), getattr(theirs.critic, f"qf{i}").state_dict().items()):
            assert th.allclose(a.float(), b.float(), **TOL), f"critic {i} {name}"
    steps_seen = [int(m.steps) for m in ours.critic.modules() if hasattr(m, "ra_mean")]
    assert steps_seen and all(s == steps for s in steps_seen), "one running-statistics update per critic update"
    assert ours.temperature == pytest.approx(float(theirs.log_ent_coef.detach().exp()) if learned else 0.3, rel=1e-5)
    assert ours.n_updates == theirs._n_updates == steps


@pytest.mark.parametrize("learned", [True, False])
@pytest.mark.parametrize("steps", [1, 5])
def test_tqc_matches_sb3_contrib(learned, steps):
    """sb3-contrib's TQC with 3 critics of 7 quantiles, 2 dropped per net, tau 0.05 (the target moves)."""
    ent_coef = "auto_0.5" if learned else 0.3
    theirs = contrib_model(TQC, ent_coef=ent_coef, tau=0.05, top_quantiles_to_drop_per_net=2, policy_kwargs=dict(
        net_arch=[32, 32], n_critics=3, n_quantiles=7))
    ours = TQCLearner(OBS, ACT, [32, 32], GAMMA, 0.05, LR, LR, ent_coef=ent_coef, ent_coef_lr=LR, n_critics=3,
                      n_quantiles=7, top_quantiles_to_drop_per_net=2)
    copy_actor(ours.actor, theirs.actor)
    critics = [getattr(theirs.critic, f"qf{i}") for i in range(3)]
    targets = [getattr(theirs.critic_target, f"qf{i}") for i in range(3)]
    # their weights into our stacked layout: copy ours into theirs, then compare after training
    stacked_to_plain(ours.critic, critics)
    stacked_to_plain(ours.critic_target, targets)
    if learned:
        with th.no_grad():
            ours.log_ent_coef.copy_(theirs.log_ent_coef[0])

    for step in range(1, steps + 1):
        out = step_both(ours, theirs, step)
        keys = [("critic_loss", "train/critic_loss"), ("ent_coef", "train/ent_coef"), ("actor_loss", "train/actor_loss")]
        if learned:
            keys.append(("ent_coef_loss", "train/ent_coef_loss"))
        assert_logged(out, theirs, keys)

    assert_actor_matches(ours.actor, theirs.actor)
    assert_stacked_matches(ours.critic, critics)
    assert_stacked_matches(ours.critic_target, targets)
    assert ours.temperature == pytest.approx(float(theirs.log_ent_coef.detach().exp()) if learned else 0.3, rel=1e-5)
