"""CrossQ and TQC level learners against sb3-contrib's own ``CrossQ`` / ``TQC``: the same initial weights
(copied into sb3-contrib's policy), the same transitions in its replay buffer, the same torch random state;
after 1 and several ``train()`` steps the losses, the temperature and every parameter and running
statistic agree to float32 tolerance (relative 1e-5, absolute 1e-6)."""

from __future__ import annotations

import pytest
import torch as th
from sb3_contrib import TQC, CrossQ
from sb3_match import (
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

from sb3_shiro.learners.crossq import CrossQLearner
from sb3_shiro.learners.tqc import TQCLearner

th.set_num_threads(1)


@pytest.mark.parametrize("learned", [True, False])
@pytest.mark.parametrize("steps", [1, 7])
def test_crossq_matches_sb3_contrib(learned, steps):
    """Critic arch, renorm warm-up (2 steps: the renormalised branch runs), policy delay 3, learned or constant
    temperature: sb3-contrib's CrossQ defaults otherwise."""
    ent_coef = "auto_0.5" if learned else 0.3
    theirs = sb3_model(
        CrossQ, ent_coef=ent_coef, policy_kwargs=dict(net_arch=dict(pi=[32, 32], qf=[48, 48]), renorm_warmup_steps=2)
    )
    ours = CrossQLearner(
        spec(
            "crossq",
            [32, 32],
            ent_coef=ent_coef,
            ent_coef_learning_rate=LR,
            critic_net_arch=[48, 48],
            renorm_warmup_steps=2,
        )
    )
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
        assert_modules_match(net, getattr(theirs.critic, f"qf{i}"), f"critic {i}")
    steps_seen = [int(m.steps) for m in ours.critic.modules() if hasattr(m, "ra_mean")]
    assert steps_seen and all(s == steps for s in steps_seen), "one running-statistics update per critic update"
    assert ours.temperature == pytest.approx(float(theirs.log_ent_coef.detach().exp()) if learned else 0.3, rel=1e-5)
    assert ours.n_updates == theirs._n_updates == steps


@pytest.mark.parametrize("learned", [True, False])
@pytest.mark.parametrize("steps", [1, 5])
def test_tqc_matches_sb3_contrib(learned, steps):
    """sb3-contrib's TQC with 3 critics of 7 quantiles, 2 dropped per net, tau 0.05 (the target moves)."""
    ent_coef = "auto_0.5" if learned else 0.3
    theirs = sb3_model(
        TQC,
        ent_coef=ent_coef,
        tau=0.05,
        top_quantiles_to_drop_per_net=2,
        policy_kwargs=dict(net_arch=[32, 32], n_critics=3, n_quantiles=7),
    )
    ours = TQCLearner(
        spec(
            "tqc",
            [32, 32],
            tau=0.05,
            ent_coef=ent_coef,
            ent_coef_learning_rate=LR,
            n_critics=3,
            n_quantiles=7,
            top_quantiles_to_drop_per_net=2,
        )
    )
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
