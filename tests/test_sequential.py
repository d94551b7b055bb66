"""The sequential test of a violation probability: its bounds are Clopper-Pearson's, its
looks follow the schedule, and each claim is wrong at most alpha of the time (Monte Carlo
on Bernoulli runs whose true p is just beyond the target)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

from cosim.experiments.sequential import (
    CERTIFIED,
    REFUTED,
    RUNNING,
    UNDECIDED,
    SequentialTest,
    lower_bound,
    upper_bound,
)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 400), st.data(), st.sampled_from([0.01, 0.025, 0.05]))
def test_bounds_are_the_one_sided_clopper_pearson_bounds(n, data, alpha):
    k = data.draw(st.integers(0, n))
    ci = binomtest(k, n).proportion_ci(confidence_level=1 - 2 * alpha, method="exact")
    assert math.isclose(upper_bound(k, n, alpha), ci.high, rel_tol=1e-9, abs_tol=1e-12)
    assert math.isclose(lower_bound(k, n, alpha), ci.low, rel_tol=1e-9, abs_tol=1e-12)


def test_first_look_is_the_fewest_runs_that_certify_with_no_violation():
    test = SequentialTest(0.01, 0.95)
    n0 = test.first_look
    assert upper_bound(0, n0, test.alpha / 2) <= 0.01 < upper_bound(0, n0 - 1, test.alpha / 2)
    assert test.certify_looks()[:3] == [n0, 2 * n0, 4 * n0]
    assert test.decide(0, n0).status == CERTIFIED
    assert test.decide(0, 2 * n0).status == CERTIFIED  # a later look spends less alpha
    assert test.decide(1, n0).status == RUNNING  # one violation: not yet


def test_looks_follow_the_schedule():
    test = SequentialTest(0.01, 0.95, batch=50, max_runs=1000)
    looks, n = [], 0
    while n < test.max_runs:
        n = test.next_look(n)
        looks.append(n)
    assert looks[:8] == [50, 100, 150, 200, 250, 300, 350, 368]
    assert looks[-1] == 1000 and 736 in looks
    assert test.decide(3, 1000).status == UNDECIDED


def test_clearly_unsafe_point_is_refuted_after_one_batch():
    test = SequentialTest(0.01, 0.95, batch=50)
    decision = test.decide(20, 50)
    assert decision.status == REFUTED and decision.lower > 0.1


@pytest.mark.parametrize("bad", [{"target": 0.0}, {"confidence": 1.0}, {"batch": 0}])
def test_bad_parameters_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        SequentialTest(**bad)


def test_max_runs_below_the_first_look_is_refused():
    with pytest.raises(ValueError, match=r"max_runs must be an integer >= 368"):
        SequentialTest(0.01, 0.95, max_runs=100)


def _claims(test: SequentialTest, p: float, repeats: int, seed: int) -> tuple[float, float]:
    """Fractions of ``repeats`` sequential tests on Bernoulli(p) runs that end certified
    and refuted (the violations drawn between looks, all looks taken)."""
    rng = np.random.default_rng(seed)
    looks, n = [], 0
    while n < test.max_runs:
        n = test.next_look(n)
        looks.append(n)
    steps = np.diff([0, *looks])
    counts = np.cumsum(rng.binomial(steps, p, size=(repeats, len(steps))), axis=1)
    certified = refuted = 0
    for row in counts:
        last = None
        for k, n in zip(row, looks, strict=True):
            last = test.decide(int(k), n, last)
            if last.status in (CERTIFIED, REFUTED):
                break
        certified += last.status == CERTIFIED
        refuted += last.status == REFUTED
    return certified / repeats, refuted / repeats


def test_a_point_just_above_the_target_is_rarely_certified():
    """True p = 1.2 x target: certified in at most alpha of the tests (+ Monte Carlo
    error, 3 standard deviations of 2000 draws)."""
    test = SequentialTest(0.01, 0.9, batch=100, max_runs=3000)
    certified, _ = _claims(test, 0.012, 2000, seed=1)
    assert certified <= test.alpha + 3 * math.sqrt(test.alpha * (1 - test.alpha) / 2000)


def test_a_point_just_below_the_target_is_rarely_refuted():
    test = SequentialTest(0.05, 0.9, batch=20, max_runs=2000)
    _, refuted = _claims(test, 0.045, 2000, seed=2)
    assert refuted <= test.alpha + 3 * math.sqrt(test.alpha * (1 - test.alpha) / 2000)


def test_a_safe_point_is_certified_and_an_unsafe_one_refuted():
    test = SequentialTest(0.01, 0.95, batch=50, max_runs=3000)
    assert _claims(test, 0.0, 50, seed=3) == (1.0, 0.0)
    assert _claims(test, 0.2, 50, seed=4) == (0.0, 1.0)
