"""Helpers of the tests that run one of our level learners beside SB3's or sb3-contrib's own algorithm, or beside
a rule written in the test: a spaces-only env, fixed transitions in their replay buffer, random batches, weight
copies between their plain ``nn.Linear`` networks and ours, one update of each from the same batch and random
state, and the comparisons."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from torch import nn

from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.spec import LevelSpec

OBS, ACT, B, N_TRANSITIONS, LR, GAMMA = 6, 3, 32, 200, 1e-3, 0.99
TOL = dict(rtol=1e-5, atol=1e-6)


def spec(kind: str, net_arch, **kw) -> LevelSpec:
    """Our learner's spec on the BoxEnv's spaces, with the one learning rate and discount of SB3's model."""
    return LevelSpec(kind, OBS, ACT, net_arch, GAMMA, actor_lr=LR, critic_lr=LR, **kw)


class BoxEnv(gym.Env):
    """Spaces only (actions in [-1, 1], so SB3's scaled action box is the env's): SB3 builds its policy from
    them; the transitions are written to its buffer."""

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
    return LevelBatch(
        data.observations, data.actions, data.rewards.squeeze(-1), data.next_observations, data.dones.squeeze(-1)
    )


def sb3_model(cls, **kwargs):
    """An SB3 or sb3-contrib algorithm on ``BoxEnv`` with a silent logger and ``fill_buffer``'s transitions."""
    model = cls("MlpPolicy", BoxEnv(), learning_rate=LR, batch_size=B, gamma=GAMMA, seed=0, device="cpu", **kwargs)
    model.set_logger(configure(None, []))
    dist = getattr(model.actor, "action_dist", None)  # SAC-family actors; TD3's is deterministic
    if dist is not None:
        # the tanh correction of the log-density: sb3 computes log(1 - tanh(u)^2 + 1e-6), our (SAC's) actor the
        # exact log(1 - tanh(u)^2) in a stable form; the 1e-6 shifts log-probabilities by up to ~1e-4 where
        # |u| ~ 3, so sb3's is set to 0 here, which leaves the same quantity computed two ways
        dist.epsilon = 0.0
    fill_buffer(model)
    return model


def copy_actor(ours, theirs) -> None:
    """An SB3 squashed Gaussian actor (trunk ``latent_pi``, heads ``mu`` and ``log_std``) into ours (one fused head)."""
    ours.trunk.load_state_dict(theirs.latent_pi.state_dict())
    with th.no_grad():
        ours.head.weight.copy_(th.cat([theirs.mu.weight, theirs.log_std.weight]))
        ours.head.bias.copy_(th.cat([theirs.mu.bias, theirs.log_std.bias]))


def random_batch(seed: int, n: int, obs_dim: int, act_dim: int, done_fraction: float = 0.1) -> LevelBatch:
    """A fixed random batch of ``n`` transitions (actions in [-1, 1], about ``done_fraction`` terminal)."""
    g = th.Generator().manual_seed(seed)
    return LevelBatch(
        th.randn(n, obs_dim, generator=g),
        th.rand(n, act_dim, generator=g) * 2 - 1,
        th.randn(n, generator=g),
        th.randn(n, obs_dim, generator=g),
        (th.rand(n, generator=g) < done_fraction).float(),
    )


def plain_critics(ens) -> list[nn.Sequential]:
    """Separate Linear-ReLU critics carrying the ensemble's weights (EnsembleLinear computes x W + b)."""
    nets = []
    for i in range(ens.n_critics):
        layers: list[nn.Module] = []
        for j, layer in enumerate(ens.layers):
            lin = nn.Linear(layer.in_features, layer.out_features)
            with th.no_grad():
                lin.weight.copy_(layer.weight[i].T)
                lin.bias.copy_(layer.bias[i, 0])
            layers.append(lin)
            if j < len(ens.layers) - 1:
                layers.append(nn.ReLU())
        nets.append(nn.Sequential(*layers))
    return nets


def stacked_to_plain(ens, plain_nets) -> None:
    """Our stacked critic's weights into separate ``nn.Sequential`` critics (EnsembleLinear computes x W + b)."""
    with th.no_grad():
        for i, net in enumerate(plain_nets):
            linears = [m for m in net if isinstance(m, th.nn.Linear)]
            for layer, lin in zip(ens.layers, linears):
                lin.weight.copy_(layer.weight[i].T)
                lin.bias.copy_(layer.bias[i, 0])


def assert_modules_match(ours, theirs, what: str) -> None:
    """Every entry of two state dicts laid out alike (parameters and running statistics)."""
    for (name, a), (_, b) in zip(ours.state_dict().items(), theirs.state_dict().items(), strict=True):
        assert th.allclose(a.float(), b.float(), **TOL), f"{what} {name}"


def assert_actor_matches(ours, theirs) -> None:
    assert_modules_match(ours.trunk, theirs.latent_pi, "actor trunk")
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
        ours_value, their_value = float(out[ours_key]), logged[their_key]
        assert ours_value == pytest.approx(their_value, rel=1e-5, abs=1e-6), (
            f"{ours_key}: ours {ours_value}, SB3 {their_value}"
        )
