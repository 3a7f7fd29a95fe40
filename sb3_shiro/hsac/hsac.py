"""HierarchicalSAC: HIRO (Nachum et al. 2018) and SHIRO (Watanabe et al. 2021) as one SB3 algorithm.

Every ``subgoal_freq`` env steps the high level reads (observation, desired_goal) and emits a subgoal
in the (relative) subgoal space; between decisions the subgoal follows h(s, g, s') = s + g - s' on the
subgoal dimensions. The low level reads (observation, subgoal), acts, and is rewarded
``-low_reward_scale * ||s + g - s'||``; the high level is rewarded with ``high_reward_scale`` times the
sum of the env rewards over its segment. Each level is a SAC, TD3, CrossQ or TQC learner (``variant`` presets
choose SAC and TD3; ``high_learner`` / ``low_learner`` any kind).

SB3's rollout loop is kept: ``_sample_action`` chooses subgoals and low-level actions with per-env
state, ``_store_transition`` writes low-level transitions and closes high-level segments, ``train``
updates the low level every call and the high level (with the off-policy correction) once per
``high_train_freq`` low-level updates.
"""

from __future__ import annotations

import functools
import inspect
import io
import math
import pathlib
import pickle
import time
import warnings
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from sb3_shiro.common.checks import check_bool, check_float, check_int
from sb3_shiro.common.denormals import flush_denormal_enabled
from sb3_shiro.common.env_checks import ObservationShapeCheck, check_vec_observation
from sb3_shiro.common.learners import CRITIC_LOSSES, LevelBatch
from sb3_shiro.common.level_spec import DEFAULT_KL_MULTIPLIER_LR, check_kl_options
from sb3_shiro.hsac.buffer_file import MAGIC as BUFFER_FILE_MAGIC
from sb3_shiro.hsac.buffer_file import BufferFileError, is_buffer_file, read_buffers, write_buffers
from sb3_shiro.hsac.buffers import HighLevelBuffer, LowLevelBuffer, check_env_step, check_intrinsic_reward
from sb3_shiro.hsac.correction import relabel_subgoals, resolve_fitness, resolve_precision
from sb3_shiro.hsac.env_subgoals import env_subgoal_declaration
from sb3_shiro.hsac.levels import DEFAULT_VARIANT, LEVEL_KEYWORDS, VARIANTS, changed_level_keywords, resolve_levels
from sb3_shiro.hsac.model_file import check_model_file
from sb3_shiro.hsac.policies import GoalMlpPolicy, HierarchyState, HighLevelPolicy, LowLevelPolicy
from sb3_shiro.hsac.segments import SegmentTracker, SubgoalStats
from sb3_shiro.hsac.subgoal_space import SubgoalDimensionWatch, check_subgoal_key, resolve_subgoal_space

SelfHierarchicalSAC = TypeVar("SelfHierarchicalSAC", bound="HierarchicalSAC")


#: What ``HierarchicalSAC.load`` keeps as saved: the subgoals' period, key, dims and limits shape the networks'
#: inputs and the segments the saved buffers hold.
FIXED_AT_LOAD = ("subgoal_freq", "subgoal_key", "subgoal_indices", "subgoal_limits")
#: ``low_next_subgoal``'s values: h(s, g, s') carried on, or the next segment's subgoal (see the class)
LOW_NEXT_SUBGOALS = ("transition", "new")


def _same_setting(given: Any, saved: Any) -> bool:
    """Whether a ``load`` keyword equals the saved value (numbers and sequences by value, e.g. a tuple and a list,
    and one number and a list of it: a single subgoal limit or index is saved as a list)."""
    if isinstance(given, str) or isinstance(saved, str) or saved is None:
        return given == saved
    try:
        flat = [np.asarray(v, dtype=np.float64).reshape(-1) for v in (given, saved)]
        return bool(np.array_equal(*flat))
    except (TypeError, ValueError):
        return False


def _check_verbose(verbose: Any) -> None:
    """SB3's ``verbose``: a non-negative int (a bool is taken, as SB3 takes it)."""
    check_int("verbose", int(verbose) if isinstance(verbose, (bool, np.bool_)) else verbose, 0)


class HierarchicalSAC(OffPolicyAlgorithm):
    """Goal-conditioned two-level off-policy RL (HIRO / SHIRO).

    :param policy: ``"GoalMlp"`` (or the policy class)
    :param env: a Gymnasium env (or id) with a Dict observation holding ``observation`` and ``desired_goal``
    :param variant: preset of learner kinds and temperatures, one of ``VARIANTS`` (explicit keywords override it)
    :param reference: where SHIRO's paper text and its code differ, whose choice the SAC levels take:
        ``"paper"`` (the text: SB3's SAC) or ``"shiro-code"`` (``+code`` on the command line; what SHIRO's code
        runs: actor, temperature and targets every ``policy_delay`` critic updates, the first critic in the
        actor's loss, pfrl's temperature loss, 256x256 xavier-initialised actors in place of the paper's
        300x300 (an explicit ``pi`` of a ``net_arch`` dict is kept), and ``correction_fitness="auto"`` scoring a
        SAC low level by its mode action's squared error)
    :param learning_rate: critic learning rate of both levels (float or schedule)
    :param actor_learning_rate: actor learning rate of both levels (float or schedule)
    :param ent_coef_learning_rate: learning rate of learned temperatures (on log alpha)
    :param buffer_size: capacity of the low-level buffer (transitions)
    :param high_buffer_size: capacity of the high-level buffer (segments); default ``buffer_size``
    :param learning_starts: warm-up steps with uniform random actions and subgoals (one per period)
    :param batch_size: low-level minibatch size
    :param high_batch_size: high-level minibatch size; default ``batch_size``
    :param tau: soft target update coefficient
    :param gamma: discount of both levels (the high level discounts once per decision)
    :param train_freq: low-level training frequency (SB3 semantics)
    :param gradient_steps: low-level gradient steps per training call
    :param subgoal_freq: the high level's decision period c
    :param high_train_freq: low-level updates per high-level update; default ``subgoal_freq``
    :param high_gradient_steps: gradient steps per high-level update
    :param high_learner: ``"sac"``, ``"td3"``, ``"crossq"`` or ``"tqc"`` for the high level (default from
        ``variant``); CrossQ and TQC are sb3-contrib's algorithms, with its defaults where the hierarchy's
        keywords do not set a value (see ``high_learner_kwargs``)
    :param low_learner: the same for the low level
    :param high_learner_kwargs: further options of the high level's learner, for the settings the hierarchy
        does not fix itself, e.g. CrossQ's ``critic_net_arch``, ``policy_delay``, ``critic_loss``,
        ``batch_norm_momentum``, ``renorm_warmup_steps``, ``adam_betas``; TQC's ``n_quantiles``,
        ``top_quantiles_to_drop_per_net``, ``policy_delay``; SAC's ``policy_delay``, ``actor_q``,
        ``ent_coef_loss``, ``actor_init`` (``LevelSpec``; ``reference="shiro-code"`` sets these four); any kind's
        ``n_critics`` (overrides ``policy_kwargs``' for this level)
    :param low_learner_kwargs: the same for the low level
    :param high_ent_coef: temperature of a SAC, CrossQ or TQC high level: a float (constant), ``"auto"`` or
        ``"auto_<init>"``
    :param low_ent_coef: the same for the low level
    :param high_target_entropy: SAC target entropy of the high level; ``"auto"`` = -dim(subgoal)
    :param low_target_entropy: the same for the low level; ``"auto"`` = -dim(action)
    :param high_noise_std: TD3 exploration std of the high level, in subgoal units
    :param low_noise_std: TD3 exploration std of the low level, in action units
    :param target_policy_noise: TD3 target smoothing std, in the level's own units
    :param target_noise_clip: TD3 target smoothing clip, in the level's own units
    :param policy_delay: TD3 critic updates per actor (and target) update, and with ``reference="shiro-code"``
        a SAC level's (with its temperature); other SAC-family levels take theirs from their learner kwargs
    :param critic_loss: ``"huber"`` (HIRO's and SHIRO's code) or ``"mse"`` (SB3's), for SAC and TD3 levels
        (CrossQ's is MSE and TQC's the quantile Huber loss, as in sb3-contrib)
    :param high_reward_scale: factor on the high level's summed env reward
    :param low_reward_scale: factor on the low level's intrinsic reward
    :param off_policy_correction: relabel sampled high-level subgoals (HIRO's correction)
    :param n_candidates: candidates per relabelling (stored, s_{t+c} - s_t, and random draws)
    :param correction_fitness: ``"auto"`` (log-likelihood for a SAC-family low level, mean-action error for TD3
        and, with ``reference="shiro-code"``, for SAC), ``"mean"`` or ``"log_prob"``
    :param correction_precision: ``"float32"`` scores every candidate exactly; ``"bfloat16"`` scores in bf16
        and re-checks near-ties in float32 (same winner in our measurements, about 3x faster where bf16
        units exist); ``"auto"`` picks bfloat16 on GPUs and bf16-capable CPUs
    :param subgoal_key: the observation key the subgoal dimensions index into: ``"observation"`` or
        ``"achieved_goal"`` (e.g. gymnasium-robotics' AntMaze, whose ``observation`` has no x, y); with
        ``"achieved_goal"`` the high level reads ``[observation, achieved_goal, desired_goal]``. None (default):
        the env's choice (``env_subgoals``: ``achieved_goal`` for AntMaze), else ``"observation"``
    :param subgoal_indices: dimensions of ``observation[subgoal_key]`` forming the subgoal space (integers;
        default: the env's ``subgoal_indices``, or those derived for gymnasium-robotics' mazes and Fetch envs,
        else all dims of the key)
    :param subgoal_limits: symmetric half-ranges of the subgoal box (default: the env's ``subgoal_space``
        entries of those dims, or the limits derived for gymnasium-robotics' mazes and Fetch envs)
    :param low_zero_xy: zero x, y (the first two subgoal dimensions) in the low level's observation input,
        as HIRO's official code does (``ZERO_OBS``); off by default, as in SHIRO's code. The subgoal input,
        the intrinsic reward and the correction's goal drift still use the real x, y. Refused with
        ``subgoal_key="achieved_goal"``: the subgoal dims are then not part of the low level's observation
    :param low_next_subgoal: the subgoal in the low level's stored next input where a segment ends (not at an
        episode's end): ``"transition"`` (default) h(s, g, s') = s + g - s', the subgoal being pursued carried
        on; ``"new"`` the next segment's subgoal, chosen then from s' (and used for it), as HIRO's TF code does
        (SHIRO's code stores the new subgoal too, chosen from s). The reward is -||s + g - s'|| either way; the
        subgoal is chosen before the step's updates rather than after them, so with the high level updated at
        segment ends (the paper's) it comes from the high policy one update older, as in both codes
    :param low_kl_coef: soft KL constraint on the low level: each actor step minimises its objective plus
        ``low_kl_coef * E_s[KL(pi_new || pi_old)]`` on the batch states (0: off; see ``KLConstraint``)
    :param low_kl_target: hard KL constraint on the low level: the mean KL per actor update is held at or below
        this epsilon by a learned Lagrange multiplier, and no single update exceeds 2 epsilon (None: off)
    :param low_kl_multiplier_lr: Adam learning rate of that multiplier's log (it starts where the first actor
        update's KL meets the target); another value than the default without ``low_kl_target`` is warned about
        (unused)
    :param kl_interval: measure the low-level KL across one actor update every this many actor updates (0: never);
        under a KL constraint it is logged as ``train/low_kl_probe``, and ``train/low_kl`` is the KL of every
        actor update on its batch
    :param kl_probe_size: size of the fixed probe batch for the KL
    :param flush_denormal: flush subnormal floats to zero while ``learn`` runs (restored afterwards), where
        the CPU supports it: Adam's running averages of dead ReLU units decay into the subnormal range,
        where x86 arithmetic is many times slower (a trained low level's update ~30% slower). It sets the
        thread that calls ``learn``, which runs every op with one torch thread
    :param policy_kwargs: ``net_arch``, ``high_net_arch``, ``low_net_arch`` (each a list, or SB3's
        ``dict(pi=[...], qf=[...])``), ``activation_fn``, ``n_critics``
    :param stats_window_size: SB3's: the number of episodes the rollout statistics (``rollout/ep_rew_mean``) average
    :param tensorboard_log: SB3's: folder for TensorBoard logs (None: none)
    :param verbose: SB3's: 0 silent, 1 info, 2 debug
    :param seed: SB3's: seed of the random generators (Python, numpy, torch, the env's action space)
    :param device: SB3's: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``
    :param _init_setup_model: SB3's: build the networks and buffers now (``load`` builds them itself)

    The constructor is long in its signature only (SB3's keywords and the hierarchy's, one a line); its body
    stores them and leaves checks and set-up to the methods below, as SB3's ``SAC`` does.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"GoalMlp": GoalMlpPolicy, "MultiInputPolicy": GoalMlpPolicy}
    policy: GoalMlpPolicy
    replay_buffer: LowLevelBuffer

    def __init__(
        self,
        policy: str | type[GoalMlpPolicy],
        env: GymEnv | str,
        variant: str = DEFAULT_VARIANT,
        reference: str = "paper",
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule = 1e-4,
        ent_coef_learning_rate: float = 3e-5,
        buffer_size: int = 200_000,
        high_buffer_size: int | None = None,
        learning_starts: int = 2500,
        batch_size: int = 100,
        high_batch_size: int | None = None,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        subgoal_freq: int = 10,
        high_train_freq: int | None = None,
        high_gradient_steps: int = 1,
        high_learner: str | None = None,
        low_learner: str | None = None,
        high_learner_kwargs: dict[str, Any] | None = None,
        low_learner_kwargs: dict[str, Any] | None = None,
        high_ent_coef: float | str | None = None,
        low_ent_coef: float | str | None = None,
        high_target_entropy: float | str | None = None,
        low_target_entropy: float | str | None = None,
        high_noise_std: float | None = None,
        low_noise_std: float | None = None,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_delay: int = 2,
        critic_loss: str = "huber",
        high_reward_scale: float = 0.1,
        low_reward_scale: float = 1.0,
        off_policy_correction: bool = True,
        n_candidates: int = 10,
        correction_fitness: str = "auto",
        correction_precision: str = "auto",
        subgoal_indices: list[int] | None = None,
        subgoal_limits: list[float] | None = None,
        subgoal_key: str | None = None,
        low_zero_xy: bool = False,
        low_next_subgoal: str = "transition",
        low_kl_coef: float = 0.0,
        low_kl_target: float | None = None,
        low_kl_multiplier_lr: float = DEFAULT_KL_MULTIPLIER_LR,
        kl_interval: int = 10,
        kl_probe_size: int = 256,
        flush_denormal: bool = True,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        _check_verbose(verbose)  # SB3 compares it with ints before any check of ours
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=None,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            support_multi_env=True,
            supported_action_spaces=(spaces.Box,),
        )
        self.variant, self.reference = variant, reference
        self.subgoal_key = subgoal_key
        self.actor_learning_rate = actor_learning_rate
        self.ent_coef_learning_rate = ent_coef_learning_rate
        # stored as given (None: the default named), then checked and converted by ``_check_options``
        self.high_buffer_size = buffer_size if high_buffer_size is None else high_buffer_size
        self.high_batch_size = batch_size if high_batch_size is None else high_batch_size
        self.subgoal_freq = subgoal_freq
        self.high_train_freq = subgoal_freq if high_train_freq is None else high_train_freq
        self.high_gradient_steps = high_gradient_steps
        self.target_policy_noise, self.target_noise_clip = target_policy_noise, target_noise_clip
        self.policy_delay, self.critic_loss = policy_delay, critic_loss
        self.high_reward_scale, self.low_reward_scale = high_reward_scale, low_reward_scale
        self.off_policy_correction, self.n_candidates = off_policy_correction, n_candidates
        self.correction_fitness = correction_fitness
        self.correction_precision = correction_precision
        self.low_zero_xy = low_zero_xy
        self.low_next_subgoal = low_next_subgoal
        self.low_kl_coef, self.low_kl_target, self.low_kl_multiplier_lr = low_kl_coef, low_kl_target, low_kl_multiplier_lr
        self.flush_denormal = flush_denormal
        self.kl_interval, self.kl_probe_size = kl_interval, kl_probe_size
        self._check_options()
        #: the fixed batch of low-level inputs the KL is measured on, drawn at the first measurement (a
        #: checkpoint keeps it, a model file does not)
        self.kl_probe: th.Tensor | None = None
        # the training's counters (``load`` restores the saved ones over these) and the high level's buffer
        self._low_updates_since_high = 0
        self.last_low_kl: float | None = None
        self.n_kl_measurements = 0
        #: the run-long summary of ``train/low_kl`` (its sum, the number of records, the largest), saved with the
        #: model so that a resumed run's ``kl/low_mean`` and ``kl/low_max`` go on from where it stood
        self.low_kl_sum, self.low_kl_records, self.low_kl_max = 0.0, 0, 0.0
        #: what a checkpoint's logger had gathered since its last dump (``log_state``), applied at the next ``learn``
        self._restored_log: dict[str, Any] | None = None
        #: wall seconds spent in ``learn`` since the run's start (``reset_num_timesteps``), over every process that
        #: continued it from a saved model or checkpoint: each adds its own; saved with the model
        self.training_seconds = 0.0
        self._learn_clock: tuple[float, float] | None = None  # inside ``learn``: (its start, training_seconds then)
        self.high_replay_buffer: HighLevelBuffer | None = None
        self.level_options = resolve_levels(
            variant,
            dict(
                high_learner=high_learner,
                low_learner=low_learner,
                high_learner_kwargs=high_learner_kwargs,
                low_learner_kwargs=low_learner_kwargs,
                high_ent_coef=high_ent_coef,
                low_ent_coef=low_ent_coef,
                high_target_entropy=high_target_entropy,
                low_target_entropy=low_target_entropy,
                high_noise_std=high_noise_std,
                low_noise_std=low_noise_std,
            ),
            reference,
        )
        self._refuse_vec_normalize()
        if _init_setup_model:  # ``load`` restores the subgoal space from the saved data instead
            self._check_observation_space(self.observation_space, subgoal_key or "observation")
            self._resolve_subgoal_space(subgoal_indices, subgoal_limits)
            self._setup_model()

    # ------------------------------------------------------------------------------------------
    # configuration
    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        """SB3's alias lookup; ``"MultiInputPolicy"`` (SB3's name for the Dict-observation policy of every
        algorithm, so an SB3 user's habit) is accepted as ``GoalMlpPolicy``, with a warning saying what differs."""
        if policy_name == "MultiInputPolicy":
            warnings.warn(
                "HierarchicalSAC has one policy, GoalMlp: 'MultiInputPolicy' is taken as GoalMlpPolicy, which reads "
                "the observation's 'observation' and 'desired_goal' entries (and 'achieved_goal' with "
                "subgoal_key='achieved_goal'), not every key through SB3's CombinedExtractor; pass 'GoalMlp' to "
                "silence this warning",
                UserWarning,
                stacklevel=3,
            )
        return super()._get_policy_from_name(policy_name)

    def _check_options(self) -> None:
        """Refuse option values that cannot work, naming the option, and store the checked ones as ints, floats
        and bools. The settings that only some learner kinds read (TD3's target smoothing and policy delay, the
        SAC family's temperature rate, SAC and TD3's critic loss) are checked whatever the levels' kinds, so that
        a bad value in a config shared across variants is refused, not dropped where no level reads it."""
        check_subgoal_key(self.subgoal_key)
        # the SB3 counts before the hierarchy's that default to them, so that an error names the one given
        minimums = dict(
            buffer_size=1,
            batch_size=1,
            learning_starts=0,
            subgoal_freq=1,
            high_buffer_size=1,
            high_batch_size=1,
            high_train_freq=1,
            high_gradient_steps=1,
            policy_delay=1,
            n_candidates=2,
            kl_interval=0,
            kl_probe_size=1,
        )
        why = {"n_candidates": " (the stored subgoal and s_(t+c) - s_t)"}
        for name, minimum in minimums.items():
            setattr(self, name, check_int(name, getattr(self, name), minimum, why.get(name, "")))
        numbers = dict(
            gamma=(0.0, 1.0, False),
            tau=(0.0, 1.0, True),
            ent_coef_learning_rate=(0.0, None, True),
            target_policy_noise=(0.0, None, False),
            target_noise_clip=(0.0, None, False),
            high_reward_scale=(None, None, False),
            low_reward_scale=(None, None, False),
        )
        for name, (low, high, low_open) in numbers.items():
            setattr(self, name, check_float(name, getattr(self, name), low, high, low_open=low_open))
        for name in ("off_policy_correction", "low_zero_xy", "flush_denormal"):
            setattr(self, name, check_bool(name, getattr(self, name)))
        if self.critic_loss not in CRITIC_LOSSES:
            raise ValueError(f"critic_loss {self.critic_loss!r} unknown; choose one of {CRITIC_LOSSES}")
        if self.low_next_subgoal not in LOW_NEXT_SUBGOALS:
            raise ValueError(f"low_next_subgoal {self.low_next_subgoal!r} unknown; choose one of {LOW_NEXT_SUBGOALS}")
        if "n_critics" in self.policy_kwargs:
            check_int("policy_kwargs' n_critics", self.policy_kwargs["n_critics"])
        self.low_kl_coef, self.low_kl_target, self.low_kl_multiplier_lr = check_kl_options(
            self.low_kl_coef, self.low_kl_target, self.low_kl_multiplier_lr, prefix="low_"
        )
        if self.low_kl_target is None and not math.isclose(self.low_kl_multiplier_lr, DEFAULT_KL_MULTIPLIER_LR, rel_tol=1e-6):
            warnings.warn(  # not refused: models saved with one before this check must still load
                f"low_kl_multiplier_lr ({self.low_kl_multiplier_lr:g}) is the learning rate of the multiplier that "
                "meets low_kl_target, and no low_kl_target is set: it is unused",
                UserWarning,
                stacklevel=3,
            )
        self._check_sb3_options()

    def _check_sb3_options(self) -> None:
        """SB3's own options that it checks late or not at all (a raw error inside ``learn``, or a run that never
        trains): the learning rates (a schedule by its values at the start and the end), ``train_freq``,
        ``gradient_steps``, ``seed`` (stored as an int) and ``verbose``; the others are left as given."""
        # a rate of 0 is taken: rl-zoo3's enjoy loads models with it, and a linear schedule ends there
        for name in ("learning_rate", "actor_learning_rate"):
            value = getattr(self, name)
            if callable(value):
                for progress in (1.0, 0.0):  # SB3's progress_remaining: 1 at the start, 0 at the end
                    check_float(f"{name}'s value at progress_remaining={progress:g}", value(progress), 0.0)
            else:
                check_float(name, value, 0.0)
        freq = self.train_freq
        if isinstance(freq, tuple):
            if len(freq) != 2:
                raise ValueError(f"train_freq must be an int or a (count, 'step' | 'episode') pair, got {freq!r}")
            freq = freq[0]
        check_int("train_freq", freq)
        steps = check_int("gradient_steps", self.gradient_steps, -1)
        if steps == 0:
            raise ValueError("gradient_steps must be >= 1, or -1 (as many as the env steps collected), got 0: 0 never trains")
        if self.seed is not None:
            self.seed = check_int("seed", self.seed, 0)  # an int: Python's random.seed takes no numpy integer
            if self.seed >= 2**32:
                raise ValueError(f"seed must be below 2**32 (numpy's seeds), got {self.seed}")
        _check_verbose(self.verbose)  # again: ``load`` may set it

    def _resolve_subgoal_space(self, indices: list[int] | None, limits: list[float] | None) -> None:
        """Set ``subgoal_key``, ``subgoal_indices``, ``subgoal_low`` and ``subgoal_high`` from the keywords, else the
        env's declaration or the one derived from it (``env_subgoals``: gymnasium-robotics' mazes and Fetch)."""
        declaration = env_subgoal_declaration(self.env, self.subgoal_freq)
        key = self.subgoal_key or (declaration.key if declaration else "observation")
        self._check_observation_space(self.observation_space, key)
        if self.low_zero_xy and key == "achieved_goal":
            raise ValueError(
                "low_zero_xy hides the subgoal's x, y in the low level's observation; with "
                "subgoal_key='achieved_goal' they are not part of that observation (it sees no x, y already)"
            )
        if declaration is None:
            declared, box = None, None
            source = "the env declares no subgoal space (no subgoal_indices / subgoal_space) and none is derived for it"
        elif key in declaration.spaces:
            (declared, box), source = declaration.spaces[key], declaration.source
        else:
            declared, box = None, None
            source = (
                f"{declaration.source} is for {' and '.join(map(repr, declaration.spaces))} dims, not {key!r} ones "
                f"(leave subgoal_key to the env, {declaration.key!r}, or give --subgoal-key {declaration.key})"
            )
        self.subgoal_key = key
        self.subgoal_indices, self.subgoal_low, self.subgoal_high = resolve_subgoal_space(
            key, self.observation_space[key], indices, limits, declared, box, source
        )

    def _refuse_vec_normalize(self, env: GymEnv | None = None) -> None:
        """VecNormalize is refused (on ``env``, or on the model's own env)."""
        found = self._vec_normalize_env if env is None else (unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None)
        if found is not None:
            raise ValueError(
                "VecNormalize is not supported: the subgoal transition and intrinsic reward need raw observations"
            )

    @staticmethod
    def _check_observation_space(space: spaces.Space, subgoal_key: str = "observation") -> None:
        if not isinstance(space, spaces.Dict):
            raise ValueError(
                f"HierarchicalSAC needs a Dict observation space with 'observation' and 'desired_goal' keys, got {space}"
            )
        for key in dict.fromkeys(("observation", "desired_goal", subgoal_key)):
            if key not in space.spaces:
                raise ValueError(f"the observation space has no {key!r} key (keys: {list(space.spaces)})")
            sub = space[key]
            if not isinstance(sub, spaces.Box) or len(sub.shape) != 1:
                raise ValueError(f"observation[{key!r}] must be a 1-D Box, got {sub}")

    def _learner_settings(self) -> dict[str, dict[str, Any]]:
        """Each level's learner settings from the hierarchy's own keywords, as ``LevelSpec`` fields (a level
        takes those its kind has, ``levels.hierarchy_fields``); the KL constraint is the low level's."""
        shared = dict(
            gamma=self.gamma,
            tau=self.tau,
            actor_lr=self.actor_lr_schedule(1.0),
            critic_lr=self.lr_schedule(1.0),
            ent_coef_lr=self.ent_coef_learning_rate,
            target_noise=self.target_policy_noise,
            target_noise_clip=self.target_noise_clip,
            policy_delay=self.policy_delay,
            critic_loss=self.critic_loss,
        )
        kl = dict(kl_coef=self.low_kl_coef, kl_target=self.low_kl_target, kl_multiplier_lr=self.low_kl_multiplier_lr)
        return {"high": shared, "low": {**shared, **kl}}

    def _low_zero_dims(self) -> list[int]:
        """Observation dims hidden from the low level: x, y (the first two subgoal dims) with ``low_zero_xy``."""
        if not self.low_zero_xy:
            return []
        if len(self.subgoal_indices) < 2:
            raise ValueError(f"low_zero_xy needs at least two subgoal dimensions (x, y), got {self.subgoal_indices}")
        return [int(i) for i in self.subgoal_indices[:2]]

    # ------------------------------------------------------------------------------------------
    # model set-up (from attributes only, so that ``load`` can rebuild everything)
    def _setup_model(self) -> None:
        self._check_options()  # again: ``load``'s keywords are set as attributes without the constructor's checks
        self._setup_lr_schedule()
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            level_options=self.level_options,
            learner_settings=self._learner_settings(),
            subgoal_indices=self.subgoal_indices,
            subgoal_low=self.subgoal_low,
            subgoal_high=self.subgoal_high,
            low_zero_dims=self._low_zero_dims(),
            subgoal_key=self.subgoal_key,
            subgoal_freq=self.subgoal_freq,
            **self.policy_kwargs,
        ).to(self.device)
        self._correction_fitness = resolve_fitness(
            self.correction_fitness, self.policy.low, mode_action=bool(self.level_options["low"].get("shiro_code"))
        )
        self._correction_precision = resolve_precision(self.correction_precision, self.device)
        obs_dim = self.observation_space["observation"].shape[0]
        goal_dim = self.observation_space["desired_goal"].shape[0]
        k, act_dim = self.policy.subgoal_box.dim, self.action_space.shape[0]
        if self.replay_buffer is None:
            self.replay_buffer = LowLevelBuffer(self.buffer_size, obs_dim + k, act_dim, self.device)
        if self.high_replay_buffer is None:  # segments hold the high level's states
            self.high_replay_buffer = HighLevelBuffer(
                self.high_buffer_size, self.policy.state_dim, goal_dim, k, act_dim, self.subgoal_freq, self.device
            )
        self._convert_train_freq()
        self._reset_rollout_state()
        self.last_train_stats: dict[str, float] = {}
        self._subgoal_stats = SubgoalStats()
        watch = self.subgoal_key == "observation" and self.num_timesteps < self.learning_starts
        box = self.policy.subgoal_box
        self._subgoal_watch = SubgoalDimensionWatch(box.indices, box.high - box.low) if watch else None

    def _reset_rollout_state(self) -> None:
        """Per-env hierarchical state: current subgoal and the open high-level segment."""
        goal_dim, k = self.observation_space["desired_goal"].shape[0], self.policy.subgoal_box.dim
        self._segments = SegmentTracker(
            self.n_envs, self.policy.state_dim, goal_dim, k, self.action_space.shape[0], self.subgoal_freq
        )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ):
        env_reset = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if env_reset:  # SB3 reset the env: drop the open segments, they belong to the old episodes
            self._reset_rollout_state()
            check_env_step(self._last_obs, None, self.num_timesteps, "from reset() ")
        if self._restored_log is not None:  # a checkpoint's logger state, into this run's logger
            for key, value in self._restored_log["values"].items():
                self.logger.name_to_value[key] = value
            self.logger.name_to_count.update(self._restored_log["counts"])
            self.logger.name_to_excluded.update(self._restored_log["excluded"])
            self._restored_log = None
        return result

    def log_state(self) -> dict[str, Any]:
        """What the logs have gathered since their last dump: the logger's pending values (``record_mean``'s
        running means with their counts, the latest values given to ``record``) and the subgoal statistics. A checkpoint
        keeps it, so that the first row a resumed run writes is the uninterrupted run's."""
        subgoal_stats = self._subgoal_stats.state()
        if self._restored_log is not None:  # restored, not yet applied: still what the logs hold
            return {**self._restored_log, "subgoal_stats": subgoal_stats}
        logger = vars(self).get("_logger")  # none before the first learn or set_logger
        if logger is None:
            return {"values": {}, "counts": {}, "excluded": {}, "subgoal_stats": subgoal_stats}
        return {
            "values": dict(logger.name_to_value),
            "counts": dict(logger.name_to_count),
            "excluded": dict(logger.name_to_excluded),
            "subgoal_stats": subgoal_stats,
        }

    def restore_log_state(self, state: dict[str, Any]) -> None:
        """Take up ``log_state()`` of a checkpoint: the subgoal statistics now, the logger's values at the start of
        the next ``learn`` (whose logger may not exist yet)."""
        self._subgoal_stats.load_state(state["subgoal_stats"])
        self._restored_log = {key: dict(state[key]) for key in ("values", "counts", "excluded")}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; a VecNormalize env or a wrong observation space is refused before anything changes."""
        self._refuse_vec_normalize(env)
        self._check_observation_space(env.observation_space, self.subgoal_key)
        super().set_env(env, force_reset)
        self._reset_rollout_state()

    # ------------------------------------------------------------------------------------------
    # rollouts
    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """New subgoals where a period starts, then the low level's action (random during warm-up)."""
        obs = np.asarray(self._last_obs["observation"], dtype=np.float32)
        goal = np.asarray(self._last_obs["desired_goal"], dtype=np.float32)
        state = self.policy.state_rows(obs, self._last_obs.get("achieved_goal"))
        sub = self.policy.subgoal_box.values(self._last_obs).astype(np.float32, copy=False)
        warm_up = self.num_timesteps < learning_starts
        if self._subgoal_watch is not None:
            self._watch_subgoal_dims(warm_up, sub)
        segments = self._segments
        decide = segments.due
        if decide.any():
            if segments.chosen.any():  # chosen where the last segment ended (``low_next_subgoal="new"``)
                new = segments.next_subgoal[decide]
                draw = ~segments.chosen[decide]
                if draw.any():
                    new[draw] = self._new_subgoals(decide & ~segments.chosen, state, goal, warm_up)
                segments.chosen[decide] = False
            else:
                new = self._new_subgoals(decide, state, goal, warm_up)
            segments.start(decide, new, goal[decide])
        low_input = self.policy.low_input_rows(obs, segments.subgoal)
        if warm_up:
            scaled = np.random.uniform(-1.0, 1.0, size=(n_envs, self.action_space.shape[0])).astype(np.float32)
        else:
            with th.no_grad():
                x = th.as_tensor(low_input, device=self.device)
                scaled = self.policy.low.act(x, deterministic=False).cpu().numpy()
        segments.last_low_input, segments.last_state, segments.last_values = low_input, state, sub
        return self.policy.unscale_actions(scaled), scaled

    def _new_subgoals(self, envs: np.ndarray, state: np.ndarray, goal: np.ndarray, warm_up: bool) -> np.ndarray:
        """Subgoals for the envs of the mask ``envs``: uniform in the subgoal box during warm-up, else the high
        level's, with its exploration."""
        if warm_up:
            return self.np_random_subgoals(int(envs.sum()))
        with th.no_grad():
            o, g = (th.as_tensor(rows[envs], device=self.device) for rows in (state, goal))
            return self.policy.choose_subgoal(o, g, deterministic=False).cpu().numpy()

    def subgoal_values(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Current values of the subgoal dims (``observation[subgoal_key][..., subgoal_indices]``): a subgoal
        ``g`` from ``high_policy`` or ``predict``'s state targets ``subgoal_values(obs) + g``."""
        if not isinstance(observation, dict) or self.subgoal_key not in observation:
            raise ValueError(f"subgoal_values needs a dict observation with a {self.subgoal_key!r} key")
        return self.policy.subgoal_box.values(observation)

    def _watch_subgoal_dims(self, warm_up: bool, sub: np.ndarray) -> None:
        """Feed the warm-up's subgoal values to the dimension check; at its end, warn (once) about dims that
        look like no position, and stop watching."""
        if warm_up:
            self._subgoal_watch.add(sub, self._last_obs.get("achieved_goal"))
            return
        message = self._subgoal_watch.report()
        self._subgoal_watch = None
        if message:
            warnings.warn(message, UserWarning, stacklevel=2)

    def np_random_subgoals(self, n: int) -> np.ndarray:
        """Uniform random subgoals in the subgoal box (warm-up exploration)."""
        return self.policy.subgoal_box.sample(n)

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, with each gym env's observations checked against its space (see ``ObservationShapeCheck``)."""
        if not isinstance(env, VecEnv) and not is_wrapped(env, ObservationShapeCheck):
            env = ObservationShapeCheck(env)
        return OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper)

    def _store_transition(
        self,
        replay_buffer: LowLevelBuffer,
        buffer_action: np.ndarray,
        new_obs: dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Low-level transition for every env; close the high-level segments that end here."""
        check_vec_observation(new_obs, self.observation_space, self.env)
        check_env_step(new_obs, reward, self.num_timesteps)
        next_obs = np.array(new_obs["observation"], dtype=np.float32)
        next_goal = np.array(new_obs["desired_goal"], dtype=np.float32)
        terminated = np.zeros(len(dones), dtype=np.float32)
        for i in np.flatnonzero(dones):
            terminal = infos[i]["terminal_observation"]
            check_env_step({key: np.asarray(value)[None] for key, value in terminal.items()}, None, self.num_timesteps)
            next_obs[i] = terminal["observation"]
            next_goal[i] = terminal["desired_goal"]
            terminated[i] = 0.0 if infos[i].get("TimeLimit.truncated", False) else 1.0
        next_rows = {"observation": next_obs}
        if self.subgoal_key != "observation":
            next_rows[self.subgoal_key] = next_key = np.array(new_obs[self.subgoal_key], dtype=np.float32)
            for i in np.flatnonzero(dones):
                next_key[i] = infos[i]["terminal_observation"][self.subgoal_key]
        next_sub = self.policy.subgoal_box.values(next_rows)
        segments = self._segments
        next_subgoal = segments.last_values + segments.subgoal - next_sub
        dist = np.linalg.norm(next_subgoal, axis=1)
        check_intrinsic_reward(dist, next_obs, self.num_timesteps)
        self._subgoal_stats.add_distances(dist)
        stored_subgoal = next_subgoal
        if self.low_next_subgoal == "new":
            stored_subgoal = self._choose_next_subgoals(new_obs, next_subgoal, dones)
        replay_buffer.add(
            segments.last_low_input,
            buffer_action,
            -self.low_reward_scale * dist,
            self.policy.low_input_rows(next_obs, stored_subgoal),
            terminated,
        )

        close = segments.record(segments.last_state, buffer_action, reward, dones)
        if close.any():
            self._subgoal_stats.add_progress(segments.start_subgoal[close], next_subgoal[close])
            next_state = self.policy.state_rows(next_obs, next_rows.get("achieved_goal"))
            segments.close(
                close, next_state[close], next_goal[close], terminated[close], self.high_replay_buffer, self.high_reward_scale
            )
        segments.subgoal = next_subgoal.astype(np.float32)
        self._last_obs = new_obs
        self._last_original_obs = new_obs

    def _choose_next_subgoals(self, new_obs: dict[str, np.ndarray], next_subgoal: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """``low_next_subgoal="new"``: where this step ends a segment but not the episode, choose the next
        segment's subgoal now, from the new observation (``_sample_action`` starts the segment with it), and
        return the subgoals of the stored next inputs: those, elsewhere h(s, g, s')."""
        segments = self._segments
        ends = (segments.length + 1 >= self.subgoal_freq) & ~np.asarray(dones, dtype=bool)
        if not ends.any():
            return next_subgoal
        obs = np.asarray(new_obs["observation"], dtype=np.float32)
        state = self.policy.state_rows(obs, new_obs.get("achieved_goal"))
        goal = np.asarray(new_obs["desired_goal"], dtype=np.float32)
        segments.next_subgoal[ends] = self._new_subgoals(ends, state, goal, self.num_timesteps < self.learning_starts)
        segments.chosen[ends] = True
        return np.where(ends[:, None], segments.next_subgoal, next_subgoal)

    def restart_episodes(self, env_seed: int) -> None:
        """Store the open segments as truncated ones, reseed and reset the training env, and start every env's
        hierarchy afresh: where a run starts or resumes from a checkpoint."""
        self.flush_open_segments()
        env = self.get_env()
        env.seed(env_seed)
        self._last_obs = env.reset()
        check_env_step(self._last_obs, None, self.num_timesteps, "from reset() ")
        self._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
        self._reset_rollout_state()

    def flush_open_segments(self) -> int:
        """Store every open high-level segment as a truncated (bootstrapped) one ending at the current
        observation, before the envs are reset mid-episode; returns how many were stored."""
        open_ = self._segments.open
        n = int(open_.sum())
        if n:
            obs = np.asarray(self._last_obs["observation"], dtype=np.float32)
            next_goal = np.asarray(self._last_obs["desired_goal"], dtype=np.float32)[open_]
            self._segments.close(
                open_,
                self.policy.state_rows(obs, self._last_obs.get("achieved_goal"))[open_],
                next_goal,
                np.zeros(n, np.float32),
                self.high_replay_buffer,
                self.high_reward_scale,
            )
        return n

    # ------------------------------------------------------------------------------------------
    # training
    def _update_learning_rates(self) -> None:
        progress = self._current_progress_remaining
        critic_lr, actor_lr = self.lr_schedule(progress), self.actor_lr_schedule(progress)
        self.policy.high.set_learning_rates(actor_lr, critic_lr)
        self.policy.low.set_learning_rates(actor_lr, critic_lr)
        self.logger.record("train/learning_rate", critic_lr)
        self.logger.record("train/actor_learning_rate", actor_lr)

    def set_kl_measurement(self, interval: int | None = None, probe_size: int | None = None) -> None:
        """Change how the low-level KL is measured (``kl_interval``, ``kl_probe_size``; None keeps a setting).
        A probe batch of another size is dropped and drawn afresh at the next measurement; one of the
        asked size (e.g. restored by a resume) is kept."""
        if interval is not None:
            self.kl_interval = check_int("kl_interval", interval, minimum=0)
        if probe_size is not None:
            self.kl_probe_size = check_int("kl_probe_size", probe_size)
            if self.kl_probe is not None and len(self.kl_probe) != self.kl_probe_size:
                self.kl_probe = None

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rates()
        stats: dict[str, list[th.Tensor]] = defaultdict(list)
        low = self.policy.low
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size)
            # KL across an update that changes the actor (TD3 changes it every policy_delay updates); under a
            # KL constraint ``low_kl`` is the constraint's KL of every actor update, and this one ``low_kl_probe``
            measure_kl = self.kl_interval > 0 and low.updates_actor_next and low.actor_updates % self.kl_interval == 0
            if measure_kl:
                if self.kl_probe is None:
                    self.kl_probe = self.replay_buffer.sample(self.kl_probe_size).obs.clone()
                with th.no_grad():
                    before = low.policy_stats(self.kl_probe)
            for key, value in low.update(batch).items():
                stats[f"low_{key}"].append(value)
            if measure_kl:
                with th.no_grad():
                    kl = low.kl(before, low.policy_stats(self.kl_probe))
                stats["low_kl" if low.kl_constraint is None else "low_kl_probe"].append(kl)
            self._low_updates_since_high += 1
            if self._low_updates_since_high >= self.high_train_freq and self.high_replay_buffer.size() > 0:
                self._low_updates_since_high -= self.high_train_freq
                for _ in range(self.high_gradient_steps):
                    self._train_high(stats)
        self._n_updates += gradient_steps
        self._record_stats(stats)

    def _train_high(self, stats: dict[str, list[th.Tensor]]) -> None:
        s = self.high_replay_buffer.sample(self.high_batch_size)
        subgoals = s.subgoals
        if self.off_policy_correction:
            policy = self.policy
            res = relabel_subgoals(
                policy.low,
                policy.low_layout,
                s,
                policy.subgoal_bounds,
                self.n_candidates,
                self._correction_fitness,
                self._correction_precision,
            )
            subgoals = res.subgoals
            stats["corr_orig_frac"].append((res.best_index == 0).float().mean())
            stats["corr_loc_frac"].append((res.best_index == 1).float().mean())
            stats["corr_rand_frac"].append((res.best_index >= 2).float().mean())
        high = self.policy.high
        batch = LevelBatch(
            self.policy.high_input(s.obs, s.goals),
            self.policy.subgoal_to_scaled(subgoals),
            s.rewards,
            self.policy.high_input(s.next_obs, s.next_goals),
            s.dones,
        )
        for key, value in high.update(batch).items():
            stats[f"high_{key}"].append(value)

    def _record_stats(self, stats: dict[str, list[th.Tensor]]) -> None:
        # one stack and one host copy for every statistic (a stack, a mean and a float each cost 5x more)
        means = th.stack([v[0] if len(v) == 1 else th.stack(v).mean() for v in stats.values()]).tolist() if stats else []
        for (key, values), value in zip(stats.items(), means):
            if not math.isfinite(value):
                level, _, quantity = key.partition("_")
                raise FloatingPointError(f"non-finite {quantity} ({value}) in the {level} level's update")
            # record_mean: a dump shows the mean over every update since the previous dump
            self.logger.record_mean(f"train/{key}", value)
            self.last_train_stats[key] = value
            if key == "low_kl":
                self.last_low_kl = value
                self.n_kl_measurements += len(values)
                self.low_kl_sum, self.low_kl_records = self.low_kl_sum + value, self.low_kl_records + 1
                self.low_kl_max = max(self.low_kl_max, value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def dump_logs(self) -> None:
        self._subgoal_stats.record(self.logger)
        super().dump_logs()

    def learn(
        self: SelfHierarchicalSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "HierarchicalSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHierarchicalSAC:
        if log_interval is not None:  # SB3 takes the episode count modulo it
            check_int("log_interval", log_interval)
        previous = flush_denormal_enabled()
        if self.flush_denormal:
            th.set_flush_denormal(True)  # a no-op returning False where the CPU cannot
        self._learn_clock = (time.perf_counter(), 0.0 if reset_num_timesteps else self.training_seconds)
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            self._tick_clock()
            self._learn_clock = None
            if self.flush_denormal:
                th.set_flush_denormal(previous)

    def _tick_clock(self) -> None:
        """Bring ``training_seconds`` up to now while ``learn`` runs."""
        if self._learn_clock is not None:
            start, before = self._learn_clock
            self.training_seconds = before + time.perf_counter() - start

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, *args: Any, **kwargs: Any) -> None:
        """SB3's ``save``, with ``training_seconds`` brought up to now (a checkpoint taken inside ``learn``)."""
        self._tick_clock()
        super().save(path, *args, **kwargs)

    # ------------------------------------------------------------------------------------------
    # evaluation
    @property
    def high_policy(self) -> HighLevelPolicy:
        """The high level alone: ``high_policy.predict(obs, goal) -> subgoal`` (numpy, env units)."""
        return HighLevelPolicy(self.policy)

    @property
    def low_policy(self) -> LowLevelPolicy:
        """The low level alone: ``low_policy.predict(obs, subgoal) -> env action`` (numpy, env units)."""
        return LowLevelPolicy(self.policy)

    # ------------------------------------------------------------------------------------------
    # persistence
    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "high_replay_buffer",
            "actor_lr_schedule",
            "kl_probe",
            "_segments",
            "_subgoal_stats",
            "last_train_stats",
            "_subgoal_watch",
            "_restored_log",
            "_learn_clock",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names = ["policy"]
        for level in ("high", "low"):
            names += [f"policy.{level}.{name}" for name in getattr(self.policy, level).optimizers()]
        return names, []

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs,
    ) -> HierarchicalSAC:
        """SB3's ``load``, refusing with a clear message: a missing, truncated or foreign file, one of another
        ``variant`` than a ``variant=`` keyword asks for, a keyword that would change the saved subgoals
        (``FIXED_AT_LOAD``) or levels (their learners and settings, ``reference``, ``low_zero_xy``), a keyword that
        is no option of the model, or an option value that cannot work (checked as the constructor checks it)."""
        data = check_model_file(path, kwargs.get("variant"))
        for key in FIXED_AT_LOAD:
            given = kwargs.pop(key, None)  # equal to the saved ones, they change nothing; subgoal_limits is no attribute
            saved = data.get("subgoal_high" if key == "subgoal_limits" else key)
            if given is not None and not _same_setting(given, saved):
                raise ValueError(
                    f"load cannot change {key} (saved: {saved!r}, given: {given!r}): it shapes the model's subgoals "
                    "(its networks' inputs and the segments its buffers hold); train a new model to change it"
                )
        cls._refuse_level_changes(kwargs, data)
        unknown = sorted(set(kwargs) - set(inspect.signature(cls.__init__).parameters) - set(data))
        if unknown:  # SB3 would set them as attributes that nothing reads
            raise TypeError(f"load got keywords that are no option of {cls.__name__}: {unknown}")
        return super().load(
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )

    @staticmethod
    def _refuse_level_changes(kwargs: dict[str, Any], data: dict[str, Any]) -> None:
        """Take ``load``'s level keywords (``LEVEL_KEYWORDS``, ``reference``, ``low_zero_xy``) out of ``kwargs``
        where they equal the saved model's, and refuse those that differ: the constructor reads them (SB3 would
        only set them as attributes, which nothing reads after it), and the saved networks, optimisers and input
        masks are built from them."""
        given = {key: kwargs.pop(key) for key in LEVEL_KEYWORDS if key in kwargs}
        changed = changed_level_keywords(given, data["level_options"])
        for key, default in (("reference", "paper"), ("low_zero_xy", False)):
            if key in kwargs and not _same_setting(kwargs[key], data.get(key, default)):
                changed.append((key, data.get(key, default), kwargs[key]))
            kwargs.pop(key, None)
        if changed:
            what = "; ".join(f"{key} (saved: {saved!r}, given: {value!r})" for key, saved, value in changed)
            raise ValueError(
                f"load cannot change {what}: the levels' learners, temperatures, noise and inputs are built into the "
                "saved networks and optimisers; train a new model to change them"
            )

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Write both levels' buffers to one file (``buffer_file``): their filled rows only, so the file is as
        large as what they hold; a path without a suffix gets ``.pkl``, as in SB3. A stream given is written and
        left open (SB3 closes it, which discards an ``io.BytesIO``'s contents)."""
        file = open_path(path, "w", self.verbose, suffix="pkl")
        try:
            write_buffers(file, {"low": self.replay_buffer, "high": self.high_replay_buffer})
        finally:
            if file is not path:
                file.close()
            else:
                file.flush()

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """Load both buffers saved by ``save_replay_buffer`` (or the pickled ones of older versions); they must
        match this model's spaces (refused otherwise, the model's buffers left as they were).

        ``truncate_last_traj`` is accepted for SB3/rl-zoo compatibility: these buffers hold only
        finished transitions and segments, so there is nothing to truncate.
        """
        name = "the replay buffer stream"
        if isinstance(path, (str, pathlib.Path)):
            name = repr(str(path))
            if not pathlib.Path(path).exists() and not pathlib.Path(f"{path}.pkl").exists():  # SB3 tries PATH.pkl too
                raise FileNotFoundError(f"no replay buffer file at {name}")
        file = open_path(path, "r", self.verbose, suffix="pkl")
        try:
            low, high = self._read_buffers(file, name)
        finally:
            if file is not path:  # the caller's stream stays the caller's
                file.close()
        low.to(self.device)
        high.to(self.device)
        self.replay_buffer, self.high_replay_buffer = low, high

    def _read_buffers(self, file: io.BufferedIOBase, name: str) -> tuple[LowLevelBuffer, HighLevelBuffer]:
        """The buffers of a file: this version's format, read into this model's buffers where they fit, or the
        pickled whole-capacity buffers of older versions; either checked against this model's spaces."""
        unreadable = f"{name} is not a readable replay buffer file: truncated or corrupt"
        offset = file.tell() if file.seekable() else None  # a caller's stream may start further in
        start = file.read(len(BUFFER_FILE_MAGIC))
        if is_buffer_file(start):
            check = functools.partial(self._check_buffer_spaces, name=name)
            try:
                data = read_buffers(file, self.device, {"low": self.replay_buffer, "high": self.high_replay_buffer}, check)
            except BufferFileError as err:
                raise ValueError(f"{unreadable} ({err})") from None
            return data["low"], data["high"]
        try:
            if offset is not None:
                file.seek(offset)
                data = pickle.load(file)
            else:
                data = pickle.loads(start + file.read())
        except Exception as err:  # unpickling a damaged file raises almost anything (EOFError, MemoryError, ...)
            raise ValueError(f"{unreadable} ({type(err).__name__}: {err})") from None
        self._check_buffer_spaces(data, name)
        return data["low"], data["high"]

    def _check_buffer_spaces(self, data: Any, name: str) -> None:
        """``data`` is a low and a high buffer whose spaces are this model's (ValueError saying what differs)."""
        if not isinstance(data, dict) or set(data) != {"low", "high"}:
            raise ValueError(f"{name} is not a HierarchicalSAC replay buffer file (expected 'low' and 'high' buffers)")
        low, high = data["low"], data["high"]
        if not isinstance(low, LowLevelBuffer) or not isinstance(high, HighLevelBuffer):
            raise ValueError(f"{name} holds {type(low).__name__}/{type(high).__name__}, not HIRO buffers")
        expect_low = (self.replay_buffer.input_dim, self.replay_buffer.action_dim)
        expect_high = (
            self.high_replay_buffer.obs_dim,
            self.high_replay_buffer.goal_dim,
            self.high_replay_buffer.subgoal_dim,
            self.high_replay_buffer.action_dim,
            self.high_replay_buffer.segment_len,
        )
        got_low = (low.input_dim, low.action_dim)
        got_high = (high.obs_dim, high.goal_dim, high.subgoal_dim, high.action_dim, high.segment_len)
        if got_low != expect_low or got_high != expect_high:
            raise ValueError(
                f"replay buffer spaces do not match this model: low (input, action) dims {got_low} vs {expect_low}, "
                f"high (obs, goal, subgoal, action, c) {got_high} vs {expect_high}"
            )


__all__ = ["DEFAULT_VARIANT", "VARIANTS", "HierarchicalSAC", "HierarchyState"]
