"""The subgoal space on its own: the box and its sampling, the checks of subgoal_indices / subgoal_limits with
their first and last legal values and every refusal's message, where the limits come from (keywords, the
env's declaration), and the warm-up watch of dims that do not look like a position."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_shiro.hsac import subgoal_space
from sb3_shiro.hsac.env_subgoals import SubgoalDeclaration
from sb3_shiro.hsac.subgoal_space import (
    SUBGOAL_KEYS,
    SubgoalBox,
    SubgoalDimensionWatch,
    check_goal_observation_space,
    check_subgoal_key,
    integer_indices,
    model_subgoal_space,
    real_limits,
    resolve_subgoal_space,
    subgoal_transition,
)


def exactly(message: str) -> str:
    """A ``pytest.raises`` pattern matching ``message`` whole."""
    return f"^{re.escape(message)}$"


# ------------------------------------------------------------------------------------------------
# the key and the box
def test_subgoal_keys_and_the_refusal_of_another():
    assert SUBGOAL_KEYS == ("observation", "achieved_goal")
    for key in (None, "observation", "achieved_goal"):
        check_subgoal_key(key)
    with pytest.raises(
        ValueError, match=exactly("subgoal_key 'desired_goal' unknown; choose one of ('observation', 'achieved_goal')")
    ):
        check_subgoal_key("desired_goal")
    with pytest.raises(ValueError, match="subgoal_key 'obs' unknown"):
        SubgoalBox("obs", [0], [-1], [1])


def test_subgoal_box_holds_flat_arrays_and_reads_its_dims():
    box = SubgoalBox("achieved_goal", [[2], [0]], [[-1.0], [-2.0]], np.array([[1.0], [2.0]]))
    assert box.key == "achieved_goal" and box.dim == 2
    assert box.indices.dtype == np.int64 and box.indices.tolist() == [2, 0]
    assert SubgoalBox("observation", np.array([1], np.int32), [0], [1]).indices.dtype == np.int64
    assert box.low.dtype == np.float32 and box.low.tolist() == [-1.0, -2.0]
    assert box.high.dtype == np.float32 and box.high.tolist() == [1.0, 2.0]
    obs = {"observation": np.zeros((2, 3)), "achieved_goal": np.array([[1, 2, 3], [4, 5, 6]], np.float64)}
    values = box.values(obs)
    assert values.tolist() == [[3, 1], [6, 4]] and values.dtype == np.float64, "the key's dtype is kept"
    assert box.values({"achieved_goal": [7.0, 8.0, 9.0]}).tolist() == [9.0, 7.0], "one observation (no env axis)"


def test_subgoal_box_sizes_must_agree():
    with pytest.raises(ValueError, match=exactly("subgoal box sizes differ: 2 indices, 1 low, 2 high bounds")):
        SubgoalBox("observation", [0, 1], [-1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=exactly("subgoal box sizes differ: 1 indices, 1 low, 3 high bounds")):
        SubgoalBox("observation", [0], [-1.0], [1.0, 1.0, 1.0])


def test_subgoal_box_samples_uniformly_from_numpys_global_generator():
    box = SubgoalBox("observation", [0, 1], [-1.0, 10.0], [1.0, 30.0])
    np.random.seed(4)
    draws = box.sample(4000)
    assert draws.shape == (4000, 2) and draws.dtype == np.float32
    assert (draws >= box.low).all() and (draws <= box.high).all()
    assert draws.mean(0).tolist() == pytest.approx([0.0, 20.0], abs=0.3)
    assert draws.std(0).tolist() == pytest.approx([2 / np.sqrt(12), 20 / np.sqrt(12)], rel=0.05)
    np.random.seed(4)
    again = box.sample(3)
    np.random.seed(4)
    assert np.array_equal(again, np.random.uniform([-1.0, 10.0], [1.0, 30.0], size=(3, 2)).astype(np.float32))
    assert box.sample(0).shape == (0, 2)


# ------------------------------------------------------------------------------------------------
# subgoal_indices and subgoal_limits as given
def test_integer_indices_take_ints_of_python_and_numpy():
    assert integer_indices([0, np.int64(2), np.int32(1)]) == [0, 2, 1]
    assert all(type(i) is int for i in integer_indices(np.array([3, 4])))
    assert integer_indices((5,)) == [5] and integer_indices([]) == []


@pytest.mark.parametrize(
    "indices, message",
    [
        ("01", "subgoal_indices must be a list of integers, got '01'"),
        (b"\x00", "subgoal_indices must be a list of integers, got b'\\x00'"),
        (3, "subgoal_indices must be a list of integers, got 3"),
        ([0, 1.0], "subgoal_indices must be integers, got [1.0] in [0, 1.0]"),
        ([True, 1, np.bool_(False)], "subgoal_indices must be integers, got [True, {F}] in [True, 1, {F}]"),
        ([0, "1", None], "subgoal_indices must be integers, got ['1', None] in [0, '1', None]"),
    ],
)
def test_integer_indices_refuse_what_is_not_an_integer(indices, message):
    message = message.replace("{F}", repr(np.bool_(False)))  # np.False_ from numpy 2 on
    with pytest.raises(ValueError, match=exactly(message)):
        integer_indices(indices)


@pytest.mark.parametrize(
    "limits, expected",
    [
        (2, [2.0]),
        (np.float32(1.5), [1.5]),
        ([1, 2.5, np.int8(3)], [1.0, 2.5, 3.0]),
        ((0.5,), [0.5]),
        ([2, 3], [2.0, 3.0]),
        (np.array([1, 2], np.uint8), [1.0, 2.0]),
        (np.array([3, 1]), [3.0, 1.0]),
        (np.array(4.0), [4.0]),  # a 0-d array: one number
        (np.array([-1.0, 7.0]), [-1.0, 7.0]),
        (th.tensor([0.25, 3.0]), [0.25, 3.0]),
    ],
)
def test_real_limits_as_float64_half_ranges(limits, expected):
    out = real_limits(limits)
    assert out.dtype == np.float64 and out.ndim == 1 and out.tolist() == expected


FLAT = "subgoal_limits must be a number or a flat list of numbers, one half-range per subgoal dim, got "


@pytest.mark.parametrize(
    "limits, message",
    [
        (
            [1, [2, 3]],
            "subgoal_limits must be a flat list of numbers, one half-range per subgoal dim, got [1, [2, 3]]: [[2, 3]] "
            "are not numbers (nested lists, bools and strings are refused, not flattened or converted)",
        ),
        (
            (True, "2"),
            "subgoal_limits must be a flat list of numbers, one half-range per subgoal dim, got (True, '2'): "
            "[True, '2'] are not numbers (nested lists, bools and strings are refused, not flattened or converted)",
        ),
        ("5", FLAT + "'5'"),
        (b"5", FLAT + "b'5'"),
        (True, FLAT + "True"),
        (None, FLAT + "None"),
        ({1: 2}, FLAT + "{1: 2}"),
        (np.array([[1.0, 2.0]]), FLAT + "an array of shape (1, 2) and dtype float64: [[1.0, 2.0]]"),
        (np.array([True]), FLAT + "an array of shape (1,) and dtype bool: [True]"),
        (np.array([1 + 2j]), FLAT + "an array of shape (1,) and dtype complex128: [(1+2j)]"),
        (np.array(["1"]), FLAT + "an array of shape (1,) and dtype <U1: ['1']"),
    ],
)
def test_real_limits_refuse_what_is_not_a_flat_list_of_numbers(limits, message):
    with pytest.raises(ValueError, match=exactly(message)):
        real_limits(limits)


# ------------------------------------------------------------------------------------------------
# resolve_subgoal_space: indices and limits from the keywords, the env's declaration, or all dims
def box(low, high) -> spaces.Box:
    return spaces.Box(np.asarray(low, np.float64), np.asarray(high, np.float64), dtype=np.float64)


OPEN = box([-np.inf] * 4, [np.inf] * 4)  # an observation space that bounds nothing
BOUNDED = box([-1.0, 0.0, -5.0, 2.0], [1.0, 0.5, 5.0, 2.0])


def test_keyword_limits_are_symmetric_half_ranges():
    assert resolve_subgoal_space("observation", OPEN, [0, 3], [2, 0.5]) == ([0, 3], [-2.0, -0.5], [2.0, 0.5])
    assert resolve_subgoal_space("observation", OPEN, [1], 4) == ([1], [-4.0], [4.0])
    # the keywords win over a declaration
    declared = box([-9.0, -9.0], [9.0, 9.0])
    assert resolve_subgoal_space("observation", OPEN, [2], [3], [0, 1], declared) == ([2], [-3.0], [3.0])


def test_the_first_and_the_last_dim_of_the_key_are_legal():
    assert resolve_subgoal_space("observation", OPEN, [0], [1])[0] == [0]
    assert resolve_subgoal_space("observation", OPEN, [3], [1])[0] == [3]
    assert resolve_subgoal_space("achieved_goal", box([0.0], [1.0]), None, [1]) == ([0], [-1.0], [1.0])


@pytest.mark.parametrize(
    "indices, message",
    [
        ([], "subgoal_indices is empty"),
        ([0, 4], "subgoal_indices [4] out of range for observation['observation'] of 4 dims"),
        ([-1, 5, 2], "subgoal_indices [-1, 5] out of range for observation['observation'] of 4 dims"),
        ([1, 2, 1], "subgoal_indices has duplicates: [1, 2, 1]"),
        ([0.0], "subgoal_indices must be integers, got [0.0] in [0.0]"),
    ],
)
def test_bad_indices_are_refused(indices, message):
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, indices, [1.0] * max(len(indices), 1))


def test_the_declaration_gives_indices_and_box():
    declared = box([-1.0, -2.0, -3.0], [1.0, 2.0, 4.0])
    assert resolve_subgoal_space("observation", OPEN, None, None, [3, 0, 1], declared) == (
        [3, 0, 1],
        [-1.0, -2.0, -3.0],
        [1.0, 2.0, 4.0],
    )
    # keyword indices within the declared ones: those rows of the declared box, in the keywords' order
    assert resolve_subgoal_space("observation", OPEN, [1, 3], None, [3, 0, 1], declared) == ([1, 3], [-3.0, -1.0], [4.0, 1.0])


def test_limits_come_back_as_floats_whatever_the_declared_box_holds():
    declared = spaces.Box(np.array([-2, -1]), np.array([3, 1]), dtype=np.int64)
    indices, low, high = resolve_subgoal_space("observation", OPEN, [1], None, [0, 1], declared)
    assert (indices, low, high) == ([1], [-1.0], [1.0]) and type(low[0]) is float and type(high[0]) is float
    declared = box([[-1.0, -2.0]], [[1.0, 2.0]])  # a 2-D declared box: its entries in order
    assert resolve_subgoal_space("observation", OPEN, [1], None, [0, 1], declared) == ([1], [-2.0], [2.0])
    _, low, high = resolve_subgoal_space("observation", OPEN, [0, 1], [2, 3])
    assert all(type(v) is float for v in low + high)


def test_declared_indices_without_a_box_still_need_limits():
    message = (
        "subgoal_limits is missing for subgoal_indices [0, 1] (the env's subgoal_indices): the env's subgoal_space; "
        "pass subgoal_limits (the half-range of each subgoal dim; on the command line --subgoal-limits), e.g. "
        "subgoal_limits=[1.0, 1.0] (about the distance the agent covers in one high-level period of c steps), "
        "--subgoal-limits 1 1"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, None, None, [0, 1])
    assert resolve_subgoal_space("observation", OPEN, None, [2, 3], [0, 1]) == ([0, 1], [-2.0, -3.0], [2.0, 3.0])


def test_missing_limits_name_the_keyword_the_flag_and_a_value_to_start_from():
    """Bounded dims: their width, to 3 digits; a dim whose width is 0 gets 1 (and no guess's note)."""
    message = (
        "subgoal_limits is missing for subgoal_indices [0, 1, 3]: the env's subgoal_space; pass subgoal_limits (the "
        "half-range of each subgoal dim; on the command line --subgoal-limits), e.g. subgoal_limits=[2.0, 0.5, 1.0], "
        "--subgoal-limits 2 0.5 1"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", BOUNDED, [0, 1, 3], None)
    wide = box([0.0, -np.inf], [123456.0, 1.0])
    message = (
        "subgoal_limits is missing for subgoal_indices [0, 1]: from the maze; pass subgoal_limits (the half-range of "
        "each subgoal dim; on the command line --subgoal-limits), e.g. subgoal_limits=[123000.0, 1.0] (about the "
        "distance the agent covers in one high-level period of c steps), --subgoal-limits 123000 1"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", wide, [0, 1], None, source="from the maze")


def test_the_hint_reads_a_float32_space_in_float64():
    """The widest finite float32 bounds have a width float32 cannot hold (6e38): the hint gives it, not 1."""
    space = spaces.Box(-3e38, 3e38, (1,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the way
        with pytest.raises(ValueError) as err:
            resolve_subgoal_space("observation", space, None, None)
    assert str(err.value).endswith("e.g. subgoal_limits=[6e+38], --subgoal-limits 6e+38")


def test_missing_limits_of_all_dims_of_the_key():
    message = (
        "subgoal_limits is missing for subgoal_indices [0, 1, 2, 3] (all dims of 'observation'): the env's "
        "subgoal_space; pass subgoal_limits (the half-range of each subgoal dim; on the command line "
        "--subgoal-limits), e.g. subgoal_limits=[2.0, 0.5, 10.0, 1.0], --subgoal-limits 2 0.5 10 1"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", BOUNDED, None, None)


def test_many_dims_are_shown_shortened():
    """12 dims are shown in full; 13 as their first 8 (indices) or first value (limits) and their count."""
    twelve = box([-1.0] * 12, [1.0] * 12)
    with pytest.raises(ValueError, match=re.escape(f"subgoal_indices {list(range(12))} (all dims of 'observation')")) as err:
        resolve_subgoal_space("observation", twelve, None, None)
    assert str(err.value).endswith(f"subgoal_limits={[2.0] * 12}, --subgoal-limits {' '.join(['2'] * 12)}")
    thirteen = box([-1.0] * 13, [3.0] + [1.0] * 12)  # widths 4, then 2
    with pytest.raises(ValueError) as err:
        resolve_subgoal_space("observation", thirteen, None, None)
    message = str(err.value)
    assert message.startswith(
        "subgoal_limits is missing for subgoal_indices [0, 1, 2, 3, 4, 5, 6, 7, ...] (13 dims) (all dims of 'observation')"
    )
    assert message.endswith(f"subgoal_limits=[4.0] * 13, --subgoal-limits 4 {' '.join(['2'] * 11)} ...")


def test_a_declaration_that_misses_keyword_indices_needs_limits():
    declared = box([-1.0, -2.0], [1.0, 2.0])
    message = (
        "subgoal_limits is missing: the env's subgoal_space covers observation dims [0, 1], not [2, 3] of "
        "subgoal_indices [3, 1, 2]; pass subgoal_limits (the half-range of each subgoal dim; on the command line "
        "--subgoal-limits), e.g. subgoal_limits=[1.0, 0.5, 10.0], --subgoal-limits 1 0.5 10"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", BOUNDED, [3, 1, 2], None, [0, 1], declared)


def test_limits_of_another_length_than_the_indices():
    message = "subgoal limits from subgoal_limits have 3 entries but subgoal_indices has 2 (subgoal_indices: [0, 1])"
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, [0, 1], [1, 2, 3])
    message = (
        "subgoal limits from subgoal_limits have 1 entries but subgoal_indices has 4 (all dims of 'observation': [0, 1, 2, 3])"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, None, [1])


@pytest.mark.parametrize(
    "limits, low, high",
    [
        ([1.0, 0.0], [-1.0, -0.0], [1.0, 0.0]),  # a width of 0
        ([1.0, -2.0], [-1.0, 2.0], [1.0, -2.0]),  # high < low
        ([np.inf, 1.0], [-np.inf, -1.0], [np.inf, 1.0]),
        ([np.nan, 1.0], [np.nan, -1.0], [np.nan, 1.0]),
    ],
)
def test_keyword_limits_must_be_finite_and_positive(limits, low, high):
    message = f"subgoal limits from subgoal_limits must be finite with high > low, got low={low} high={high}"
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, [0, 1], limits)


def test_a_declared_box_must_be_finite_with_high_above_low():
    declared = box([0.0, -1.0], [0.0, 1.0])
    message = "subgoal limits from the maze's box must be finite with high > low, got low=[0.0, -1.0] high=[0.0, 1.0]"
    with pytest.raises(ValueError, match=exactly(message)):
        resolve_subgoal_space("observation", OPEN, None, None, [0, 1], declared, source="the maze's box")
    # the smallest legal box: any positive width
    tiny = box([0.0], [1e-6])
    assert resolve_subgoal_space("observation", OPEN, None, None, [2], tiny) == ([2], [0.0], [1e-6])


FLOAT32_MAX = "3.403e+38"


@pytest.mark.parametrize(
    "limits",
    [
        [1e39],  # a bound beyond float32
        [2e38],  # bounds that fit, a width (4e38) that does not
        [1e-46],  # a width that is 0 in float32
    ],
)
def test_limits_must_fit_float32(limits):
    low, high = [-limits[0]], limits
    message = (
        "subgoal limits from subgoal_limits do not fit float32, the precision of the subgoal box: each bound and the "
        f"width high - low must be finite there (at most {FLOAT32_MAX}) and above 0, got low={low} high={high}"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the overflow of the float32 cast is part of the check, not a warning
        with pytest.raises(ValueError, match=exactly(message)):
            resolve_subgoal_space("observation", OPEN, [0], limits)


def test_the_largest_limits_float32_holds():
    assert resolve_subgoal_space("observation", OPEN, [0], [1.7e38]) == ([0], [-1.7e38], [1.7e38])
    declared = box([1.0], [1.0 + 1e-6])  # a narrow box away from 0 still has a float32 width
    assert resolve_subgoal_space("observation", OPEN, None, None, [1], declared)[0] == [1]
    narrow = box([1.0], [1.0 + 1e-9])  # one that float32 rounds to a width of 0
    with pytest.raises(ValueError, match=re.escape("from the env's subgoal_space do not fit float32")):
        resolve_subgoal_space("observation", OPEN, None, None, [1], narrow)


# ------------------------------------------------------------------------------------------------
# SubgoalDimensionWatch
HINT = "If the position lives in 'achieved_goal' (as in gymnasium-robotics' mazes), pass subgoal_key='achieved_goal'"


def test_the_watch_says_nothing_before_a_step_or_for_a_position():
    watch = SubgoalDimensionWatch(np.array([0, 1]), np.array([10.0, 10.0]))
    assert watch.report() is None and watch.matches is None
    assert watch.indices == [0, 1] and all(type(i) is int for i in watch.indices)
    watch.add(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[0.0, 0.0], [1.0, 1.0]]))
    watch.add(np.array([[-0.5, 3.0]]), np.array([[-0.5, 3.0]]))
    assert watch.low.tolist() == [-0.5, 0.0] and watch.high.tolist() == [1.0, 3.0]
    assert watch.matches.tolist() == [[True, False], [False, True]]
    assert watch.report() is None


def test_a_nearly_constant_dim_is_named():
    """A range below 1% of the box's width (100 here: a range of 1 is enough) is reported, with its dim."""
    watch = SubgoalDimensionWatch(np.array([4, 7, 2]), np.array([100.0, 100.0, 100.0]))
    watch.add(np.array([[0.0, 5.0, 2.0]]), None)
    watch.add(np.array([[1.0, 5.99, -2.0]]), None)
    assert watch.matches is None
    message = (
        "subgoal_indices [4, 7, 2] of 'observation' may not be a position: observation dims [7] stayed nearly "
        f"constant (range below 1% of the subgoal box) during the warm-up. {HINT}"
    )
    assert watch.report() == message


def test_no_dim_equal_to_the_achieved_goal_is_reported():
    """Equal within float32's tolerance on every step counts; a dim that matched once and then not does not."""
    watch = SubgoalDimensionWatch(np.array([0, 1]), np.array([1.0, 1.0]))
    watch.add(np.array([[10.0, 20.0], [11.0, 21.0]]), np.array([[10.000001, 5.0], [11.0, 7.0]]))
    assert watch.matches.tolist() == [[True, False], [False, False]] and watch.report() is None
    watch.add(np.array([[12.0, 22.0]]), np.array([[12.5, 22.5]]))  # off by 0.5: no longer the position
    assert not watch.matches.any()
    message = (
        "subgoal_indices [0, 1] of 'observation' may not be a position: no subgoal dim ever equalled a dim of "
        f"'achieved_goal' (the env's position). {HINT}"
    )
    assert watch.report() == message


def test_both_problems_are_reported_together():
    watch = SubgoalDimensionWatch(np.array([0]), np.array([2.0]))
    watch.add(np.array([[0.5], [0.5]]), np.array([[1.0, 2.0], [1.0, 2.0]]))
    message = (
        "subgoal_indices [0] of 'observation' may not be a position: observation dims [0] stayed nearly constant "
        "(range below 1% of the subgoal box) during the warm-up; no subgoal dim ever equalled a dim of 'achieved_goal' "
        f"(the env's position). {HINT}"
    )
    assert watch.report() == message
    assert SubgoalDimensionWatch.CONSTANT_SHARE == 0.01


def test_a_dim_equal_to_the_achieved_goal_only_later_is_no_match():
    """The match must hold on every step, the first included; near 0 the tolerance is absolute (1e-5)."""
    watch = SubgoalDimensionWatch(np.array([0]), np.array([1.0]))
    watch.add(np.array([[0.0]]), np.array([[0.5]]))
    watch.add(np.array([[0.0]]), np.array([[0.0]]))
    assert watch.matches.tolist() == [[False]]
    near_zero = SubgoalDimensionWatch(np.array([0]), np.array([1.0]))
    near_zero.add(np.array([[0.0], [1e-6]]), np.array([[5e-6], [-4e-6]]))
    assert near_zero.matches.tolist() == [[True]]
    near_zero.add(np.array([[0.0]]), np.array([[2e-5]]))
    assert near_zero.matches.tolist() == [[False]]


def test_the_flat_threshold_is_one_percent_in_float64_whatever_the_widths_dtype():
    """A float32 width of 0.1: 1% of it is 0.00100000001490116 in float64 (float32 would round it up to
    0.00100000004749745), so a range of 0.00100000003 is not flat."""
    watch = SubgoalDimensionWatch(np.array([0]), np.array([0.1], np.float32))
    assert watch.widths.dtype == np.float64
    watch.add(np.array([[0.0], [0.00100000003]]), None)
    assert watch.report() is None


# ------------------------------------------------------------------------------------------------
# the relabelled subgoal, the observation space and a model's subgoal space
def test_subgoal_transition_keeps_targeting_the_same_point():
    previous, subgoal, current = np.array([1.0, 2.0]), np.array([0.5, -1.0]), np.array([1.25, 0.0])
    assert subgoal_transition(previous, subgoal, current).tolist() == [0.25, 1.0]
    assert (current + subgoal_transition(previous, subgoal, current)).tolist() == (previous + subgoal).tolist()
    out = subgoal_transition(th.tensor([[1.0, 2.0]]), th.tensor([[0.5, -1.0]]), th.tensor([[1.25, 0.0]]))
    assert out.tolist() == [[0.25, 1.0]]


def goal_space(**extra) -> spaces.Dict:
    keys = {"observation": box([-1.0] * 3, [1.0] * 3), "desired_goal": box([-1.0] * 2, [1.0] * 2), **extra}
    return spaces.Dict(keys)


def test_a_goal_observation_space_is_a_dict_of_1d_boxes_with_the_keys_read():
    check_goal_observation_space(goal_space())  # no achieved_goal needed unless it holds the subgoal dims
    check_goal_observation_space(goal_space(achieved_goal=box([-1.0] * 2, [1.0] * 2)), "achieved_goal")
    flat = box([-1.0] * 3, [1.0] * 3)
    message = f"HierarchicalSAC needs a Dict observation space with 'observation' and 'desired_goal' keys, got {flat}"
    with pytest.raises(ValueError, match=exactly(message)):
        check_goal_observation_space(flat)
    no_goal = spaces.Dict({"observation": flat})
    message = "the observation space has no 'desired_goal' key (keys: ['observation'])"
    with pytest.raises(ValueError, match=exactly(message)):
        check_goal_observation_space(no_goal)
    message = "the observation space has no 'achieved_goal' key (keys: ['desired_goal', 'observation'])"
    with pytest.raises(ValueError, match=exactly(message)):
        check_goal_observation_space(goal_space(), "achieved_goal")


@pytest.mark.parametrize("key", ["observation", "desired_goal", "achieved_goal"])
@pytest.mark.parametrize("bad", [spaces.Discrete(3), spaces.Box(-1.0, 1.0, (2, 2))])
def test_each_key_read_must_be_a_1d_box(key, bad):
    space = goal_space(achieved_goal=box([-1.0] * 2, [1.0] * 2))
    space.spaces[key] = bad
    with pytest.raises(ValueError, match=exactly(f"observation[{key!r}] must be a 1-D Box, got {bad}")):
        check_goal_observation_space(space, "achieved_goal")


class DeclaringEnv:
    """A vectorised env's ``get_attr`` for the attributes given (the others missing, as SB3's VecEnv says)."""

    def __init__(self, **attrs) -> None:
        self.attrs = attrs

    def get_attr(self, name, indices):
        if name not in self.attrs:
            raise AttributeError(name)
        return [self.attrs[name]]


def missing_limits(key: str, key_space: spaces.Box, indices, source: str) -> str:
    """The missing-limits refusal of ``resolve_subgoal_space`` for that source."""
    with pytest.raises(ValueError) as err:
        resolve_subgoal_space(key, key_space, indices, None, source=source)
    return str(err.value)


def test_a_models_subgoal_space_from_its_keywords():
    space = goal_space()
    assert model_subgoal_space(None, space, 10, None, [0, 2], [2.0, 3.0]) == ("observation", [0, 2], [-2.0, -3.0], [2.0, 3.0])
    assert model_subgoal_space(None, space, 10, None, [1], [1.5], low_zero_xy=True) == ("observation", [1], [-1.5], [1.5])
    source = "the env declares no subgoal space (no subgoal_indices / subgoal_space) and none is derived for it"
    with pytest.raises(ValueError, match=exactly(missing_limits("observation", space["observation"], [0], source))):
        model_subgoal_space(None, space, 10, None, [0], None)
    with pytest.raises(
        ValueError, match=exactly("the observation space has no 'achieved_goal' key (keys: ['desired_goal', 'observation'])")
    ):
        model_subgoal_space(None, space, 10, "achieved_goal", [0], [1.0])


def test_a_models_subgoal_space_from_the_env_declaration():
    declared_box = box([-4.0, -5.0], [4.0, 5.0])
    env = DeclaringEnv(subgoal_indices=[2, 0], subgoal_space=declared_box)
    assert model_subgoal_space(env, goal_space(), 10, None, None, None) == ("observation", [2, 0], [-4.0, -5.0], [4.0, 5.0])
    # the declaration is for 'observation' dims: another key needs its own limits, and the refusal says why
    space = goal_space(achieved_goal=box([-1.0] * 2, [1.0] * 2))
    source = (
        "the env's subgoal_space is for 'observation' dims, not 'achieved_goal' ones (leave subgoal_key to the env, "
        "'observation', or give --subgoal-key observation)"
    )
    with pytest.raises(ValueError, match=exactly(missing_limits("achieved_goal", space["achieved_goal"], [1], source))):
        model_subgoal_space(env, space, 10, "achieved_goal", [1], None)
    assert model_subgoal_space(env, space, 10, "achieved_goal", [1], [2.0]) == ("achieved_goal", [1], [-2.0], [2.0])


def test_low_zero_xy_is_refused_where_the_subgoal_is_the_achieved_goal():
    space = goal_space(achieved_goal=box([-1.0] * 2, [1.0] * 2))
    message = (
        "low_zero_xy hides the subgoal's x, y in the low level's observation; with subgoal_key='achieved_goal' they "
        "are not part of that observation (it sees no x, y already)"
    )
    with pytest.raises(ValueError, match=exactly(message)):
        model_subgoal_space(None, space, 10, "achieved_goal", [0, 1], [1.0, 1.0], low_zero_xy=True)
    assert model_subgoal_space(None, space, 10, "achieved_goal", [0, 1], [1.0, 1.0])[0] == "achieved_goal"


def test_a_derived_declaration_names_its_key_and_the_keys_it_covers(monkeypatch):
    """A declaration derived for the env (a maze's) picks the key when none is given, is asked for the model's c,
    and where it does not cover the key given, the refusal lists the keys it covers."""
    asked = []
    derived = SubgoalDeclaration(
        "achieved_goal",
        {"observation": ([0, 1], box([-3.0] * 2, [3.0] * 2)), "achieved_goal": ([0, 1], box([-2.0] * 2, [2.0] * 2))},
        "the derived space",
    )
    monkeypatch.setattr(subgoal_space, "env_subgoal_declaration", lambda env, c: asked.append((env, c)) or derived)
    space = goal_space(achieved_goal=box([-1.0] * 2, [1.0] * 2))
    env = object()
    assert model_subgoal_space(env, space, 7, None, None, None) == ("achieved_goal", [0, 1], [-2.0, -2.0], [2.0, 2.0])
    assert asked == [(env, 7)]
    source = (
        "the derived space is for 'observation' and 'achieved_goal' dims, not 'desired_goal' ones (leave subgoal_key "
        "to the env, 'achieved_goal', or give --subgoal-key achieved_goal)"
    )
    with pytest.raises(ValueError, match=exactly(missing_limits("desired_goal", space["desired_goal"], None, source))):
        model_subgoal_space(env, space, 7, "desired_goal", None, None)
    assert "(all dims of 'desired_goal')" in missing_limits("desired_goal", space["desired_goal"], None, source)
