"""SHIRO as its own code runs it: ``policy_delay`` for the SAC-family learners, the rest of that
code's SAC rule, and ``reference="shiro-code"`` (``+code``) in the hierarchy.

``ShiroSoftLevel`` below is SHIRO's update rule for a soft level, written from its code (the HIRO group's pfrl
fork): ``GoalConditionedTD3.update`` steps both critics (``update_q_func_with_goal``: the target takes the
next action from the current policy, ``min(Q1', Q2') - alpha * log pi``, one Huber loss and one Adam per critic)
and at every ``policy_update_delay``-th critic step the actor (``update_policy_with_goal``:
``mean(alpha * log pi - Q1)``), then the soft sync of the targets; the learned temperature steps after the
actor, as in pfrl's ``SoftActorCritic.update_temperature`` (``-mean(alpha * (log pi + target))`` on
``log alpha``), with the actor's log-probabilities. Its policy is pfrl's: a tanh-transformed diagonal Gaussian
from ``torch.distributions`` (log-std clamped to [-20, 2]), separate ``nn.Linear`` critics, ``torch.optim.Adam``.
"""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import torch as th
from sb3_match import plain_critics, random_batch
from stable_baselines3.common.env_util import make_vec_env
from torch import distributions, nn
from torch.nn import functional as F

import sb3_shiro  # noqa: F401  (registers the env ids)
from sb3_shiro.hsac import HierarchicalSAC
from sb3_shiro.hsac.config import parse_variant
from sb3_shiro.hsac.levels import SHIRO_CODE_ACTOR
from sb3_shiro.learners.base import LevelBatch
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec
from sb3_shiro.learners.tqc import TQCLearner

th.set_num_threads(1)

OBS, ACT, B, GAMMA, TAU, LR = 6, 3, 32, 0.99, 0.05, 1e-3
TOL = dict(rtol=1e-5, atol=1e-6)


def spec(kind: str = "sac", **kw) -> LevelSpec:
    return LevelSpec(kind, OBS, ACT, [16, 16], GAMMA, actor_lr=LR, critic_lr=LR, tau=TAU, ent_coef_learning_rate=LR, **kw)


def batch(seed: int) -> LevelBatch:
    return random_batch(seed, B, OBS, ACT)


def snapshot(module: nn.Module) -> list[th.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def changed(before: list[th.Tensor], module: nn.Module) -> bool:
    return any(not th.equal(a, b) for a, b in zip(before, module.parameters()))


# ------------------------------------------------------------------------------------------------
# policy_delay: what steps at which update
@pytest.mark.parametrize("kind", ["sac", "tqc"])
@pytest.mark.parametrize("delay", [1, 2, 3])
def test_sac_family_policy_delay_counts_each_part(kind, delay):
    """Critics at every update; actor, learned temperature and targets at every ``delay``-th, the same updates."""
    learner = SACLearner(spec(policy_delay=delay)) if kind == "sac" else TQCLearner(spec("tqc", policy_delay=delay))
    assert learner.policy_delay == delay
    counts = {"critic": 0, "actor": 0, "temperature": 0, "target": 0}
    moved_at: dict[str, list[int]] = {part: [] for part in counts}
    for step in range(1, 13):
        before = {
            "critic": snapshot(learner.critic),
            "actor": snapshot(learner.actor),
            "temperature": [learner.log_ent_coef.detach().clone()],
            "target": snapshot(learner.critic_target),
        }
        assert learner.updates_actor_next == (step % delay == 0)
        out = learner.update(batch(step))
        modules = {"critic": learner.critic, "actor": learner.actor, "target": learner.critic_target}
        for part in counts:
            moved = (
                not th.equal(before[part][0], learner.log_ent_coef.detach())
                if part == "temperature"
                else changed(before[part], modules[part])
            )
            if moved:
                counts[part] += 1
                moved_at[part].append(step)
        assert ("actor_loss" in out) == ("ent_coef_loss" in out) == (step % delay == 0)
        assert "ent_coef" in out and "critic_loss" in out
    assert counts["critic"] == 12
    for part in ("actor", "temperature", "target"):
        assert moved_at[part] == list(range(delay, 13, delay)), part
    assert learner.n_updates == 12 and learner.actor_updates == 12 // delay


def test_sac_policy_delay_and_rule_are_checked():
    for bad, name in [
        (dict(policy_delay=0), "policy_delay"),
        (dict(actor_q="mean"), "actor_q"),
        (dict(ent_coef_loss="log"), "ent_coef_loss"),
        (dict(actor_init="orthogonal"), "actor_init"),
    ]:
        with pytest.raises(ValueError, match=name):
            spec(**bad)


def test_xavier_actor_init():
    """Xavier-uniform weights (bound sqrt(6 / (fan_in + fan_out))), wider than PyTorch's default (1 / sqrt(fan_in))
    on a 256-wide layer; the biases keep PyTorch's."""
    th.manual_seed(0)
    learner = SACLearner(LevelSpec("sac", 20, 4, [256, 256], GAMMA, 1e-4, 1e-3, actor_init="xavier"))
    th.manual_seed(0)
    default = SACLearner(LevelSpec("sac", 20, 4, [256, 256], GAMMA, 1e-4, 1e-3))
    layers = [m for m in learner.actor.modules() if isinstance(m, nn.Linear)]
    plain = [m for m in default.actor.modules() if isinstance(m, nn.Linear)]
    assert len(layers) == 3
    for ours, theirs in zip(layers, plain):
        fan_out, fan_in = ours.weight.shape
        bound = math.sqrt(6.0 / (fan_in + fan_out))
        assert ours.weight.abs().max() <= bound
        assert float(ours.weight.detach().std()) == pytest.approx(bound / math.sqrt(3), rel=0.05)
        assert ours.bias.abs().max() <= 1 / math.sqrt(fan_in)
        assert float(theirs.weight.detach().abs().max()) <= 1 / math.sqrt(fan_in)
    assert layers[1].weight.abs().max() > 1 / math.sqrt(256), "xavier's 256x256 bound is above PyTorch's default"


# ------------------------------------------------------------------------------------------------
# policy_delay 2 with SHIRO's code's rule against that rule written from its code
class ShiroSoftLevel:
    """One soft level of SHIRO's code (see the module docstring), on our learner's initial weights."""

    def __init__(self, ours: SACLearner, delay: int) -> None:
        self.delay, self.n = delay, 0
        trunk = copy.deepcopy(ours.actor.trunk)
        head = copy.deepcopy(ours.actor.head)
        self.policy = nn.Sequential(*trunk, head)
        self.q, self.q_target = plain_critics(ours.critic), plain_critics(ours.critic_target)
        self.log_temperature = nn.Parameter(ours.log_ent_coef.detach().clone())
        self.target_entropy = -float(ACT)
        self.learned = ours.learn_ent_coef
        self.policy_optimizer = th.optim.Adam(self.policy.parameters(), lr=LR)
        self.q_optimizers = [th.optim.Adam(q.parameters(), lr=LR) for q in self.q]
        self.temperature_optimizer = th.optim.Adam([self.log_temperature], lr=LR)

    def distribution(self, obs: th.Tensor) -> distributions.TransformedDistribution:
        """pfrl's squashed diagonal Gaussian head, as SHIRO's ``hrl_controllers.py`` defines it."""
        mean, log_scale = th.chunk(self.policy(obs), 2, dim=1)
        base = distributions.Independent(distributions.Normal(mean, th.exp(log_scale.clamp(-20.0, 2.0))), 1)
        return distributions.TransformedDistribution(base, [distributions.transforms.TanhTransform(cache_size=1)])

    @staticmethod
    def sample(dist, noise: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``dist.rsample()`` with the given standard-normal draw (our learner's, so that both see the same
        numbers; the transform caches its input, so ``log_prob`` inverts nothing)."""
        base = dist.base_dist.base_dist
        action = dist.transforms[0](base.loc + base.scale * noise)
        return action, dist.log_prob(action)

    def q_value(self, nets, obs, action) -> list[th.Tensor]:
        return [th.flatten(q(th.cat([obs, action], -1))) for q in nets]

    def update(self, b: LevelBatch, noise_pi: th.Tensor | None, noise_next: th.Tensor) -> dict[str, float]:
        """One update; returns its losses (the actor's and the temperature's where they step)."""
        temperature = float(self.log_temperature.detach().exp())
        with th.no_grad():
            next_action, next_log_prob = self.sample(self.distribution(b.next_obs), noise_next)
            next_q = th.min(*self.q_value(self.q_target, b.next_obs, next_action))
            target = b.rewards + GAMMA * (1.0 - b.dones) * (next_q - temperature * next_log_prob)
        losses = {"critic_loss": 0.0}
        for q, opt in zip(self.q, self.q_optimizers):
            loss = F.smooth_l1_loss(target, th.flatten(q(th.cat([b.obs, b.actions], -1))))
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses["critic_loss"] += loss.item()
        self.n += 1
        if self.n % self.delay:
            return losses
        action, log_prob = self.sample(self.distribution(b.obs), noise_pi)
        q1 = self.q_value(self.q[:1], b.obs, action)[0]
        loss = -th.mean(-temperature * log_prob + q1)
        self.policy_optimizer.zero_grad()
        loss.backward()
        self.policy_optimizer.step()
        losses["actor_loss"] = loss.item()
        if self.learned:
            temperature_loss = -th.mean(self.log_temperature.exp() * (log_prob.detach() + self.target_entropy))
            self.temperature_optimizer.zero_grad()
            temperature_loss.backward()
            self.temperature_optimizer.step()
            losses["ent_coef_loss"] = temperature_loss.item()
        with th.no_grad():
            for q, q_target in zip(self.q, self.q_target):
                for p, tp in zip(q.parameters(), q_target.parameters()):
                    tp.mul_(1 - TAU).add_(TAU * p)
        return losses


def run_both(ours: SACLearner, ref: ShiroSoftLevel, steps: int) -> None:
    """``steps`` updates of each from the same batches and draws, their losses compared at every update.

    The draws: our learner takes the actor's noise (where the actor steps), then the next states' (SB3's order);
    SHIRO's rule draws the next states' first. Two independent draws in either order are the same rule: the
    test draws them once, in our order, and hands them to the reference."""
    for step in range(1, steps + 1):
        b = batch(step)
        th.manual_seed(step)
        noise_pi = th.randn(B, ACT) if ours.updates_actor_next else None
        noise_next = th.randn(B, ACT)
        th.manual_seed(step)
        out = ours.update(b)
        losses = ref.update(b, noise_pi, noise_next)
        assert set(losses) <= set(out)
        for key, value in losses.items():
            assert float(out[key]) == pytest.approx(value, rel=1e-5, abs=1e-6), (step, key)


@pytest.mark.parametrize("ent_coef", ["auto_0.5", 0.3])
@pytest.mark.parametrize("steps", [1, 2, 4])
def test_policy_delay_2_matches_shiros_rule(ent_coef, steps):
    """Our SAC learner with SHIRO's code's settings (policy delay 2, the first critic in the actor's loss, pfrl's
    temperature loss, Huber critics) against ``ShiroSoftLevel``: the same weights, batches and draws, a learned
    (from 0.5: at 1.0 both temperature losses have the same gradient) or a constant temperature; the losses at
    every update, and after 1 (critics only), 2 (critics, then actor, temperature and targets) and 4 updates
    every parameter, agree."""
    th.manual_seed(0)
    ours = SACLearner(spec(ent_coef=ent_coef, critic_loss="huber", policy_delay=2, actor_q="first", ent_coef_loss="alpha"))
    ref = ShiroSoftLevel(ours, delay=2)
    run_both(ours, ref, steps)

    for got, want in zip(ours.actor.trunk.parameters(), ref.policy[:-1].parameters(), strict=True):
        assert th.allclose(got, want, **TOL)
    assert th.allclose(ours.actor.head.weight, ref.policy[-1].weight, **TOL)
    assert th.allclose(ours.actor.head.bias, ref.policy[-1].bias, **TOL)
    for ens, nets in ((ours.critic, ref.q), (ours.critic_target, ref.q_target)):
        for i, net in enumerate(nets):
            linears = [m for m in net if isinstance(m, nn.Linear)]
            for layer, lin in zip(ens.layers, linears, strict=True):
                assert th.allclose(layer.weight[i].T, lin.weight, **TOL)
                assert th.allclose(layer.bias[i, 0], lin.bias, **TOL)
    assert ours.log_ent_coef.item() == pytest.approx(ref.log_temperature.item(), rel=1e-6)
    initial = 0.5 if ent_coef == "auto_0.5" else 0.3
    moved = ent_coef == "auto_0.5" and steps >= 2
    assert (ours.temperature != pytest.approx(initial, rel=1e-7)) == moved, "the temperature waits for the actor"
    assert ours.actor_updates == steps // 2


@pytest.mark.parametrize(
    "rule, differs",
    [
        (dict(actor_q="min"), "(2, 'actor_loss')"),  # the first actor update's loss
        (dict(ent_coef_loss="log_alpha"), "(2, 'ent_coef_loss')"),  # the first temperature update's loss
        # an actor step at update 1 (unchecked there: SHIRO's rule takes none) moves update 2's next actions
        (dict(policy_delay=1), "(2, 'critic_loss')"),
    ],
)
def test_each_part_of_shiros_rule_is_checked(rule, differs):
    """The reference check can fail: SB3's choice in place of each of SHIRO's code's gives other numbers, in the
    loss that choice feeds (``run_both``'s assertion names the update and the loss)."""
    settings = dict(ent_coef="auto_0.5", critic_loss="huber", policy_delay=2, actor_q="first", ent_coef_loss="alpha")
    th.manual_seed(3)  # initial critics of which neither is the smaller everywhere, so min(Q1, Q2) is not Q1
    ours = SACLearner(spec(**{**settings, **rule}))
    with th.no_grad():
        q = ours.critic(batch(2).obs, ours.actor(batch(2).obs))
    assert 0 < float((q[1] < q[0]).float().mean()) < 1
    ref = ShiroSoftLevel(ours, delay=2)
    with pytest.raises(AssertionError, match=f"^{re.escape(differs)}"):
        run_both(ours, ref, 2)


# ------------------------------------------------------------------------------------------------
# reference="shiro-code" (+code) in the hierarchy
def toy(variant: str = "shiro-bl-learned", env="ShiroPointMaze-v0", **kw) -> HierarchicalSAC:
    opts = dict(learning_starts=100, batch_size=32, buffer_size=2000, seed=0)
    return HierarchicalSAC("GoalMlp", env, variant=variant, **{**opts, **kw})


def test_code_mode_sets_shiros_sac_levels():
    model = toy(reference="shiro-code")
    assert model.reference == "shiro-code" and model._correction_fitness == "mean"
    for level in ("high", "low"):
        s = getattr(model.policy, level).spec
        assert (s.policy_delay, s.actor_q, s.ent_coef_loss, s.actor_init) == (2, "first", "alpha", "xavier")
        assert s.actor_layers == SHIRO_CODE_ACTOR and s.net_arch == (300, 300), "critics keep the paper's size"
    paper = toy()
    assert paper.reference == "paper" and paper._correction_fitness == "log_prob"
    for level in ("high", "low"):
        s = getattr(paper.policy, level).spec
        assert (s.policy_delay, s.actor_q, s.ent_coef_loss, s.actor_init) == (None, "min", "log_alpha", "default")
        assert getattr(paper.policy, level).policy_delay == 1 and s.actor_layers == (300, 300)
    # the hierarchy's policy_delay is the code mode's SAC delay too; sizes other than the paper's are kept;
    # a TD3 level is the same in both modes; an explicit fitness wins
    model = toy("shiro-hl", reference="shiro-code", policy_delay=3, policy_kwargs=dict(net_arch=[32, 32]))
    high, low = model.policy.high, model.policy.low
    assert high.policy_delay == low.policy_delay == 3 and high.spec.actor_layers == (32, 32)
    assert (
        low.kind == "td3"
        and low.spec == toy("shiro-hl", policy_delay=3, policy_kwargs=dict(net_arch=[32, 32])).policy.low.spec
    )
    assert toy(reference="shiro-code", correction_fitness="log_prob")._correction_fitness == "log_prob"
    # another kind beside a SAC level keeps its own rule
    model = toy("shiro-bl", reference="shiro-code", low_learner="tqc")
    assert model.policy.high.spec.actor_q == "first" and model.policy.low.policy_delay == 1
    assert model._correction_fitness == "log_prob"


def test_code_mode_refusals():
    with pytest.raises(ValueError, match="neither level is SAC"):
        toy("hiro", reference="shiro-code")
    with pytest.raises(ValueError, match="reference 'code' unknown"):
        toy(reference="code")
    with pytest.raises(ValueError, match="sets 'policy_delay', which reference='shiro-code' sets"):
        toy(reference="shiro-code", low_learner_kwargs=dict(policy_delay=1))
    with pytest.raises(ValueError, match="sets 'actor_q', which reference='shiro-code' sets"):
        toy(reference="shiro-code", high_learner_kwargs=dict(actor_q="min"))
    # the paper mode takes each part as a SAC option, and a TQC level its policy delay
    model = toy(
        high_learner_kwargs=dict(policy_delay=2, actor_q="first", ent_coef_loss="alpha", actor_init="xavier"),
        low_learner="tqc",
        low_learner_kwargs=dict(policy_delay=3),
    )
    assert model.policy.high.policy_delay == 2 and model.policy.high.spec.actor_init == "xavier"
    assert model.policy.low.policy_delay == 3
    with pytest.raises(ValueError, match="'actor_q' is not an option of the TD3 learner"):
        toy("shiro-hl", low_learner_kwargs=dict(actor_q="first"))


def test_parse_variant_code_modifier():
    assert parse_variant("shiro-hl-learned+code") == ("shiro-hl-learned", {"reference": "shiro-code"})
    assert parse_variant("shiro-bl+low=tqc+code") == ("shiro-bl", {"low_learner": "tqc", "reference": "shiro-code"})
    assert parse_variant("hiro+high=sac+code") == ("hiro", {"high_learner": "sac", "reference": "shiro-code"})
    for bad, match in [
        ("hiro+code", "neither level is SAC"),
        ("shiro-hl+code+code", r"gives \+code twice"),
        ("sac+code", "unknown variant"),
        ("shiro-hl+codes", r"nor \+code"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_variant(bad)


def test_code_mode_save_load_and_learn(tmp_path):
    """The mode and its learners' rule survive a save and load: the same parameters, counters and actions."""
    env = make_vec_env("ShiroPointMaze-v0", n_envs=1, seed=0)
    model = toy(env=env, reference="shiro-code", policy_kwargs=dict(net_arch=[16, 16]))
    model.learn(300)
    assert model.policy.high.actor_updates == model.policy.high.n_updates // 2 > 0
    model.save(tmp_path / "m")
    loaded = HierarchicalSAC.load(tmp_path / "m", env=env, device="cpu")
    assert loaded.reference == "shiro-code" and loaded._correction_fitness == "mean"
    for level in ("high", "low"):
        a, b = getattr(model.policy, level), getattr(loaded.policy, level)
        assert a.spec == b.spec and a.n_updates == b.n_updates
        for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            if isinstance(x, th.Tensor):
                assert th.equal(x, y), k
    obs = env.reset()
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)


def test_zoo_runs_are_labelled_in_the_command_lines_spelling():
    from sb3_shiro.plotting import zoo_variant_label

    assert zoo_variant_label({"variant": "shiro-hl-learned", "reference": "paper"}) == "shiro-hl-learned"
    assert zoo_variant_label({"variant": "shiro-hl-learned", "reference": "shiro-code"}) == "shiro-hl-learned+code"
    assert (
        zoo_variant_label({"variant": "shiro-bl", "low_learner": "tqc", "reference": "shiro-code"}) == "shiro-bl+low=tqc+code"
    )
    assert zoo_variant_label({}) == "shiro-hl-learned"
