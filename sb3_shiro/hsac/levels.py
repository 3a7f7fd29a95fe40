"""The presets' catalogue: the paper's variants (a learner kind per level and the temperatures of its SAC levels),
the flat baselines a run may train instead, and SHIRO's code's choices where its paper text and its code differ.

How a variant's name, a model's keywords and these presets become a hierarchy's settings is ``config``'s.
"""

from __future__ import annotations

from typing import Any

#: The paper's variants: learner kind per level and the temperatures of the SAC levels.
VARIANTS: dict[str, dict[str, Any]] = {
    "hiro": dict(high_learner="td3", low_learner="td3"),
    "shiro-hl": dict(high_learner="sac", high_ent_coef=1.0, low_learner="td3"),
    "shiro-hl-learned": dict(high_learner="sac", high_ent_coef="auto_1.0", low_learner="td3"),
    "shiro-ll": dict(high_learner="td3", low_learner="sac", low_ent_coef=0.1),
    "shiro-ll-learned": dict(high_learner="td3", low_learner="sac", low_ent_coef="auto_0.1"),
    "shiro-bl": dict(high_learner="sac", high_ent_coef=1.0, low_learner="sac", low_ent_coef=0.1),
    "shiro-bl-learned": dict(high_learner="sac", high_ent_coef="auto_1.0", low_learner="sac", low_ent_coef="auto_0.1"),
}
DEFAULT_VARIANT = "shiro-hl-learned"
#: Flat (non-hierarchical) baselines that a run trains under a variant's name: SB3's SAC, sb3-contrib's TQC
#: and CrossQ (the zoo bridge ships a config for each).
FLAT_BASELINES = ("sac", "tqc", "crossq")
#: Hidden layers of every actor and critic unless ``policy_kwargs`` say otherwise (the paper's).
DEFAULT_NET_ARCH = (300, 300)

#: What ``reference`` takes: whose choices the SAC levels follow where SHIRO's paper text and code differ.
REFERENCES = ("paper", "shiro-code")
#: The variant-name modifier of ``reference="shiro-code"`` (``shiro-hl-learned+code``).
CODE_MODIFIER = "code"
#: SHIRO's code's SAC levels (the HIRO group's pfrl fork: ``hrl_controllers.py`` builds them, the TD3 scaffolding of
#: ``goal_conditioned_td3.py`` updates them): LevelSpec fields it fixes. Their policy delay is the hierarchy's
#: ``policy_delay`` (its ``policy_freq``, shared with TD3 levels).
SHIRO_CODE_SAC = dict(actor_q="first", ent_coef_loss="alpha", actor_init="xavier")
#: Its SAC actors' hidden layers, which replace the paper's (300, 300) (``DEFAULT_NET_ARCH``) in that mode where
#: a list sizes actor and critics (the default's); an explicit ``dict(pi=..., qf=...)`` actor size is kept.
SHIRO_CODE_ACTOR = (256, 256)


def all_variants() -> list[str]:
    """The presets and the flat baselines (a preset also takes ``+high=KIND`` / ``+low=KIND`` / ``+code``)."""
    return [*sorted(VARIANTS), *FLAT_BASELINES]
