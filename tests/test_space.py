from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness import ControlSpace

spaces = st.builds(
    ControlSpace,
    ndim=st.integers(1, 6),
    ndiv=st.integers(0, 8),
    low=st.floats(-10, 0, allow_nan=False),
    high=st.floats(0.5, 10, allow_nan=False),
)


def test_eq2_counts_exactly_beyond_int64():
    assert ControlSpace(3, 6).n_config == 65**3
    big = ControlSpace(ndim=20, ndiv=10)
    assert big.n_config == 1025**20
    assert big.n_config > 2**63
    assert not big.flat_fits
    with pytest.raises(ValueError, match="does not fit"):
        big.flat(np.zeros((1, 20), dtype=np.int64))


def test_values_match_design_formula():
    space = ControlSpace(ndim=2, ndiv=3, low=-2.1, high=2.1)
    idx = np.array([[0, 8], [4, 1]])
    expected = -2.1 + idx * (4.2 / 8)
    np.testing.assert_allclose(space.values(idx), expected)
    assert space.values(np.array([8]))[0] == pytest.approx(2.1)
    np.testing.assert_allclose(space.grid_values(0), np.linspace(-2.1, 2.1, 9))


def test_per_dimension_bounds():
    space = ControlSpace(ndim=2, ndiv=1, low=(0.0, -1.0), high=(1.0, 1.0))
    np.testing.assert_allclose(space.values(np.array([[1, 1]])), [[0.5, 0.0]])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"ndim": 0, "ndiv": 2}, "ndim"),
        ({"ndim": 2, "ndiv": -1}, "ndiv"),
        ({"ndim": 2, "ndiv": 2, "low": 1.0, "high": 0.0}, "low < high"),
    ],
)
def test_bad_spaces_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ControlSpace(**kwargs)


@settings(max_examples=60, deadline=None)
@given(space=spaces, seed=st.integers(0, 2**32 - 1))
def test_samples_and_neighbours_stay_inside(space, seed):
    rng = np.random.default_rng(seed)
    pts = space.sample(rng, 50)
    assert pts.dtype == np.int64 and pts.shape == (50, space.ndim)
    assert space.contains(pts).all()
    for p in pts[:5]:
        axis = space.axis_neighbours(p)
        assert space.contains(axis).all()
        assert (np.abs(axis - p).sum(axis=1) == 1).all()
        # every in-bounds ±1 move is there, none missing
        expected = sum(int(p[j] > 0) + int(p[j] < space.max_index) for j in range(space.ndim))
        assert len(axis) == expected
        if space.ndim <= 4:
            full = space.full_neighbours(p)
            assert space.contains(full).all()
            assert (np.abs(full - p).max(axis=1) == 1).all()
            assert len({tuple(r) for r in full.tolist()}) == len(full)


@settings(max_examples=60, deadline=None)
@given(space=spaces, seed=st.integers(0, 2**32 - 1))
def test_flat_roundtrip(space, seed):
    pts = space.sample(np.random.default_rng(seed), 20)
    flat = space.flat(pts)
    assert (flat >= 0).all() and (flat < space.n_config).all()
    np.testing.assert_array_equal(space.unflat(flat), pts)


def test_flat_is_c_order():
    space = ControlSpace(ndim=3, ndiv=1)
    rows = np.array(list(itertools.product(range(3), repeat=3)))
    np.testing.assert_array_equal(space.flat(rows), np.arange(27))


def test_corner_has_only_inward_neighbours():
    space = ControlSpace(ndim=2, ndiv=2)
    np.testing.assert_array_equal(space.axis_neighbours(np.array([0, 0])), [[1, 0], [0, 1]])
    assert len(space.full_neighbours(np.array([0, 0]))) == 3
    assert len(space.full_neighbours(np.array([2, 2]))) == 8
