"""``GoalMlp``: the container policy holding both levels of the hierarchy, and a public view of each level.

The high level reads ``[state, desired_goal]`` and outputs a subgoal (scaled to [-1, 1] in the subgoal
box), where the state is ``observation`` (``subgoal_key="observation"``) or ``[observation, achieved_goal]``
(``subgoal_key="achieved_goal"``: the subgoal dims live in ``achieved_goal``, e.g. gymnasium-robotics' mazes,
whose ``observation`` has no x, y); the low level reads ``[observation, subgoal]`` (subgoal in absolute units)
and outputs the env action (scaled to [-1, 1] in the action box, unscaled by SB3's ``predict``).
``HighLevelPolicy`` and ``LowLevelPolicy`` run one level alone, numpy in and out, in env units.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_shiro.hsac.config import HierarchyConfig
from sb3_shiro.hsac.levels import DEFAULT_NET_ARCH
from sb3_shiro.hsac.subgoal_space import SubgoalBox, subgoal_transition
from sb3_shiro.learners import LevelLearner, make_learner
from sb3_shiro.learners.networks import check_activation_fn

NetArch = Sequence[int] | dict[str, Sequence[int]]


def split_net_arch(net_arch: NetArch, name: str = "net_arch") -> tuple[list[int], list[int]]:
    """``(actor layers, critic layers)`` from a list (both) or SB3's ``dict(pi=[...], qf=[...])``; anything else (an
    int, a string, a bool or non-positive width) is refused naming ``name`` and the expected form."""
    if isinstance(net_arch, dict):
        if set(net_arch) != {"pi", "qf"}:
            raise ValueError(
                f"{name} as a dict needs exactly the keys 'pi' (actor) and 'qf' (critics), got {sorted(net_arch)}"
            )
        pi, qf = net_arch["pi"], net_arch["qf"]
    else:
        pi = qf = net_arch
    layers = []
    for part, value in (("pi", pi), ("qf", qf)):
        listed = isinstance(value, Sequence) and not isinstance(value, (str, bytes))
        listed = listed or (isinstance(value, np.ndarray) and value.ndim == 1)
        widths = listed and all(
            isinstance(w, (int, np.integer)) and not isinstance(w, (bool, np.bool_)) and w > 0 for w in value
        )
        if not widths:
            where, form = (f"[{part!r}]", "") if isinstance(net_arch, dict) else ("", " or dict(pi=[...], qf=[...])")
            raise ValueError(f"{name}{where} must be a list of positive layer widths{form}, e.g. [64, 64], got {value!r}")
        layers.append([int(w) for w in value])
    return layers[0], layers[1]


def _copy_arch(net_arch: Any, name: str = "net_arch") -> list[int] | dict[str, list[int]]:
    """A copy of ``net_arch`` in its form (a list, or a ``pi``/``qf`` dict), checked by ``split_net_arch`` first so
    that an int, a string or a bad width is refused naming ``name``, not met by a raw error."""
    actor, critic = split_net_arch(net_arch, name)
    return {"pi": actor, "qf": critic} if isinstance(net_arch, dict) else actor


def _check_action_space(action_space: spaces.Space) -> None:
    """Refuse an action space that is not a 1-D Box: the low level's actor emits a flat vector, and a Box of
    another shape would train on flat actions and then fail (or mis-broadcast) where a batch is unscaled."""
    if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
        shape = getattr(action_space, "shape", None)
        raise ValueError(
            f"HierarchicalSAC needs a 1-D Box action space, got {action_space} (shape {shape}); wrap the env so "
            "that its actions are a flat vector"
        )


def _refuse_obs_dict(caller: str, values: dict[str, Any], expected: str) -> None:
    """Refuse a whole observation dict where a level's ``predict`` takes one of its entries (a natural slip),
    saying which entries to pass (``expected``)."""
    for name, value in values.items():
        if isinstance(value, Mapping):
            raise ValueError(
                f"{caller} takes arrays, not the observation dict: {name} is a dict with the keys {list(value)}; "
                f"pass {expected}"
            )


def as_rows(name: str, value: Any, dim: int) -> tuple[np.ndarray, bool]:
    """``value`` as float32 rows ``(n, dim)`` and whether it was batched; a wrong shape names the expected one, and
    NaN or inf is refused naming the input (a network would turn it into a NaN action without a word)."""
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as error:  # a dict, strings, ragged rows: numpy's message names no input
        shown = repr(value) if len(repr(value)) <= 200 else f"{repr(value)[:200]}..."
        raise ValueError(f"{name} must be an array of numbers, ({dim},) or (n_envs, {dim}), got {shown}: {error}") from error
    if array.ndim not in (1, 2) or array.shape[-1] != dim:
        raise ValueError(f"{name} has shape {array.shape}, expected ({dim},) or (n_envs, {dim})")
    if not np.isfinite(array).all():
        shown = array.reshape(-1)[:8].tolist()
        raise ValueError(f"{name} holds NaN or inf ({shown}): predict needs finite inputs")
    return array.reshape(-1, dim), array.ndim == 2


class HierarchyState(NamedTuple):
    """``predict``'s state per env: the subgoal pursued, the steps taken since the env's last subgoal
    decision began counting (a new subgoal is chosen where ``steps % subgoal_freq == 0``), and the subgoal
    dims' values at the previous step (for the subgoal transition ``h``)."""

    subgoal: np.ndarray
    steps: np.ndarray
    previous: np.ndarray

    def decided(self, subgoal_freq: int) -> np.ndarray:
        """Envs whose last ``predict`` call chose a new subgoal."""
        return (self.steps - 1) % subgoal_freq == 0


class LowInputLayout(NamedTuple):
    """The low level's input ``[observation, subgoal]`` and how it is read off the high level's state rows
    (``observation``, or ``[observation, achieved_goal]``): the one definition of that layout, which the
    policy and the off-policy correction use.

    :param state_subgoal_indices: the subgoal dims as indices into a state row
    :param obs_dim: how many leading dims of a state row are the observation
    :param obs_mask: 1 where the low level sees the observation, 0 on its zeroed dims (None: it sees all)
    """

    state_subgoal_indices: th.Tensor
    obs_dim: int
    obs_mask: th.Tensor | None = None

    def observation(self, states: th.Tensor) -> th.Tensor:
        """What the low level reads of state rows (any leading shape): the observation, zeroed dims zeroed."""
        seen = states[..., : self.obs_dim]
        return seen if self.obs_mask is None else seen * self.obs_mask

    def subgoal_values(self, states: th.Tensor) -> th.Tensor:
        """The subgoal dims' values in state rows."""
        return states.index_select(-1, self.state_subgoal_indices)

    def join(self, observation: th.Tensor, subgoal: th.Tensor) -> th.Tensor:
        """The low level's input from an observation (zeroed dims are zeroed here) and a subgoal."""
        if self.obs_mask is not None:
            observation = observation * self.obs_mask
        return th.cat([observation, subgoal], dim=-1)

    def state_input(self, states: th.Tensor, subgoal: th.Tensor) -> th.Tensor:
        """The low level's input from stored state rows and subgoals (any matching leading shape)."""
        return self.join(states[..., : self.obs_dim], subgoal)

    def split_weight(self, weight: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """A first layer's weight ``(H, obs_dim + k)`` as its observation and its subgoal columns."""
        return weight[:, : self.obs_dim], weight[:, self.obs_dim :]


class GoalMlpPolicy(BasePolicy):
    """Two level learners (SAC, TD3, CrossQ or TQC each) and the subgoal box that links them.

    :param observation_space: Dict space with ``observation`` and ``desired_goal`` Boxes
    :param action_space: the env's Box action space (the low level's)
    :param lr_schedule: critic learning-rate schedule (SB3 convention; the levels' rates come in ``config``)
    :param config: the hierarchy's settings (``config.HierarchyConfig``: each level's kind and settings, whose
        ``learner_kwargs``' ``n_critics`` overrides the policy's), which make the levels' specs (``LevelSpec``)
    :param common: what every level takes besides: ``gamma`` and the learning rates' starts (``actor_lr``, ``critic_lr``)
    :param subgoal_indices: dimensions of ``observation[subgoal_key]`` that form the subgoal space
    :param subgoal_low: lower bounds of the (relative) subgoal box
    :param subgoal_high: upper bounds of the subgoal box
    :param net_arch: hidden layers of every actor and critic, unless overridden per level: a list, or SB3's
        ``dict(pi=[...], qf=[...])`` (actors get ``pi``, critics ``qf``)
    :param high_net_arch: hidden layers of the high level's networks (a list or a ``pi``/``qf`` dict)
    :param low_net_arch: hidden layers of the low level's networks (a list or a ``pi``/``qf`` dict)
    :param activation_fn: activation of the hidden layers
    :param n_critics: number of Q-networks per level (min over them is the target)
    :param low_zero_dims: observation dimensions zeroed in the low level's input (its actor and critic),
        e.g. x, y as HIRO's official code does (its ``ZERO_OBS``); empty: the low level sees everything
    :param subgoal_key: ``"observation"`` or ``"achieved_goal"``: the key ``subgoal_indices`` index into; with
        ``"achieved_goal"`` the high level also reads ``achieved_goal`` (its state is ``[observation, achieved_goal]``)
    :param subgoal_freq: the high level's decision period c, for ``predict``

    The constructor builds both levels (from their ``LevelSpec``, made by ``config.level_spec``) and registers
    the subgoal box and the low level's input mask as buffers, so they move with ``.to(device)``.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        config: HierarchyConfig,
        common: dict[str, Any],
        subgoal_indices: Sequence[int],
        subgoal_low: Sequence[float],
        subgoal_high: Sequence[float],
        net_arch: NetArch = DEFAULT_NET_ARCH,
        high_net_arch: NetArch | None = None,
        low_net_arch: NetArch | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        low_zero_dims: Sequence[int] = (),
        subgoal_key: str = "observation",
        subgoal_freq: int = 10,
    ) -> None:
        _check_action_space(action_space)
        super().__init__(observation_space, action_space, squash_output=True)
        #: the subgoal space; the tensors ``subgoal_indices``, ``subgoal_low`` and ``subgoal_high`` are its device copy
        self.subgoal_box = SubgoalBox(subgoal_key, subgoal_indices, subgoal_low, subgoal_high)
        self.subgoal_freq = int(subgoal_freq)
        obs_dim = observation_space["observation"].shape[0]
        goal_dim = observation_space["desired_goal"].shape[0]
        self.obs_dim, self.goal_dim = obs_dim, goal_dim
        # the high level's state: the observation, and the achieved goal where the subgoal dims live there
        self.extra_dim = observation_space["achieved_goal"].shape[0] if subgoal_key == "achieved_goal" else 0
        self.state_dim = obs_dim + self.extra_dim
        k = self.subgoal_box.dim
        self.config, self.common = config, common
        self.net_arch = _copy_arch(net_arch)
        self.high_net_arch = None if high_net_arch is None else _copy_arch(high_net_arch, "high_net_arch")
        self.low_net_arch = None if low_net_arch is None else _copy_arch(low_net_arch, "low_net_arch")
        self.activation_fn = check_activation_fn(activation_fn, "policy_kwargs' activation_fn")
        self.n_critics = n_critics
        self.low_zero_dims = [int(i) for i in low_zero_dims]
        bad = [i for i in self.low_zero_dims if not 0 <= i < obs_dim]
        if bad:
            raise ValueError(f"low_zero_dims {bad} out of range for an observation of {obs_dim} dims")

        self.register_buffer("subgoal_indices", th.as_tensor(self.subgoal_box.indices, dtype=th.long))
        # the subgoal dims as indices into the high level's state rows (what the high-level buffer stores)
        offset = obs_dim if self.extra_dim else 0
        self.register_buffer("state_subgoal_indices", self.subgoal_indices + offset, persistent=False)
        self.register_buffer("subgoal_low", th.as_tensor(self.subgoal_box.low))
        self.register_buffer("subgoal_high", th.as_tensor(self.subgoal_box.high))
        # 1 where the low level sees the observation, 0 on ``low_zero_dims``; None when it sees everything
        mask = None
        if self.low_zero_dims:
            mask = th.ones(obs_dim)
            mask[self.low_zero_dims] = 0.0
        self.register_buffer("low_obs_mask", mask)
        act_low = th.as_tensor(action_space.low, dtype=th.float32)
        act_high = th.as_tensor(action_space.high, dtype=th.float32)

        self.act_low_np = action_space.low.astype(np.float32)
        self.act_high_np = action_space.high.astype(np.float32)

        # what each level reads and emits: the high level [state, desired_goal] -> subgoal, the low level
        # [observation, subgoal] -> action (half-ranges in the level's own units)
        sizes = {
            "high": dict(
                obs_dim=self.state_dim + goal_dim, action_dim=k, half_range=(self.subgoal_high - self.subgoal_low) / 2
            ),
            "low": dict(obs_dim=obs_dim + k, action_dim=action_space.shape[0], half_range=(act_high - act_low) / 2),
        }
        specs = {}
        shared = {**common, "activation_fn": activation_fn, "n_critics": n_critics}
        for level, level_arch in (("high", self.high_net_arch), ("low", self.low_net_arch)):
            name, arch = ("net_arch", self.net_arch) if level_arch is None else (f"{level}_net_arch", level_arch)
            layers = split_net_arch(arch, name)
            specs[level] = config.level_spec(level, sizes[level], shared, layers, name, isinstance(arch, dict))
        self.high: LevelLearner = make_learner(specs["high"])
        self.low: LevelLearner = make_learner(specs["low"])

    # -- scaling between the subgoal box and the high level's [-1, 1] actions ----------------
    def subgoal_from_scaled(self, scaled: th.Tensor) -> th.Tensor:
        return self.subgoal_low + (scaled + 1.0) * 0.5 * (self.subgoal_high - self.subgoal_low)

    def subgoal_to_scaled(self, subgoal: th.Tensor) -> th.Tensor:
        return (2.0 * (subgoal - self.subgoal_low) / (self.subgoal_high - self.subgoal_low) - 1.0).clamp(-1.0, 1.0)

    @staticmethod
    def high_input(obs: th.Tensor, goal: th.Tensor) -> th.Tensor:
        return th.cat([obs, goal], dim=-1)

    @property
    def subgoal_bounds(self) -> tuple[th.Tensor, th.Tensor]:
        """The subgoal box ``(low, high)`` as tensors on this policy's device."""
        return self.subgoal_low, self.subgoal_high

    @property
    def low_layout(self) -> LowInputLayout:
        """The low level's input layout, on this policy's device."""
        return LowInputLayout(self.state_subgoal_indices, self.obs_dim, self.low_obs_mask)

    def low_input(self, obs: th.Tensor, subgoal: th.Tensor) -> th.Tensor:
        """The low level's input ``[observation, subgoal]``, with ``low_zero_dims`` of the observation zeroed."""
        return self.low_layout.join(obs, subgoal)

    def low_input_rows(self, obs: np.ndarray, subgoal: np.ndarray) -> np.ndarray:
        """``low_input`` on numpy rows (the rollout's, float32)."""
        with th.no_grad():
            rows = self.low_input(th.as_tensor(obs, device=self.device), th.as_tensor(subgoal, device=self.device))
        return rows.cpu().numpy()

    def choose_subgoal(self, state: th.Tensor, goal: th.Tensor, deterministic: bool) -> th.Tensor:
        """A new subgoal in absolute units from the high level (``state``: see ``state_rows``)."""
        return self.subgoal_from_scaled(self.high.act(self.high_input(state, goal), deterministic))

    def state_rows(self, observation: np.ndarray | th.Tensor, achieved_goal: np.ndarray | th.Tensor | None):
        """The high level's state rows: ``observation``, or ``[observation, achieved_goal]`` with
        ``subgoal_key="achieved_goal"`` (numpy or torch, any leading shape, in the observation's dtype)."""
        if not self.extra_dim:
            return observation
        if isinstance(observation, th.Tensor):
            return th.cat([observation, achieved_goal.to(observation.dtype)], dim=-1)
        return np.concatenate([observation, np.asarray(achieved_goal, dtype=observation.dtype)], axis=-1)

    def unscale_actions(self, scaled: np.ndarray) -> np.ndarray:
        """Scaled low-level actions -> env actions, clipped to the action box (float32 throughout). SB3's
        ``unscale_action`` is not used: it computes in the Box's dtype (float64 for some envs) and does not clip
        the rounding overshoot at the box's edges."""
        actions = self.act_low_np + (scaled + 1.0) * 0.5 * (self.act_high_np - self.act_low_np)
        return np.clip(actions, self.act_low_np, self.act_high_np)

    def set_training_mode(self, mode: bool) -> None:
        """``train(mode)`` on this policy and every submodule, each flag set directly.

        SB3 switches the mode twice per env step (``train``, then ``collect_rollouts``), and
        ``nn.Module.train`` recursing through ``nn.Module.__setattr__`` costs ~115 us a switch on this
        policy's ~50 modules (37 us this way). The result is the same; a submodule that overrides
        ``train`` still has its own ``train(mode)`` called.
        """
        for module in self.modules():
            if type(module).train is nn.Module.train:
                object.__setattr__(module, "training", mode)
            else:
                module.train(mode)

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: HierarchyState | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, HierarchyState]:
        """Env action(s) for ``observation``, carrying the subgoal state between calls (the recurrent
        ``predict`` of sb3-contrib's policies: the algorithm's ``predict`` calls this).

        ``state`` is the ``HierarchyState`` per env returned by the previous call (``None`` at the start);
        where ``episode_start`` is true a new subgoal is chosen, and every ``subgoal_freq`` steps after that.
        SB3's ``evaluate_policy`` and ``EvalCallback`` feed both back automatically.
        """
        rows, goal, vectorized = self._observation_rows(observation)
        obs, n, k = rows["observation"], len(goal), self.subgoal_box.dim
        if state is None:
            subgoal, count, prev = np.zeros((n, k), np.float32), np.zeros(n, np.int64), np.zeros((n, k), np.float32)
        else:
            subgoal, count, prev = (np.array(x) for x in state)
            if subgoal.shape != (n, k):
                raise ValueError(f"state subgoal has shape {subgoal.shape}, expected {(n, k)}")
        if episode_start is not None:
            count[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0
        current = self.subgoal_box.values(rows)
        decide = count % self.subgoal_freq == 0
        subgoal = np.where(decide[:, None], subgoal, subgoal_transition(prev, subgoal, current)).astype(np.float32)
        if decide.any():
            achieved = rows.get("achieved_goal")
            subgoal[decide] = HighLevelPolicy(self).predict(
                obs[decide], goal[decide], None if achieved is None else achieved[decide], deterministic
            )
        actions = LowLevelPolicy(self).predict(obs, subgoal, deterministic)
        if not vectorized:
            actions = actions[0]
        return actions, HierarchyState(subgoal, count + 1, current)

    def _observation_rows(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray, bool]:
        """``predict``'s input as float32 rows: the ``observation`` (and subgoal key) entries, the desired goals,
        and whether the input was batched; wrong keys, shapes or row counts are refused."""
        keys = dict.fromkeys(("observation", "desired_goal", self.subgoal_box.key))
        if not isinstance(observation, dict) or any(key not in observation for key in keys):
            raise ValueError(f"predict needs a dict observation with the keys {list(keys)}")
        space = self.observation_space
        rows, vectorized = {}, False
        for key in keys:
            rows[key], batched = as_rows(f"observation[{key!r}]", observation[key], space[key].shape[0])
            vectorized = vectorized or (key == "observation" and batched)
        goal = rows.pop("desired_goal")
        if any(len(r) != len(goal) for r in rows.values()):
            raise ValueError(
                f"the observation's entries have different numbers of rows: {[len(r) for r in (goal, *rows.values())]}"
            )
        return rows, goal, vectorized

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        """Stateless one-step action: a fresh subgoal, then the low level's scaled action.

        ``predict`` carries the subgoal between decisions; this is SB3's stateless policy API.
        """
        obs = observation["observation"].float()
        state = self.state_rows(obs, observation.get("achieved_goal"))
        subgoal = self.choose_subgoal(state, observation["desired_goal"].float(), deterministic)
        return self.low.act(self.low_input(obs, subgoal), deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return dict(
            observation_space=self.observation_space,
            action_space=self.action_space,
            config=self.config,
            common=self.common,
            subgoal_indices=self.subgoal_box.indices.tolist(),
            subgoal_low=self.subgoal_box.low.tolist(),
            subgoal_high=self.subgoal_box.high.tolist(),
            net_arch=self.net_arch,
            high_net_arch=self.high_net_arch,
            low_net_arch=self.low_net_arch,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            low_zero_dims=self.low_zero_dims,
            subgoal_key=self.subgoal_box.key,
            subgoal_freq=self.subgoal_freq,
            lr_schedule=self._dummy_schedule,
        )


class HighLevelPolicy:
    """The high level alone: ``predict(observation, goal) -> subgoal``, numpy in and out.

    The subgoal is relative to the current values of the subgoal dims (``model.subgoal_values(obs)``; their
    target is ``subgoal_values + subgoal``), in the env's units. Inputs are one row (``(d,)``) or a batch
    (``(n, d)``); the result has the same leading shape.
    """

    def __init__(self, policy: GoalMlpPolicy) -> None:
        self.policy = policy

    def predict(self, observation: Any, goal: Any, achieved_goal: Any = None, deterministic: bool = True) -> np.ndarray:
        """Subgoal(s) for ``observation`` (its ``observation`` entry) and ``goal`` (``desired_goal``);
        ``achieved_goal`` is needed with ``subgoal_key="achieved_goal"``, and warned about otherwise (it is unread)."""
        p = self.policy
        _refuse_obs_dict(
            "high_policy.predict",
            dict(observation=observation, goal=goal, achieved_goal=achieved_goal),
            "obs['observation'] and obs['desired_goal']" + (", achieved_goal=obs['achieved_goal']" if p.extra_dim else ""),
        )
        if not p.extra_dim and achieved_goal is not None:  # warned, not refused: a loop may pass every entry
            warnings.warn(
                f"high_policy.predict got achieved_goal, which is read only with subgoal_key='achieved_goal'; this "
                f"model's subgoal_key is {p.subgoal_box.key!r} (its high level reads observation and goal): it is unused",
                UserWarning,
                stacklevel=2,
            )
        obs, batched = as_rows("observation", observation, p.obs_dim)
        goals, _ = as_rows("goal", goal, p.goal_dim)
        if len(goals) != len(obs):
            raise ValueError(f"goal has {len(goals)} rows but observation has {len(obs)}")
        if p.extra_dim:
            if achieved_goal is None:
                raise ValueError(
                    "this model's subgoals live in 'achieved_goal' (subgoal_key='achieved_goal'): pass achieved_goal"
                )
            achieved, _ = as_rows("achieved_goal", achieved_goal, p.extra_dim)
            obs = p.state_rows(obs, achieved)
        p.set_training_mode(False)
        with th.no_grad():
            state = th.as_tensor(obs, device=p.device)
            subgoal = p.choose_subgoal(state, th.as_tensor(goals, device=p.device), deterministic).cpu().numpy()
        return subgoal if batched else subgoal[0]


class LowLevelPolicy:
    """The low level alone: ``predict(observation, subgoal) -> env action``, numpy in and out.

    ``subgoal`` is relative to the current values of the subgoal dims, in env units (as the high level
    emits it and as ``model.predict`` carries it); the action is in the env's action box.
    """

    def __init__(self, policy: GoalMlpPolicy) -> None:
        self.policy = policy

    def predict(self, observation: Any, subgoal: Any, deterministic: bool = True) -> np.ndarray:
        """Env action(s) for ``observation`` (its ``observation`` entry) and ``subgoal``."""
        p = self.policy
        _refuse_obs_dict(
            "low_policy.predict", dict(observation=observation, subgoal=subgoal), "obs['observation'] and the subgoal"
        )
        obs, batched = as_rows("observation", observation, p.obs_dim)
        subgoals, _ = as_rows("subgoal", subgoal, p.subgoal_box.dim)
        if len(subgoals) != len(obs):
            raise ValueError(f"subgoal has {len(subgoals)} rows but observation has {len(obs)}")
        p.set_training_mode(False)
        with th.no_grad():
            x = p.low_input(th.as_tensor(obs, device=p.device), th.as_tensor(subgoals, device=p.device))
            actions = p.unscale_actions(p.low.act(x, deterministic).cpu().numpy())
        return actions if batched else actions[0]


MultiInputPolicy = GoalMlpPolicy
