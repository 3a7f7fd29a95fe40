"""HierarchicalSAC: HIRO (Nachum et al. 2018) and SHIRO (Watanabe et al. 2021) as one SB3 algorithm.

Every ``subgoal_freq`` env steps the high level reads (observation, desired_goal) and emits a subgoal
in the (relative) subgoal space; between decisions the subgoal follows h(s, g, s') = s + g - s' on the
subgoal dimensions. The low level reads (observation, subgoal), acts, and is rewarded
``-low_reward_scale * ||s + g - s'||``; the high level is rewarded with ``high_reward_scale`` times the
sum of the env rewards over its segment. Each level is a SAC, TD3, CrossQ or TQC learner (``variant`` presets
choose SAC and TD3; ``high_learner`` / ``low_learner`` any kind).

SB3's rollout loop is kept: its hooks (``rollouts.HierarchyRollouts``) choose subgoals and low-level actions with
per-env state, write low-level transitions and close high-level segments; ``train`` updates the low level every call
and the high level (with the off-policy correction) once per ``high_train_freq`` low-level updates. The levels'
settings are ``config``'s, the checks of the other options ``options``', the files' ``model_file`` and
``buffer_file``.
"""

from __future__ import annotations

import inspect
import io
import math
import pathlib
import time
import warnings
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from sb3_shiro.common.checks import check_int
from sb3_shiro.common.denormals import flush_denormal_enabled
from sb3_shiro.common.env_checks import ObservationShapeCheck
from sb3_shiro.hsac.buffer_file import load_buffers, save_buffers
from sb3_shiro.hsac.buffers import HighLevelBuffer, LowLevelBuffer, check_env_step
from sb3_shiro.hsac.config import LEVEL_KEYWORDS, SHARED_KEYWORDS, HierarchyConfig
from sb3_shiro.hsac.correction import relabel_subgoals, resolve_fitness, resolve_precision
from sb3_shiro.hsac.levels import DEFAULT_VARIANT, VARIANTS
from sb3_shiro.hsac.log_state import KEYS as LOG_KEYS
from sb3_shiro.hsac.log_state import logger_state, restore_logger
from sb3_shiro.hsac.model_file import check_load
from sb3_shiro.hsac.options import check_options, check_verbose, refuse_unread_options
from sb3_shiro.hsac.policies import GoalMlpPolicy, HierarchyState, HighLevelPolicy, LowLevelPolicy
from sb3_shiro.hsac.rollouts import HierarchyRollouts
from sb3_shiro.hsac.segments import SubgoalStats
from sb3_shiro.hsac.subgoal_space import (
    SubgoalDimensionWatch,
    check_goal_observation_space,
    model_subgoal_space,
)
from sb3_shiro.learners import LevelBatch, LevelSpec, TD3Learner
from sb3_shiro.learners.base import CRITIC_LOSSES

SelfHierarchicalSAC = TypeVar("SelfHierarchicalSAC", bound="HierarchicalSAC")


class HierarchicalSAC(HierarchyRollouts, OffPolicyAlgorithm):
    """Goal-conditioned two-level off-policy RL (HIRO / SHIRO).

    Every keyword applies to the hierarchy it builds or is refused with a ``ValueError`` that names it: a level's
    setting given for a level that does not read it, or a shared one other than its default that no level reads
    (``hsac.config.SETTINGS`` says which level kinds read which; e.g. ``policy_delay`` on an all-SAC hierarchy).

    :param policy: ``"GoalMlp"`` (or the policy class)
    :param env: a Gymnasium env (or id) with a Dict observation holding ``observation`` and ``desired_goal``
    :param variant: ``PRESET[+high=KIND][+low=KIND][+code]``, as the command line names it: a preset of ``VARIANTS``
        (learner kinds and temperatures), other learner kinds for its levels, SHIRO's code's SAC rule (``+code``)
    :param reference: whose choices the SAC levels take where SHIRO's paper and code differ: ``"paper"`` (SB3's SAC;
        the default) or ``"shiro-code"`` (``+code``: actor, temperature and targets every ``policy_delay`` critic
        updates, the first critic in the actor's loss, pfrl's temperature loss, 256x256 xavier actors in place of
        the paper's 300x300 (an explicit ``pi`` is kept), the correction scoring a SAC low level by its mode action)
    :param learning_rate: critic learning rate of both levels (float or schedule)
    :param actor_learning_rate: actor learning rate of both levels (float or schedule)
    :param ent_coef_learning_rate: learning rate of learned temperatures (on log alpha)
    :param buffer_size: capacity of the low-level buffer (transitions)
    :param high_buffer_size: capacity of the high-level buffer (segments); default ``buffer_size``
    :param learning_starts: warm-up steps with uniform random actions and subgoals (one per period)
    :param batch_size: low-level minibatch size
    :param high_batch_size: high-level minibatch size; default ``batch_size``
    :param tau: soft target update coefficient (of every kind with target networks: all but CrossQ)
    :param gamma: discount of both levels (the high level discounts once per decision)
    :param train_freq: low-level training frequency (SB3 semantics)
    :param gradient_steps: low-level gradient steps per training call
    :param subgoal_freq: the high level's decision period c
    :param high_train_freq: low-level updates per high-level update; default ``subgoal_freq``
    :param high_gradient_steps: gradient steps per high-level update
    :param high_learner: ``"sac"``, ``"td3"``, ``"crossq"`` or ``"tqc"`` (sb3-contrib's, with its defaults) for the
        high level; default: the variant's
    :param low_learner: the same for the low level
    :param high_learner_kwargs: ``LevelSpec`` options of the high level's kind that the hierarchy does not set:
        CrossQ's ``critic_net_arch``, ``policy_delay``, ``critic_loss``, ``batch_norm_momentum``,
        ``renorm_warmup_steps``, ``adam_betas``; TQC's ``n_quantiles``, ``top_quantiles_to_drop_per_net``,
        ``policy_delay``; SAC's ``policy_delay``, ``actor_q``, ``ent_coef_loss``, ``actor_init`` (``+code`` sets
        these four); any kind's ``n_critics``
    :param low_learner_kwargs: the same for the low level
    :param high_ent_coef: temperature of a SAC, CrossQ or TQC high level: a float, ``"auto"`` or ``"auto_<init>"``
    :param low_ent_coef: the same for the low level
    :param high_target_entropy: target entropy of a learned high-level temperature; ``"auto"`` = -dim(subgoal)
    :param low_target_entropy: the same for the low level; ``"auto"`` = -dim(action)
    :param high_noise_std: TD3 exploration std of the high level, in subgoal units
    :param low_noise_std: TD3 exploration std of the low level, in action units
    :param target_policy_noise: TD3 target smoothing std, in the level's own units
    :param target_noise_clip: TD3 target smoothing clip, in the level's own units
    :param policy_delay: critic updates per actor (and target) update of TD3 levels, and of SAC levels (with their
        temperature) under ``+code``; CrossQ's and TQC's come from their learner kwargs
    :param critic_loss: ``"huber"`` (HIRO's and SHIRO's code) or ``"mse"`` (SB3's), of SAC and TD3 levels
    :param high_reward_scale: factor on the high level's summed env reward
    :param low_reward_scale: factor on the low level's intrinsic reward
    :param off_policy_correction: relabel sampled high-level subgoals (HIRO's correction)
    :param n_candidates: candidates per relabelling (stored, s_{t+c} - s_t, and random draws)
    :param correction_fitness: ``"auto"`` (log-likelihood for a SAC-family low level, mean-action error for TD3
        and under ``+code``), ``"mean"`` or ``"log_prob"``
    :param correction_precision: ``"float32"`` (exact), ``"bfloat16"`` (bf16 scores, near-ties re-checked in
        float32; about 3x faster where bf16 units exist) or ``"auto"`` (bfloat16 on GPUs and bf16-capable CPUs)
    :param subgoal_indices: dimensions of ``observation[subgoal_key]`` forming the subgoal space; default: the
        env's ``subgoal_indices``, or those derived for gymnasium-robotics' mazes and Fetch envs, else all
    :param subgoal_limits: symmetric half-ranges of the subgoal box; default: the env's ``subgoal_space`` entries
        of those dims, or the limits derived for gymnasium-robotics' mazes and Fetch envs
    :param subgoal_key: the key those dims index into: ``"observation"`` or ``"achieved_goal"`` (the high level
        then reads ``[observation, achieved_goal, desired_goal]``); None: the env's choice, else ``"observation"``
    :param low_zero_xy: zero x, y (the first two subgoal dims) in the low level's observation, as HIRO's code does
        (``ZERO_OBS``; the subgoal, the reward and the correction still use them); not with ``"achieved_goal"``
    :param low_next_subgoal: the subgoal in the low level's stored next input where a segment ends (not the
        episode): ``"transition"`` h(s, g, s') carried on, or ``"new"``, the next segment's, chosen from s' (HIRO's
        TF code); the reward is -||s + g - s'|| either way
    :param low_kl_coef: soft KL constraint on the low level: each actor step minimises its objective plus
        ``low_kl_coef * E_s[KL(pi_new || pi_old)]`` on the batch states (0: off; see ``KLConstraint``)
    :param low_kl_target: hard KL constraint on the low level: the mean KL per actor update held at or below this
        epsilon by a learned Lagrange multiplier, no single update above 2 epsilon (None: off)
    :param low_kl_multiplier_lr: Adam learning rate of that multiplier's log (with ``low_kl_target`` only)
    :param kl_interval: measure the low-level KL across one actor update every this many actor updates (0: never;
        ``train/low_kl_probe`` under a KL constraint, whose ``train/low_kl`` is that of every actor update)
    :param kl_probe_size: size of the fixed probe batch for the KL
    :param flush_denormal: flush subnormal floats to zero while ``learn`` runs (its thread; restored after), where
        the CPU supports it: Adam's averages of dead ReLU units decay into the subnormal range, many times slower
    :param policy_kwargs: ``net_arch``, ``high_net_arch``, ``low_net_arch`` (each a list, or SB3's
        ``dict(pi=[...], qf=[...])``), ``activation_fn``, ``n_critics``
    :param stats_window_size: SB3's: the number of episodes the rollout statistics (``rollout/ep_rew_mean``) average
    :param tensorboard_log: SB3's: folder for TensorBoard logs (None: none)
    :param verbose: SB3's: 0 silent, 1 info, 2 debug
    :param seed: SB3's: seed of the random generators (Python, numpy, torch, the env's action space)
    :param device: SB3's: ``"auto"``, ``"cpu"``, ``"cuda"`` or a ``torch.device``
    :param _init_setup_model: SB3's: build the networks and buffers now (``load`` builds them itself)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"GoalMlp": GoalMlpPolicy, "MultiInputPolicy": GoalMlpPolicy}
    policy: GoalMlpPolicy
    replay_buffer: LowLevelBuffer

    def __init__(
        self,
        policy: str | type[GoalMlpPolicy],
        env: GymEnv | str,
        variant: str = DEFAULT_VARIANT,
        reference: str | None = None,
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule = 1e-4,
        ent_coef_learning_rate: float = LevelSpec.ent_coef_learning_rate,
        buffer_size: int = 200_000,
        high_buffer_size: int | None = None,
        learning_starts: int = 2500,
        batch_size: int = 100,
        high_batch_size: int | None = None,
        tau: float = LevelSpec.tau,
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
        target_policy_noise: float = LevelSpec.target_policy_noise,
        target_noise_clip: float = LevelSpec.target_noise_clip,
        policy_delay: int = TD3Learner.policy_delay,
        critic_loss: str = CRITIC_LOSSES[0],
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
        low_kl_coef: float = LevelSpec.kl_coef,
        low_kl_target: float | None = LevelSpec.kl_target,
        low_kl_multiplier_lr: float = LevelSpec.kl_multiplier_lr,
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
        check_verbose(verbose)  # SB3 compares it with ints before any check of ours
        given = dict(locals())  # the keywords, before any other local: the levels' settings are read from them by name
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
        # the levels' settings: the variant's, the keywords' over them, checked, and refused where no level reads them
        config = HierarchyConfig.from_keywords(variant, reference, {k: given[k] for k in (*LEVEL_KEYWORDS, *SHARED_KEYWORDS)})
        self.variant, self.reference, self.level_options = variant, config.reference, config.levels
        # the other options stored as given (None: the default named), then checked and converted by ``check_options``
        for key, value in {**given, **config.shared}.items():
            if key in _STORED:
                setattr(self, key, value)
        self.high_buffer_size = buffer_size if high_buffer_size is None else high_buffer_size
        self.high_batch_size = batch_size if high_batch_size is None else high_batch_size
        self.high_train_freq = subgoal_freq if high_train_freq is None else high_train_freq
        check_options(self)
        refuse_unread_options(self, _DEFAULTS)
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
        self._refuse_vec_normalize()
        if _init_setup_model:  # ``load`` restores the subgoal space from the saved data instead
            check_goal_observation_space(self.observation_space, subgoal_key or "observation")
            self.subgoal_key, self.subgoal_indices, self.subgoal_low, self.subgoal_high = model_subgoal_space(
                self.env, self.observation_space, self.subgoal_freq, subgoal_key, subgoal_indices, subgoal_limits, low_zero_xy
            )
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

    @property
    def hierarchy_config(self) -> HierarchyConfig:
        """The levels' settings as this model holds them (``level_options`` and the shared settings' attributes)."""
        shared = {key: getattr(self, key) for key in SHARED_KEYWORDS}
        return HierarchyConfig.from_saved(self.variant, self.reference, self.level_options, shared)

    def _refuse_vec_normalize(self, env: GymEnv | None = None) -> None:
        """VecNormalize is refused (on ``env``, or on the model's own env)."""
        found = self._vec_normalize_env if env is None else (unwrap_vec_normalize(env) if isinstance(env, VecEnv) else None)
        if found is not None:
            raise ValueError(
                "VecNormalize is not supported: the subgoal transition and intrinsic reward need raw observations"
            )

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
        check_options(self)  # again: ``load``'s keywords are set as attributes without the constructor's checks
        config = self.hierarchy_config  # checks the shared settings, which ``load`` may have set, too
        for key, value in config.shared.items():
            setattr(self, key, value)
        self._setup_lr_schedule()
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            config=config,
            common=dict(gamma=self.gamma, actor_lr=self.actor_lr_schedule(1.0), critic_lr=self.lr_schedule(1.0)),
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
            restore_logger(self.logger, self._restored_log)
            self._restored_log = None
        return result

    def log_state(self) -> dict[str, Any]:
        """What the logs have gathered since their last dump: the logger's pending values (``log_state``) and the
        subgoal statistics. A checkpoint keeps it, so that the first row a resumed run writes is the uninterrupted
        run's; one restored and not yet applied is still what the logs hold."""
        logs = self._restored_log if self._restored_log is not None else logger_state(vars(self).get("_logger"))
        return {**logs, "subgoal_stats": self._subgoal_stats.state()}

    def restore_log_state(self, state: dict[str, Any]) -> None:
        """Take up ``log_state()`` of a checkpoint: the subgoal statistics now, the logger's values at the start of
        the next ``learn`` (whose logger may not exist yet)."""
        self._subgoal_stats.load_state(state["subgoal_stats"])
        self._restored_log = {key: dict(state[key]) for key in LOG_KEYS}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; a VecNormalize env or a wrong observation space is refused before anything changes."""
        self._refuse_vec_normalize(env)
        check_goal_observation_space(env.observation_space, self.subgoal_key)
        super().set_env(env, force_reset)
        self._reset_rollout_state()

    # ------------------------------------------------------------------------------------------
    # the envs
    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, with each gym env's observations checked against its space (see ``ObservationShapeCheck``)."""
        if not isinstance(env, VecEnv) and not is_wrapped(env, ObservationShapeCheck):
            env = ObservationShapeCheck(env)
        return OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper)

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
            policy, how = self.policy, (self.n_candidates, self._correction_fitness, self._correction_precision)
            res = relabel_subgoals(policy.low, policy.low_layout, s, policy.subgoal_bounds, *how)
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
            return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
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
        return [*super()._excluded_save_params(), *_NOT_SAVED]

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
        """SB3's ``load``, refusing with a clear message a file that cannot be this model, or keywords that would
        change what it was built from (``model_file.check_load``); the other keywords are checked as the
        constructor checks them."""
        check_load(path, kwargs, inspect.signature(cls.__init__).parameters)
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Write both levels' buffers to one file (``buffer_file``): their filled rows only, so the file is as
        large as what they hold; a path without a suffix gets ``.pkl``, as in SB3."""
        save_buffers(path, self.replay_buffer, self.high_replay_buffer, self.verbose)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """Load both buffers saved by ``save_replay_buffer`` (or the pickled ones of older versions); they must
        match this model's spaces (refused otherwise, the model's buffers left as they were).

        ``truncate_last_traj`` is accepted for SB3/rl-zoo compatibility: these buffers hold only
        finished transitions and segments, so there is nothing to truncate.
        """
        low, high = load_buffers(path, self.replay_buffer, self.high_replay_buffer, self.device, self.verbose)
        self.replay_buffer, self.high_replay_buffer = low, high


#: The constructor's defaults (the options ``options.refuse_unread_options`` compares with).
_DEFAULTS = {name: p.default for name, p in inspect.signature(HierarchicalSAC.__init__).parameters.items()}
#: The keywords the constructor stores as attributes of the same name, besides SB3's (the shared level settings
#: checked by ``config``; ``high_*`` sizes that default to others are set apart).
_STORED = (
    *SHARED_KEYWORDS,
    *("subgoal_key", "actor_learning_rate", "subgoal_freq", "high_gradient_steps", "high_reward_scale"),
    *("low_reward_scale", "off_policy_correction", "n_candidates", "correction_fitness", "correction_precision"),
    *("low_zero_xy", "low_next_subgoal", "flush_denormal", "kl_interval", "kl_probe_size"),
)

#: What a model file leaves out besides SB3's: the high level's buffer (``save_replay_buffer`` writes it), what
#: ``_setup_model`` rebuilds, and a checkpoint's own (the KL probe, the logs' pending state).
_NOT_SAVED = ("high_replay_buffer", "actor_lr_schedule", "kl_probe", "_segments", "_subgoal_stats", "last_train_stats")
_NOT_SAVED += ("_subgoal_watch", "_restored_log", "_learn_clock")

__all__ = ["DEFAULT_VARIANT", "VARIANTS", "HierarchicalSAC", "HierarchyState"]
