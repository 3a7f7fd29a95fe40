"""A model and a checkpoint written at commit 2e851ea (before the settings refactor moved them into ``hsac.config``) still
load and resume: the files and the script that made them are in ``tests/data/base_2e851ea``."""

from __future__ import annotations

import os
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import sb3_shiro  # noqa: F401  (registers the envs)
from sb3_shiro import HierarchicalSAC
from sb3_shiro.checkpoints import load_checkpoint

DATA = os.path.join(os.path.dirname(__file__), "data", "base_2e851ea")
CHECKPOINT_STEP, TOTAL_STEPS = 200, 400  # as make_files.py wrote them


@pytest.fixture(autouse=True)
def _one_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


def _make_files():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_files", os.path.join(DATA, "make_files.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_base_model_loads_predicts_and_trains_on():
    model = HierarchicalSAC.load(os.path.join(DATA, "model.zip"), env=gym.make("ShiroPointMaze-v0"))
    assert model.num_timesteps == 300 and model.variant == "shiro-hl-learned"
    assert (model.policy.high.kind, model.policy.low.kind) == ("sac", "td3")
    expected = np.load(os.path.join(DATA, "model_predictions.npz"))["actions"]
    np.testing.assert_allclose(_make_files().predictions(model), expected, atol=1e-6)
    model.learn(100, reset_num_timesteps=False)
    assert model.num_timesteps == 400


def test_base_checkpoint_resumes_as_the_uninterrupted_run(tmp_path):
    folder = shutil.copytree(os.path.join(DATA, "checkpoints", f"step_{CHECKPOINT_STEP}"), tmp_path / "step")
    model = load_checkpoint(str(folder), gym.make("ShiroPointMaze-v0"), variant="shiro-hl-learned")
    assert model.num_timesteps == CHECKPOINT_STEP
    model.learn(TOTAL_STEPS - CHECKPOINT_STEP, reset_num_timesteps=False)
    expected = np.load(os.path.join(DATA, "uninterrupted_parameters.npz"))
    params = _make_files().parameters(model)
    assert sorted(params) == sorted(expected.files)
    for name in expected.files:
        np.testing.assert_allclose(params[name], expected[name], atol=1e-5, err_msg=name)
