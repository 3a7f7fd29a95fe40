"""How the files beside this script were made: at commit 2e851ea, before the settings moved into ``hsac.config``,
so that ``tests/test_base_files.py`` checks that a model and a checkpoint of that commit still load and
resume. Run from a checkout of that commit (``git archive 2e851ea | tar -x -C DIR``):

    PYTHONPATH=DIR OMP_NUM_THREADS=1 python tests/data/base_2e851ea/make_files.py tests/data/base_2e851ea
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_shiro
from sb3_shiro import HierarchicalSAC
from sb3_shiro.checkpoints import HierarchyCheckpointCallback

#: the model's settings (the rest: HierarchicalSAC's defaults, variant shiro-hl-learned: SAC high, TD3 low)
SETTINGS = dict(seed=0, learning_starts=100, batch_size=32, buffer_size=2000, policy_kwargs=dict(net_arch=[8, 8]))
#: the checkpointed run: a checkpoint at step 200 (an episode end: the point maze's episodes are 100 steps), then on
CHECKPOINT_STEP, TOTAL_STEPS = 200, 400


def predictions(model: HierarchicalSAC) -> np.ndarray:
    """The deterministic actions of 30 steps on two seeded envs."""
    env = make_vec_env("ShiroPointMaze-v0", n_envs=2, seed=11)
    obs, state, starts, actions = env.reset(), None, np.ones(2, dtype=bool), []
    for _ in range(30):
        action, state = model.predict(obs, state, episode_start=starts, deterministic=True)
        actions.append(action)
        obs, _, starts, _ = env.step(action)
    return np.stack(actions)


def parameters(model: HierarchicalSAC) -> dict[str, np.ndarray]:
    """Every tensor of the policy's state dict, as numpy arrays."""
    return {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor)}


def main(out: str) -> None:
    th.set_num_threads(1)
    print(f"sb3_shiro from {os.path.dirname(sb3_shiro.__file__)}")
    model = HierarchicalSAC("GoalMlp", "ShiroPointMaze-v0", **SETTINGS)
    model.learn(300)
    model.save(os.path.join(out, "model.zip"))
    np.savez(os.path.join(out, "model_predictions.npz"), actions=predictions(model))

    model = HierarchicalSAC("GoalMlp", "ShiroPointMaze-v0", **SETTINGS)
    callback = HierarchyCheckpointCallback(CHECKPOINT_STEP, os.path.join(out, "checkpoints"), keep_last=1)
    model.learn(TOTAL_STEPS, callback=callback)
    print(f"checkpoints: {callback.saved}")
    np.savez(os.path.join(out, "uninterrupted_parameters.npz"), **parameters(model))


if __name__ == "__main__":
    main(sys.argv[1])
