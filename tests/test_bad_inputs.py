"""Bad input to the Python API is refused with an error that names the option and what was given: subgoal limits
that are no flat list of numbers or that overflow float32, the whole observation dict passed to a level policy,
an ``achieved_goal`` that would go unread (warned about), ``net_arch`` / ``activation_fn`` of the wrong form, and action spaces
that are no 1-D Box. Valid inputs of the same options keep working."""

from __future__ import annotations

import functools
import re

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from toy_env import OpenPlaneGoalEnv

from sb3_shiro.hsac import HierarchicalSAC

th.set_num_threads(1)

TOY_KW = dict(subgoal_indices=[0, 1], subgoal_limits=[5, 5], buffer_size=100, policy_kwargs=dict(net_arch=[8]))


def model(env: OpenPlaneGoalEnv | None = None, **kw) -> HierarchicalSAC:
    return HierarchicalSAC("GoalMlp", OpenPlaneGoalEnv() if env is None else env, **{**TOY_KW, **kw})


class ActionShapeEnv(OpenPlaneGoalEnv):
    """The toy env with an action Box of another shape."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        super().__init__()
        self.action_space = spaces.Box(-1.0, 1.0, shape, np.float32)


# ------------------------------------------------------------------------------------------------
# subgoal_limits
@pytest.mark.parametrize(
    "limits, shown",
    [
        (["a", "b"], "['a', 'b']"),
        ([[5, 5]], "[[5, 5]]"),
        ([True, True], "[True, True]"),
        ([5, None], "[None]"),
        ("55", "'55'"),
        (np.array([[5.0, 5.0]]), "shape (1, 2)"),
        (np.array([True, True]), "dtype bool"),
        ({0: 5, 1: 5}, "{0: 5, 1: 5}"),
    ],
)
def test_limits_that_are_no_flat_list_of_numbers_are_refused(limits, shown):
    with pytest.raises(ValueError, match=r"^subgoal_limits must be a (number or a )?flat list of numbers") as error:
        model(subgoal_limits=limits)
    assert shown in str(error.value)


@pytest.mark.parametrize("limits", [[1e40, 1e40], [3e38, 3e38], [5, 1e-50]])
def test_limits_that_overflow_or_vanish_in_float32_are_refused(limits):
    """1e40 is inf in float32, 3e38 fits but its box's width 6e38 does not, 1e-50 rounds to 0: each would
    fail deep inside learn (a numpy range error, an inf half-range) or blame the env's observation."""
    with pytest.raises(ValueError, match=r"subgoal limits from subgoal_limits do not fit float32.*high=\[") as error:
        model(subgoal_limits=limits)
    assert repr(float(limits[-1])) in str(error.value)


@pytest.mark.parametrize(
    "limits",
    [[5, 5], (5, 5.0), np.array([5, 5]), np.array([5.0, 5.0], np.float32), [np.float64(5), np.int64(5)], [1.7e38] * 2],
)
def test_valid_limits_are_taken_as_floats(limits):
    assert model(subgoal_limits=limits).subgoal_high == [float(v) for v in limits]


def test_one_number_is_the_limit_of_one_subgoal_dim():
    assert model(subgoal_indices=[0], subgoal_limits=5).subgoal_high == [5.0]
    with pytest.raises(ValueError, match="subgoal limits from subgoal_limits have 1 entries but subgoal_indices has 2"):
        model(subgoal_limits=5)


# ------------------------------------------------------------------------------------------------
# 2-3. the level policies
def test_level_policies_refuse_the_whole_observation_dict():
    m = model()
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    with pytest.raises(ValueError, match=re.escape("low_policy.predict takes arrays, not the observation dict")) as e:
        m.low_policy.predict(obs, np.zeros(2))
    assert "pass obs['observation']" in str(e.value)
    with pytest.raises(ValueError, match=re.escape("high_policy.predict takes arrays, not the observation dict")) as e:
        m.high_policy.predict(obs, obs["desired_goal"])
    assert "observation is a dict" in str(e.value) and "pass obs['observation'] and obs['desired_goal']" in str(e.value)
    with pytest.raises(ValueError, match="goal is a dict"):
        m.high_policy.predict(obs["observation"], obs)
    assert m.low_policy.predict(obs["observation"], np.zeros(2)).shape == (2,)


def test_level_policy_inputs_that_are_no_arrays_are_named():
    m = model()
    with pytest.raises(ValueError, match=r"^observation must be an array of numbers, \(3,\) or \(n_envs, 3\)"):
        m.low_policy.predict([[1, 2, 3], [1, 2]], np.zeros(2))


def test_achieved_goal_is_warned_about_where_the_subgoals_are_observation_dims():
    """Unread there: warned about (a loop may pass every entry of the observation), and the subgoal is the same."""
    m = model()
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    without = m.high_policy.predict(obs["observation"], obs["desired_goal"])
    with pytest.warns(UserWarning, match=r"got achieved_goal, which is read only with subgoal_key='achieved_goal'.*unused"):
        given = m.high_policy.predict(obs["observation"], obs["desired_goal"], achieved_goal=obs["achieved_goal"])
    np.testing.assert_array_equal(given, without)


def test_achieved_goal_is_needed_where_the_subgoals_live_there():
    m = model(subgoal_key="achieved_goal")
    obs, _ = OpenPlaneGoalEnv().reset(seed=0)
    with pytest.raises(ValueError, match=r"subgoal_key='achieved_goal'\): pass achieved_goal"):
        m.high_policy.predict(obs["observation"], obs["desired_goal"])
    with pytest.raises(ValueError, match=re.escape("pass obs['observation'] and obs['desired_goal'], achieved_goal=")):
        m.high_policy.predict(obs, obs["desired_goal"], achieved_goal=obs["achieved_goal"])
    subgoal = m.high_policy.predict(obs["observation"], obs["desired_goal"], achieved_goal=obs["achieved_goal"])
    assert subgoal.shape == (2,)


# ------------------------------------------------------------------------------------------------
# policy_kwargs
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(net_arch=8),
            r"^net_arch must be a list of positive layer widths or dict\(pi=\[\.\.\.\], qf=\[\.\.\.\]\).*got 8$",
        ),
        (dict(net_arch="64"), r"^net_arch must be a list of positive layer widths.*got '64'$"),
        (dict(net_arch=[True]), r"^net_arch must be a list of positive layer widths.*got \[True\]$"),
        (dict(net_arch=None), r"^net_arch must be a list of positive layer widths.*got None$"),
        (dict(net_arch=dict(pi=8, qf=[8])), r"^net_arch\['pi'\] must be a list of positive layer widths.*got 8$"),
        (dict(net_arch=[8], high_net_arch=8), r"^high_net_arch must be a list of positive layer widths.*got 8$"),
        (dict(net_arch=[8], low_net_arch="ab"), r"^low_net_arch must be a list of positive layer widths.*got 'ab'$"),
    ],
)
def test_net_arch_of_the_wrong_form_is_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        model(policy_kwargs=kwargs)


@pytest.mark.parametrize(
    "activation, shown",
    [("relu", "'relu'"), (th.nn.functional.relu, "function relu"), (th.nn.ReLU(), "(a class, not an instance)")],
)
def test_activation_fn_that_is_no_module_class_is_named(activation, shown):
    with pytest.raises(
        ValueError, match=r"^policy_kwargs' activation_fn must be a torch.nn.Module class such as torch.nn.ReLU"
    ) as error:
        model(policy_kwargs=dict(net_arch=[8], activation_fn=activation))
    assert shown in str(error.value)


def test_valid_net_arch_and_activation_forms_are_taken():
    m = model(policy_kwargs=dict(net_arch=(8,), low_net_arch=np.array([6]), activation_fn=th.nn.Tanh))
    assert m.policy.net_arch == [8] and m.policy.low_net_arch == [6] and m.policy.activation_fn is th.nn.Tanh
    leaky = functools.partial(th.nn.LeakyReLU, 0.2)
    m = model(policy_kwargs=dict(net_arch=dict(pi=[8], qf=[4]), activation_fn=leaky))
    assert m.policy.net_arch == {"pi": [8], "qf": [4]}
    assert any(isinstance(x, th.nn.LeakyReLU) for x in m.policy.low.actor.modules())


# ------------------------------------------------------------------------------------------------
# the action space
@pytest.mark.parametrize("shape", [(2, 1), (2, 3), ()])
def test_action_space_that_is_no_1d_box_is_refused(shape):
    with pytest.raises(ValueError, match=re.escape("HierarchicalSAC needs a 1-D Box action space, got Box(")) as error:
        model(ActionShapeEnv(shape))
    assert f"(shape {shape})" in str(error.value)
