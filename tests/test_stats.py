"""sb3_shiro.stats: time to a threshold as censored data, Kaplan-Meier medians, the median ratio, aggregates."""

import numpy as np
import pytest

from sb3_shiro.stats import (
    TimeToEvent,
    first_reach,
    iqm,
    kaplan_meier,
    km_median,
    logrank_pvalue,
    median_ratio,
    probability_of_improvement,
)


def events(observed=(), censored=()):
    return [TimeToEvent(t, True) for t in observed] + [TimeToEvent(t, False) for t in censored]


def test_first_reach_finds_the_first_step_at_the_threshold_and_censors_at_the_last():
    steps, values = [50, 100, 150], [0.0, 0.5, 1.0]
    assert first_reach(steps, values, 0.5) == TimeToEvent(100.0, True)
    assert first_reach(steps, values, 0.5, strict=True) == TimeToEvent(150.0, True)
    assert first_reach(steps, values, 0.0, strict=True) == TimeToEvent(100.0, True)
    assert first_reach(steps, [0.0, 0.2, 0.3], 0.9) == TimeToEvent(150.0, False)


@pytest.mark.parametrize(
    "steps, values, match",
    [
        ([50, 100], [0.0], "equal"),
        ([100, 50], [0.0, 1.0], "increasing"),
        ([50, 100], [0.0, np.nan], "NaN"),
        ([], [], "non-empty"),
    ],
)
def test_first_reach_refuses_bad_input(steps, values, match):
    with pytest.raises(ValueError, match=match):
        first_reach(steps, values, 0.5)


def test_kaplan_meier_matches_the_product_limit_by_hand():
    # 6 runs: reached at 1, 2, 2, 3; censored at 2.5 and 4.  S(1) = 5/6, S(2) = 5/6 * 3/5, S(3) = 0.5 * 1/2
    times, survival = kaplan_meier(events([1, 2, 2, 3], [2.5, 4]))
    at = dict(zip(times, survival))
    assert at[1] == pytest.approx(5 / 6) and at[2] == pytest.approx(0.5) and at[3] == pytest.approx(0.25)
    assert km_median(events([1, 2, 2, 3], [2.5, 4])) == 2


def test_km_median_agrees_with_scipys_estimate_on_random_censored_samples():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        times = rng.choice([50.0, 100.0, 150.0, 200.0], size=n)
        observed = rng.random(n) < 0.6
        sample = [TimeToEvent(t, bool(o)) for t, o in zip(times, observed)]
        t, survival = kaplan_meier(sample)
        below = survival <= 0.5 + 1e-12
        assert km_median(sample) == (t[np.argmax(below)] if below.any() else float("inf"))


def test_km_median_is_inf_when_half_the_runs_never_reach():
    assert km_median(events([1], [2, 3])) == float("inf")  # S falls to 2/3 only
    assert km_median(events([], [5, 5])) == float("inf")
    assert km_median(events([1, 2], [3])) == 2  # S(2) = 1/3


def test_logrank_separates_clearly_different_groups_and_not_identical_ones():
    early, late = events([1, 2, 3, 4, 5]), events([10, 11, 12], [13, 13])
    assert logrank_pvalue(early, late) < 0.01
    assert logrank_pvalue(early, late) == pytest.approx(logrank_pvalue(late, early))
    assert logrank_pvalue(early, early) == pytest.approx(1.0)
    assert np.isnan(logrank_pvalue(events([], [1]), events([], [2])))


def test_logrank_pvalue_matches_the_chi_square_computed_by_hand():
    from scipy.stats import chi2

    # a reached at 1, 2, censored at 3; b reached at 2, 2 (a tie), 4, censored at 5. At each event time t:
    # at risk (n_a, n_b), events (d_a, d); a run censored at t is at risk at t
    #   t=1: (3, 4), d_a=1, d=1    E_a = 1 * 3/7 = 3/7      V = 1 * (3/7)(4/7)(7-1)/(7-1) = 12/49
    #   t=2: (2, 4), d_a=1, d=3    E_a = 3 * 2/6 = 1        V = 3 * (2/6)(4/6)(6-3)/(6-1) = 2/5
    #   t=4: (0, 2), d_a=0, d=1    E_a = 0                  V = 0
    table = [(3, 4, 1, 1), (2, 4, 1, 3), (0, 2, 0, 1)]
    observed = sum(d_a for _, _, d_a, _ in table)
    expected = sum(d * n_a / (n_a + n_b) for n_a, n_b, _, d in table)
    variance = sum(d * n_a * n_b * (n_a + n_b - d) / ((n_a + n_b) ** 2 * (n_a + n_b - 1)) for n_a, n_b, _, d in table)
    assert (observed, expected, variance) == pytest.approx((2, 10 / 7, 12 / 49 + 2 / 5))
    statistic = (observed - expected) ** 2 / variance
    assert statistic == pytest.approx(40 / 79)  # (4/7)^2 / (158/245)
    a, b = events([1, 2], [3]), events([2, 2, 4], [5])
    assert logrank_pvalue(a, b) == pytest.approx(chi2.sf(40 / 79, 1), rel=1e-9)
    assert logrank_pvalue(b, a) == pytest.approx(chi2.sf(40 / 79, 1), rel=1e-9)
    assert chi2.sf(40 / 79, 1) == pytest.approx(0.4767, abs=1e-4)


def test_median_ratio_interval_narrows_with_the_confidence_and_depends_on_the_seed():
    slow, fast = events([100, 150, 200, 300, 350, 500, 700]), events([50, 60, 100, 120, 200, 210])
    wide = median_ratio(slow, fast, cap=1000, reps=500, seed=0)
    narrow = median_ratio(slow, fast, cap=1000, reps=500, seed=0, confidence=0.5)
    assert wide.estimate == narrow.estimate == 3  # medians 300 and 100 (KM: S falls to 3/7 at 300, 1/2 at 100)
    assert wide.low <= narrow.low <= narrow.high <= wide.high
    assert (wide.low, wide.high) != (narrow.low, narrow.high), "a 50% interval is narrower than a 95% one here"
    # the resamples are the seed's: the same seed gives the same interval, other seeds (generally) other ones
    intervals = {(r.low, r.high) for r in (median_ratio(slow, fast, 1000, 500, seed, 0.5) for seed in range(4))}
    assert median_ratio(slow, fast, 1000, 500, 0, 0.5) == narrow and len(intervals) > 1


def test_median_ratio_of_identical_groups_is_one_with_an_interval_around_it():
    group = events([100, 200, 300, 400, 500])
    r = median_ratio(group, group, cap=1000, reps=300)
    assert r.estimate == 1 and r.low < 1 < r.high
    assert r == median_ratio(group, group, cap=1000, reps=300)  # seeded: the same interval again


def test_median_ratio_of_constant_groups_is_exact():
    r = median_ratio(events([1000] * 4), events([100] * 4), cap=1500, reps=200)
    assert (r.estimate, r.low, r.high) == (10, 10, 10) and r.slow_reached and r.fast_reached


def test_median_ratio_caps_an_unreached_median_and_says_so():
    r = median_ratio(events([], [1500] * 3), events([500] * 3), cap=1500, reps=200)
    assert r.estimate == 3 and not r.slow_reached and r.fast_reached and r.slow_median == float("inf")
    with pytest.raises(ValueError, match="cap"):
        median_ratio(events([1]), events([1]), cap=0)


def test_iqm_is_the_mean_of_the_middle_half_with_an_interval_around_it():
    scores = np.arange(1, 9, dtype=float)[:, None]  # 8 runs, 1 task: the middle half is 3, 4, 5, 6
    out = iqm({"a": scores}, reps=200)["a"]
    assert out.estimate == pytest.approx(4.5) and out.low <= 4.5 <= out.high
    with pytest.raises(ValueError, match="finite"):
        iqm({"a": np.array([[np.nan]])})


def test_bootstrap_intervals_are_repeatable_for_a_seed_and_leave_numpy_as_they_found_it():
    """rliable draws its resamples from numpy's global generator: a seed gives the same interval whatever state
    that generator was in, another seed another, and the caller's global stream is not moved."""
    scores = np.random.default_rng(1).random((5, 3))
    y = np.random.default_rng(2).random((5, 3))
    first = iqm({"a": scores}, reps=300, seed=0)["a"]
    np.random.seed(7)
    before = np.random.get_state()[1].copy()
    assert iqm({"a": scores}, reps=300, seed=0)["a"] == first
    assert np.array_equal(np.random.get_state()[1], before), "the global generator's state is given back"
    assert iqm({"a": scores}, reps=300, seed=1)["a"] != first
    p = probability_of_improvement(scores, y, reps=300, seed=3)
    np.random.seed(11)
    assert probability_of_improvement(scores, y, reps=300, seed=3) == p


def test_probability_of_improvement_known_values():
    x, y = np.ones((5, 3)), np.zeros((4, 3))
    p = probability_of_improvement(x, y, reps=200)
    assert (p.estimate, p.low, p.high) == (1.0, 1.0, 1.0)
    assert probability_of_improvement(x, x, reps=200).estimate == 0.5  # ties count half
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(x, np.zeros((4, 2)))


def test_median_ratio_refuses_a_time_reached_beyond_the_cap():
    # capped, 50 and 60 against 3 and 4 would read 10 / 3, though the medians are 50 and 3
    with pytest.raises(ValueError, match="slow: run 0 reached at 50, beyond cap 10"):
        median_ratio(events([50, 60]), events([3, 4]), cap=10, reps=50)
    with pytest.raises(ValueError, match="fast: run 1 reached at 12, beyond cap 10"):
        median_ratio(events([5]), events([3, 12]), cap=10, reps=50)
    # reached within the cap: the true ratio; censored beyond it: still only an unreached median counts as cap
    assert median_ratio(events([50, 60]), events([3, 4]), cap=60, reps=50).estimate == pytest.approx(50 / 3)
    r = median_ratio(events([], [2000] * 3), events([500] * 3), cap=1500, reps=50)
    assert r.estimate == 3 and not r.slow_reached


@pytest.mark.parametrize("cap", [float("nan"), float("inf"), -1.0, 0.0])
def test_median_ratio_refuses_a_cap_that_is_not_finite_and_positive(cap):
    with pytest.raises(ValueError, match="cap must be finite and > 0"):
        median_ratio(events([1]), events([1]), cap=cap, reps=10)


def test_median_ratio_refuses_a_fast_run_reached_at_step_zero():
    # a resample of [0, 100, 200] can have median 0: the ratio to it would be a division by zero
    with pytest.raises(ValueError, match="fast: run 0 reached at step 0"):
        median_ratio(events([100]), events([0, 100, 200]), cap=1000, reps=50)
    assert median_ratio(events([0, 0]), events([100, 100]), cap=1000, reps=50).estimate == 0  # a slow 0 is fine


@pytest.mark.parametrize("reps", [0, -1, 2.5, True, "10"])
def test_bootstraps_refuse_a_bad_number_of_resamples(reps):
    with pytest.raises(ValueError, match="reps must be an integer >= 1"):
        median_ratio(events([1]), events([1]), cap=10, reps=reps)
    with pytest.raises(ValueError, match="reps must be an integer >= 1"):
        iqm({"a": np.ones((2, 1))}, reps=reps)
    with pytest.raises(ValueError, match="reps must be an integer >= 1"):
        probability_of_improvement(np.ones((2, 1)), np.ones((2, 1)), reps=reps)


def test_median_ratio_refuses_a_confidence_outside_zero_and_one():
    with pytest.raises(ValueError, match="confidence must be between 0 and 1, got 1.5"):
        median_ratio(events([1]), events([1]), cap=10, reps=10, confidence=1.5)


@pytest.mark.parametrize(
    "steps, match",
    [
        ([0, np.nan, 2], "steps must be finite"),
        ([5, np.nan, 1], "steps must be finite"),
        ([0, 1, np.inf], "steps must be finite"),
        ([-1, 1, 2], ">= 0"),
    ],
)
def test_first_reach_refuses_nan_or_negative_steps(steps, match):
    with pytest.raises(ValueError, match=match):
        first_reach(steps, [0, 1, 1], 0.5)


@pytest.mark.parametrize("threshold", [np.nan, np.inf, -np.inf])
def test_first_reach_refuses_a_threshold_that_is_not_finite(threshold):
    with pytest.raises(ValueError, match="threshold must be finite"):
        first_reach([0, 1, 2], [0, 1, 1], threshold)


@pytest.mark.parametrize("time", [np.nan, np.inf, -5.0])
def test_time_to_event_estimates_refuse_nan_inf_or_negative_times(time):
    bad = [TimeToEvent(time, True), TimeToEvent(5, True)]
    match = "run 0's time is .*; times must be finite and >= 0"
    with pytest.raises(ValueError, match=match):
        km_median(bad)
    with pytest.raises(ValueError, match=match):
        kaplan_meier(bad)
    with pytest.raises(ValueError, match="a: " + match):
        logrank_pvalue(bad, events([1]))
    with pytest.raises(ValueError, match="slow: " + match):
        median_ratio(bad, events([1]), cap=10, reps=10)
    assert km_median(events([0, 5])) == 0  # step 0 is a time


def test_aggregates_refuse_nan_scores_and_empty_arms_by_name():
    with pytest.raises(ValueError, match="y: scores must be a finite"):
        probability_of_improvement(np.ones((2, 1)), np.array([[np.nan], [1.0]]))
    with pytest.raises(ValueError, match="x: scores must hold at least one run"):
        probability_of_improvement(np.ones((0, 1)), np.ones((2, 1)))
    with pytest.raises(ValueError, match="b: scores must hold at least one run"):
        iqm({"a": np.ones((2, 1)), "b": np.ones((0, 1))})
