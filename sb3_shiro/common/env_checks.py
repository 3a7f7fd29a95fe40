"""Checks of the observations an env returns: a wrong shape is refused with the env's name, the key and
the shape its observation space expects, instead of a numpy broadcast error deep inside a VecEnv."""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv


def find_env_id(env: str, known: Sequence[str] = ()) -> None:
    """Refuse an env id ``gym.make`` would not find, the message saying why: ``module:Id``, gym.make's form for a
    user's env, imports the module first (it registers the id: ``ImportError`` where it cannot be imported); an id
    none registers is a ``ValueError`` that lists ``known`` as choices."""
    module, _, name = env.rpartition(":")
    if module:
        try:
            importlib.import_module(module)
        except Exception as err:  # not there, or failing on import: the user's package either way
            raise ImportError(
                f"the module {module!r} cannot be imported ({type(err).__name__}: {err}); a module:Id env needs a "
                "module on the Python path (PYTHONPATH) that registers Id"
            ) from None
    if name not in known and name not in gym.registry:
        registers = f" (importing {module!r} registers no {name!r})" if module else ""
        choices = f"one of {list(known)} or " if known else ""
        raise ValueError(
            f"unknown env {env!r}{registers}; choose {choices}a registered Gymnasium id (e.g. gymnasium-robotics' "
            "PointMaze_UMaze-v3, AntMaze_UMaze-v5, or module:Id for a module that registers Id)"
        )


def env_name(env: gym.Env | VecEnv) -> str:
    """The env's id (``spec.id``), else its class name; for a VecEnv, that of its first env."""
    try:
        spec = env.get_attr("spec", [0])[0] if isinstance(env, VecEnv) else env.spec
    except (AttributeError, IndexError):
        spec = None
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    return type(env.unwrapped).__name__ if isinstance(env, gym.Env) else type(env).__name__


def space_misfit(model_space: spaces.Space, env_space: spaces.Space, bounds: bool = False) -> str | None:
    """None where an env's space fits the one a model was built for: the model's keys with their shapes (a flat model
    on flattened Dict observations: as many numbers), and with ``bounds`` the same Box limits; else what each is."""
    if isinstance(model_space, spaces.Dict):
        fits = isinstance(env_space, spaces.Dict) and all(
            key in env_space.spaces and env_space[key].shape == sub.shape for key, sub in model_space.spaces.items()
        )
    elif isinstance(env_space, spaces.Dict):
        fits = spaces.flatdim(env_space) == spaces.flatdim(model_space)
    else:
        fits = env_space.shape == model_space.shape
    if fits and bounds:
        fits = (
            isinstance(env_space, spaces.Box)
            and np.allclose(env_space.low, model_space.low)
            and np.allclose(env_space.high, model_space.high)
        )
    return None if fits else f"{env_space}, the model's {model_space}"


def _expected_shapes(space: spaces.Space) -> dict[str | None, tuple[int, ...]]:
    if isinstance(space, spaces.Dict):
        return {key: sub.shape for key, sub in space.spaces.items() if sub.shape is not None}
    return {None: space.shape} if space.shape is not None else {}


def _shape_error(name: str, key: str | None, got: Any, expected: tuple[int, ...], where: str) -> ValueError:
    field = "the observation" if key is None else f"observation[{key!r}]"
    return ValueError(
        f"{name} returned {field} of shape {got} from {where}, but its observation space expects shape {expected}"
    )


def check_observation(
    obs: Any, shapes: dict[str | None, tuple[int, ...]], name: str, where: str, n_envs: int | None = None
) -> None:
    """ValueError naming the env, key and expected shape where ``obs`` does not match ``shapes``
    (``n_envs``: a VecEnv's batch, one leading row per env)."""
    lead = () if n_envs is None else (n_envs,)
    for key, shape in shapes.items():
        if key is not None and key not in obs:
            raise ValueError(f"{name} returned an observation without the key {key!r} from {where} (keys: {list(obs)})")
        got = np.shape(obs if key is None else obs[key])
        if got != (*lead, *shape):
            raise _shape_error(name, key, got[len(lead) :] if got[: len(lead)] == lead else got, shape, where)


def check_vec_observation(obs: Any, space: spaces.Space, env: VecEnv) -> None:
    """The VecEnv ``env``'s batch ``obs`` has one row of the space's shape per env (checked every step:
    a VecEnv that stacks its envs' observations passes wrong shapes on)."""
    for key, shape in _expected_shapes(space).items():
        got = np.shape(obs if key is None else obs.get(key))
        if got != (env.num_envs, *shape):
            check_observation(obs, {key: shape}, env_name(env), "step()", env.num_envs)


class ObservationShapeCheck(gym.Wrapper):
    """Refuse an observation (from ``reset`` or ``step``) whose arrays do not have the observation space's
    shapes, with a ValueError naming the env, the key and the expected shape. It changes nothing else."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._shapes = _expected_shapes(env.observation_space)
        self._name = env_name(env)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        check_observation(obs, self._shapes, self._name, "reset()")
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        check_observation(obs, self._shapes, self._name, "step()")
        return obs, reward, terminated, truncated, info
