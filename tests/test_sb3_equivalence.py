"""SAC and TD3 level learners against SB3's own ``SAC`` / ``TD3``: the same initial weights, the same
transitions in SB3's replay buffer, the same torch random state; after 1 and several ``train()`` steps the
losses, the temperature and every parameter (actor, critics, targets, log-temperature) agree to float32
tolerance (relative 1e-5, absolute 1e-6). ``test_update_equivalence`` compares the same learners with a
textbook update written in the test; this one compares them with SB3's code itself.

Random state: both sides seed torch identically right before each update and then draw in the same order,
so no draw needs patching. SAC: a reparameterised sample at the batch states (SB3's ``rsample``, ours
``randn_like``, both ``normal_`` on a ``(batch, action_dim)`` tensor), then one at the next states; the
temperature and critic steps draw nothing in between. TD3: the target smoothing noise, one ``(batch,
action_dim)`` draw (SB3's ``normal_(0, std)``, ours ``randn_like * std``: the same numbers on CPU). Batches
come from SB3's buffer under a fixed numpy seed (``sample_batch``), so both see the same batch every step.
"""

from __future__ import annotations

import pytest
import torch as th
from sb3_match import (
    ACT,
    LR,
    assert_actor_matches,
    assert_logged,
    assert_modules_match,
    assert_stacked_matches,
    copy_actor,
    sb3_model,
    spec,
    stacked_to_plain,
    step_both,
)
from stable_baselines3 import SAC, TD3

from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.td3 import TD3Learner

th.set_num_threads(1)

ARCH, TAU = [16, 16], 0.05  # tau large enough that the targets visibly move in a few steps


def copy_critics(ours, theirs) -> None:
    """Our stacked critic and its target into SB3's ``qf0`` / ``qf1`` and their targets: the direction does
    not matter (both start from PyTorch's default init and end up equal)."""
    stacked_to_plain(ours.critic, theirs.critic.q_networks)
    stacked_to_plain(ours.critic_target, theirs.critic_target.q_networks)


def assert_critics_match(ours, theirs) -> None:
    assert_stacked_matches(ours.critic, theirs.critic.q_networks)
    assert_stacked_matches(ours.critic_target, theirs.critic_target.q_networks)


@pytest.mark.parametrize("ent_coef", ["auto", 0.3])
@pytest.mark.parametrize("steps", [1, 5])
def test_sac_matches_sb3(ent_coef, steps):
    """SB3's SAC with its one learning rate for actor, critics and temperature, MSE critic loss (ours with
    ``critic_loss="mse"``: SB3's ``0.5 * sum`` of the critics' MSEs), a learned (from 1.0, target entropy
    -dim(action)) or constant temperature."""
    learned = ent_coef == "auto"
    theirs = sb3_model(SAC, ent_coef=ent_coef, tau=TAU, learning_starts=0, policy_kwargs=dict(net_arch=ARCH))
    ours = SACLearner(spec("sac", ARCH, tau=TAU, ent_coef=ent_coef, ent_coef_learning_rate=LR, critic_loss="mse"))
    assert ours.target_entropy == theirs.target_entropy == -ACT
    their_temperature = (lambda: float(theirs.log_ent_coef.detach().exp())) if learned else (lambda: 0.3)
    assert ours.temperature == pytest.approx(their_temperature(), rel=1e-6)
    copy_actor(ours.actor, theirs.actor)
    copy_critics(ours, theirs)

    for step in range(1, steps + 1):
        out = step_both(ours, theirs, step)
        keys = [("critic_loss", "train/critic_loss"), ("actor_loss", "train/actor_loss"), ("ent_coef", "train/ent_coef")]
        if learned:
            keys.append(("ent_coef_loss", "train/ent_coef_loss"))
        assert_logged(out, theirs, keys)

    assert_actor_matches(ours.actor, theirs.actor)
    assert_critics_match(ours, theirs)
    assert ours.temperature == pytest.approx(their_temperature(), rel=1e-5)
    if learned:
        assert ours.temperature != 1.0, "the temperature moved"
    assert ours.n_updates == theirs._n_updates == steps


def copy_td3_actor(ours, theirs) -> None:
    """SB3's TD3 actor (one ``mu`` Sequential: Linear-ReLU pairs, then Linear and Tanh) into ours (``trunk``, ``mu``)."""
    ours.trunk.load_state_dict(theirs.mu[:-2].state_dict())
    ours.mu.load_state_dict(theirs.mu[-2].state_dict())


def assert_td3_actor_matches(ours, theirs, what: str) -> None:
    assert_modules_match(ours.trunk, theirs.mu[:-2], f"{what} trunk")
    assert_modules_match(ours.mu, theirs.mu[-2], f"{what} output layer")


@pytest.mark.parametrize("steps", [1, 7])
def test_td3_matches_sb3(steps):
    """SB3's TD3 with policy delay 3 (7 steps: two delayed actor and target updates, and a critic-only step
    after the last), target noise 0.3 clipped at 0.4 (the clip binds on ~18% of draws), MSE critic loss (SB3's
    sum over critics of their MSEs). SB3 takes the target noise in the scaled action box, ours in the level's
    own units over ``half_range``: the env's box is [-1, 1], so ``half_range`` 1 makes them the same numbers."""
    theirs = sb3_model(
        TD3,
        tau=TAU,
        policy_delay=3,
        target_policy_noise=0.3,
        target_noise_clip=0.4,
        learning_starts=0,
        policy_kwargs=dict(net_arch=ARCH),
    )
    ours = TD3Learner(
        spec(
            "td3",
            ARCH,
            tau=TAU,
            half_range=th.ones(ACT),
            target_policy_noise=0.3,
            target_noise_clip=0.4,
            policy_delay=3,
            critic_loss="mse",
        )
    )
    copy_td3_actor(ours.actor, theirs.actor)
    copy_td3_actor(ours.actor_target, theirs.actor_target)
    copy_critics(ours, theirs)

    for step in range(1, steps + 1):
        out = step_both(ours, theirs, step)
        keys = [("critic_loss", "train/critic_loss")]
        if step % 3 == 0:
            keys.append(("actor_loss", "train/actor_loss"))  # SB3 logs it only where the actor moves
        else:
            assert "actor_loss" not in out, "the actor waits policy_delay (3) critic updates"
        assert_logged(out, theirs, keys)

    assert_td3_actor_matches(ours.actor, theirs.actor, "actor")
    assert_td3_actor_matches(ours.actor_target, theirs.actor_target, "actor target")
    assert_critics_match(ours, theirs)
    assert ours.n_updates == theirs._n_updates == steps
    assert ours.actor_updates == steps // 3
