from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness import ControlSpace, Rollout
from plugins.heuristics.bowl_cosine import BowlCosine, count_sums_at_most


def brute_force(h: BowlCosine, space: ControlSpace) -> np.ndarray:
    grid = np.array(list(itertools.product(range(space.n_per_dim), repeat=space.ndim)))
    return h.cost(Rollout(controls=space.values(grid)))


def test_eq1_by_hand():
    space = ControlSpace(ndim=2, ndiv=2)
    h = BowlCosine(space, np.random.default_rng(0), f=2.0)
    h.d = np.array([0.5, 0.25])
    c = np.array([[0.75, 0.25]])
    x = 0.5 - 0.75  # d - c along the first dimension; the second term is zero
    expected = 0.05 * 4 * x * x - np.cos(2 * np.pi * 2 * x) + 1
    assert h.cost(Rollout(controls=c))[0] == pytest.approx(expected)
    assert h.cost(Rollout(controls=h.d[None]))[0] == 0.0


def test_local_minima_cost_005_along_each_dimension():
    # the paper: "two locally minimal solutions along each dimension with cost = 0.05"
    space = ControlSpace(ndim=1, ndiv=4)
    h = BowlCosine(space, np.random.default_rng(0), f=6.0)
    h.d = np.array([0.5])
    for x in (0.5 + 1 / 6, 0.5 - 1 / 6):
        assert h.cost(Rollout(controls=np.array([[x]])))[0] == pytest.approx(0.05)


def test_grid_centre_has_exact_zero_minimum():
    space = ControlSpace(ndim=3, ndiv=4)
    h = BowlCosine(space, np.random.default_rng(7), f=6)
    costs = brute_force(h, space)
    assert h.global_minimum() == 0.0
    assert costs.min() == 0.0
    assert space.flat(h.d_index[None])[0] == int(np.argmin(costs))
    assert h.instance() == {"d_index": h.d_index.tolist()}


@settings(max_examples=40, deadline=None)
@given(
    ndim=st.integers(1, 3),
    ndiv=st.integers(1, 4),
    f=st.sampled_from([1.0, 2.0, 6.0, 12.0]),
    seed=st.integers(0, 10**6),
    continuous=st.booleans(),
    threshold=st.floats(0.0, 3.0),
)
def test_exact_counts_equal_enumeration(ndim, ndiv, f, seed, continuous, threshold):
    space = ControlSpace(ndim=ndim, ndiv=ndiv)
    h = BowlCosine(
        space, np.random.default_rng(seed), f=f, d="continuous" if continuous else "grid"
    )
    costs = brute_force(h, space)
    assert h.global_minimum() == pytest.approx(costs.min(), abs=1e-12)
    assert h.count_at_most(threshold) == int((costs <= threshold).sum())
    assert h.count_at_most(h.global_minimum() + 1e-9) == int((costs <= costs.min() + 1e-9).sum())


def test_count_sums_small_case():
    terms = [np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.5])]
    # sums: 0, .5, 1, 1.5, 2, 2.5
    assert count_sums_at_most(terms, 1.0) == 3
    assert count_sums_at_most(terms, -0.1) == 0
    assert count_sums_at_most(terms, 10) == 6


def test_bad_option_value():
    with pytest.raises(ValueError, match="'grid' or 'continuous'"):
        BowlCosine(ControlSpace(1, 2), np.random.default_rng(0), d="uniform")


def test_depth_first_and_meet_in_the_middle_agree():
    rng = np.random.default_rng(3)
    small = [np.sort(rng.random(40)) for _ in range(4)]
    # brute force on the small case (meet in the middle)
    sums = np.add.outer(np.add.outer(small[0], small[1]), np.add.outer(small[2], small[3]))
    for tau in (0.3, 1.0, 2.5):
        assert count_sums_at_most(small, tau) == int((sums <= tau).sum())
    # halves too large to tabulate force the depth-first count; a tight threshold keeps it quick
    big = [np.sort(rng.random(2**21 + 1)), np.sort(rng.random(3)) + 0.5]
    expected = int((np.add.outer(big[0][:2000], big[1]) <= 0.5005).sum())
    assert count_sums_at_most(big, 0.5005) == expected
