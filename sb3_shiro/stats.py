"""Statistics for comparing variants over seeds: time to a success threshold as censored data, and aggregates.

The step at which a run first reaches a success threshold is a time-to-event: a run that never reaches it
within its budget is *censored* there, not dropped, and not counted as reaching it at the budget. Such data
are compared with Kaplan-Meier estimates and a log-rank test (``scipy.stats.ecdf`` / ``scipy.stats.logrank``).
Success at fixed steps is summed up by the interquartile mean with stratified-bootstrap intervals and the
probability of improvement (Agarwal et al. 2021, the ``rliable`` package: the ``analysis`` extra).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps


@dataclass(frozen=True)
class TimeToEvent:
    """One run's time to a threshold: ``time`` is the step reached at, or the step it was censored at."""

    time: float
    observed: bool


def first_reach(steps: np.ndarray, values: np.ndarray, threshold: float, strict: bool = False) -> TimeToEvent:
    """The first of ``steps`` whose value is >= ``threshold`` (> with ``strict``); censored at the last step
    when none is. ``steps`` must be finite, >= 0, strictly increasing and as long as ``values``; ``threshold``
    finite (a NaN one would censor every run)."""
    steps, values = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    if steps.shape != values.shape or steps.ndim != 1 or len(steps) == 0:
        raise ValueError(f"steps {steps.shape} and values {values.shape} must be equal, non-empty 1-D arrays")
    if not np.all(np.isfinite(steps)) or steps[0] < 0:
        raise ValueError(f"steps must be finite and >= 0, got {steps.tolist()}")
    if np.any(np.diff(steps) <= 0):
        raise ValueError(f"steps must be strictly increasing, got {steps.tolist()}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values hold NaN or inf")
    if not np.isfinite(threshold):
        raise ValueError(f"threshold must be finite, got {threshold}")
    hit = values > threshold if strict else values >= threshold
    if hit.any():
        return TimeToEvent(float(steps[np.argmax(hit)]), True)
    return TimeToEvent(float(steps[-1]), False)


def _arrays(events: Sequence[TimeToEvent], name: str = "runs") -> tuple[np.ndarray, np.ndarray]:
    """Times and observed flags of ``events``; ValueError for no runs or a time that is NaN, inf or negative
    (the estimates would drop or misorder it)."""
    if len(events) == 0:
        raise ValueError(f"{name}: no runs")
    times = np.array([e.time for e in events], dtype=float)
    bad = np.flatnonzero(~(np.isfinite(times) & (times >= 0)))
    if bad.size:
        raise ValueError(f"{name}: run {bad[0]}'s time is {times[bad[0]]}; times must be finite and >= 0")
    return times, np.array([e.observed for e in events], dtype=bool)


def _check_reps(reps: int) -> None:
    """ValueError unless ``reps`` (bootstrap resamples) is an integer >= 1."""
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1, got {reps!r}")


def kaplan_meier(events: Sequence[TimeToEvent]) -> tuple[np.ndarray, np.ndarray]:
    """The Kaplan-Meier estimate of P(not yet reached): ``(times, survival)``, a step function that starts at
    1 before the first time and takes ``survival[i]`` from ``times[i]`` on (scipy's ``ecdf``)."""
    times, observed = _arrays(events)
    if not observed.any():  # scipy's estimate needs one event; with none, nothing has fallen below 1
        return np.array([times.max()]), np.array([1.0])
    sf = sps.ecdf(sps.CensoredData(uncensored=times[observed], right=times[~observed])).sf
    return np.asarray(sf.quantiles, dtype=float), np.asarray(sf.probabilities, dtype=float)


def km_median(events: Sequence[TimeToEvent]) -> float:
    """The Kaplan-Meier median: the first time at which the estimate falls to 0.5 or below; inf where it never
    does (more than half the runs censored before reaching)."""
    return _km_median(*_arrays(events))


def _km_median(times: np.ndarray, observed: np.ndarray) -> float:
    """``km_median`` on arrays, the product-limit estimate written out: the bootstrap calls it thousands of
    times, where scipy's ``ecdf`` costs milliseconds a call (the tests check that both agree)."""
    survival = 1.0
    for t in np.unique(times[observed]):
        survival *= 1.0 - np.count_nonzero(observed & (times == t)) / np.count_nonzero(times >= t)
        if survival <= 0.5 + 1e-12:
            return float(t)
    return float("inf")


def logrank_pvalue(a: Sequence[TimeToEvent], b: Sequence[TimeToEvent]) -> float:
    """The two-sided log-rank test's p-value for equal time-to-event distributions; NaN where no run of
    either group reached (nothing to compare)."""
    (ta, oa), (tb, ob) = _arrays(a, "a"), _arrays(b, "b")
    if not (oa.any() or ob.any()):
        return float("nan")
    x = sps.CensoredData(uncensored=ta[oa], right=ta[~oa])
    y = sps.CensoredData(uncensored=tb[ob], right=tb[~ob])
    return float(sps.logrank(x, y, alternative="two-sided").pvalue)


@dataclass(frozen=True)
class MedianRatio:
    """``median(slow) / median(fast)`` with a bootstrap percentile interval; an unreached median counts as
    ``cap``, so that ``estimate`` is a lower bound where ``slow``'s median is unreached (``slow_reached``
    False), an upper bound where ``fast``'s is."""

    estimate: float
    low: float
    high: float
    slow_median: float
    fast_median: float

    @property
    def slow_reached(self) -> bool:
        return bool(np.isfinite(self.slow_median))

    @property
    def fast_reached(self) -> bool:
        return bool(np.isfinite(self.fast_median))


def median_ratio(
    slow: Sequence[TimeToEvent],
    fast: Sequence[TimeToEvent],
    cap: float,
    reps: int = 10_000,
    seed: int = 0,
    confidence: float = 0.95,
) -> MedianRatio:
    """How many times later ``slow`` reaches than ``fast``, in Kaplan-Meier medians; the interval resamples
    runs with replacement within each group (``reps`` times, numpy generator ``seed``).

    ``cap`` (finite, > 0) stands in for an unreached median only: a time reached beyond it is refused, as is
    a ``fast`` run reached at step 0 (a resample's fast median could then be 0, and the ratio undefined).
    """
    if not (np.isfinite(cap) and cap > 0):
        raise ValueError(f"cap must be finite and > 0, got {cap}")
    _check_reps(reps)
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be between 0 and 1, got {confidence}")
    (ts, os_), (tf, of) = _arrays(slow, "slow"), _arrays(fast, "fast")
    for name, times, observed in (("slow", ts, os_), ("fast", tf, of)):
        beyond = np.flatnonzero(observed & (times > cap))
        if beyond.size:
            raise ValueError(
                f"{name}: run {beyond[0]} reached at {times[beyond[0]]:g}, beyond cap {cap:g} (the cap stands in "
                "for an unreached median only): use a cap >= every time reached"
            )
    at_zero = np.flatnonzero(of & (tf == 0))
    if at_zero.size:
        raise ValueError(
            f"fast: run {at_zero[0]} reached at step 0, so a median of fast can be 0 and the ratio to it undefined: "
            "use a threshold no run meets at step 0"
        )
    rng = np.random.default_rng(seed)
    ratios = np.empty(reps)
    for i in range(reps):
        s, f = rng.integers(len(ts), size=len(ts)), rng.integers(len(tf), size=len(tf))
        ratios[i] = min(_km_median(ts[s], os_[s]), cap) / min(_km_median(tf[f], of[f]), cap)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(ratios, [tail, 100 - tail])
    slow_median, fast_median = _km_median(ts, os_), _km_median(tf, of)
    return MedianRatio(min(slow_median, cap) / min(fast_median, cap), float(low), float(high), slow_median, fast_median)


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval."""

    estimate: float
    low: float
    high: float


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as e:
        raise ImportError(
            'interquartile means and the probability of improvement need rliable: pip install "sb3-shiro[analysis]"'
        ) from e
    return library, metrics


def _interval_estimates(scores: dict, func: Callable, reps: int, seed: int) -> dict[str, Interval]:
    """rliable's stratified-bootstrap intervals, repeatable for a ``seed``: its ``StratifiedBootstrap`` draws its
    resamples from numpy's global generator (``np.random.choice``), not from the ``random_state`` it is handed, so
    the global generator is seeded for the call and given back its state afterwards."""
    library, _ = _rliable()
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # rliable hands arch a RandomState, which arch 7 deprecates
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            points, intervals = library.get_interval_estimates(
                scores, func, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(saved)
    return {k: Interval(float(points[k][0]), float(intervals[k][0, 0]), float(intervals[k][1, 0])) for k in scores}


def _check_scores(name: str, s: np.ndarray) -> None:
    """ValueError naming ``name`` unless ``s`` is a finite ``(runs, tasks)`` array of at least one run and task."""
    if np.ndim(s) != 2 or not np.all(np.isfinite(s)):
        raise ValueError(f"{name}: scores must be a finite (runs, tasks) array, got shape {np.shape(s)}")
    if 0 in np.shape(s):
        raise ValueError(f"{name}: scores must hold at least one run and one task, got shape {np.shape(s)}")


def iqm(scores: dict[str, np.ndarray], reps: int = 10_000, seed: int = 0) -> dict[str, Interval]:
    """Per group, the interquartile mean of a ``(runs, tasks)`` score array, with a 95% stratified-bootstrap
    interval (runs resampled within each task)."""
    _, metrics = _rliable()
    for name, s in scores.items():
        _check_scores(name, s)
    _check_reps(reps)
    return _interval_estimates(scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps, seed)


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = 10_000, seed: int = 0) -> Interval:
    """P(a run of ``x`` scores above a run of ``y``), averaged over tasks (ties count half), with a 95%
    stratified-bootstrap interval; both ``(runs, tasks)``, with the same tasks."""
    _, metrics = _rliable()
    if np.ndim(x) != 2 or np.ndim(y) != 2 or np.shape(x)[1] != np.shape(y)[1]:
        raise ValueError(f"x {np.shape(x)} and y {np.shape(y)} must be (runs, tasks) arrays over the same tasks")
    _check_scores("x", x)
    _check_scores("y", y)
    _check_reps(reps)

    def func(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([metrics.probability_of_improvement(a, b)])

    return _interval_estimates({"p": (x, y)}, func, reps, seed)["p"]
