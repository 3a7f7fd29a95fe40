"""One update rule per learner kind, applied to either level of a hierarchy: SB3's SAC (``sac``) and TD3 (``td3``),
sb3-contrib's CrossQ (``crossq``) and TQC (``tqc``). Each learner is built from one ``LevelSpec``, which holds and
checks every setting it reads; ``make_learner`` builds the one a spec names."""

from __future__ import annotations

from sb3_shiro.learners.base import LevelBatch, LevelLearner
from sb3_shiro.learners.crossq import CrossQLearner
from sb3_shiro.learners.sac import SACLearner
from sb3_shiro.learners.spec import LevelSpec
from sb3_shiro.learners.td3 import TD3Learner
from sb3_shiro.learners.tqc import TQCLearner

#: The learner class of each kind.
LEARNERS: dict[str, type[LevelLearner]] = {cls.kind: cls for cls in (SACLearner, TD3Learner, CrossQLearner, TQCLearner)}
LEARNER_KINDS = tuple(LEARNERS)
#: The kinds of the SAC family (a squashed Gaussian actor and a temperature), and of the TD3 family (exploration noise).
SAC_FAMILY = tuple(kind for kind, cls in LEARNERS.items() if cls.family == "sac")
TD3_FAMILY = tuple(kind for kind, cls in LEARNERS.items() if cls.family == "td3")


def make_learner(spec: LevelSpec) -> LevelLearner:
    """The learner that ``spec`` describes (its kind's class, built from it)."""
    if spec.kind not in LEARNERS:
        raise ValueError(f"learner kind {spec.kind!r} unknown; choose one of {LEARNER_KINDS}")
    return LEARNERS[spec.kind](spec)


__all__ = [
    "LEARNERS",
    "LEARNER_KINDS",
    "SAC_FAMILY",
    "TD3_FAMILY",
    "CrossQLearner",
    "LevelBatch",
    "LevelLearner",
    "LevelSpec",
    "SACLearner",
    "TD3Learner",
    "TQCLearner",
    "make_learner",
]
