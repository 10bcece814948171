"""The distinct-configuration count is exact in every mode, merges included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import harness.engine.distinct as distinct
from harness import ControlSpace
from harness.engine.distinct import DistinctCounter


@pytest.fixture
def tiny_buffers(monkeypatch):
    """Merges every few rows, so a short test goes through many of them (the patch is the
    same for every generated example, so sharing it between them is sound)."""
    monkeypatch.setattr(distinct, "MERGE_AT", 7)
    monkeypatch.setattr(distinct, "BYTEMAP_FLUSH", 5)
    monkeypatch.setattr(distinct, "_SMALL_FLUSH", 3)


batches = st.lists(
    st.tuples(st.integers(1, 40), st.integers(0, 2**32), st.booleans()), min_size=1, max_size=12
)


@pytest.mark.parametrize(
    "ndim, ndiv",
    [
        (2, 2),  # 25 configurations: one byte each
        (3, 10),  # 1.1e9: sorted uint32 codes
        (4, 10),  # 1.1e12: sorted int64 codes
        (16, 4),  # 17**16 > 2**62: whole rows
    ],
)
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(plan=batches)
def test_count_equals_a_set_of_the_rows(ndim, ndiv, plan, tiny_buffers):
    space = ControlSpace(ndim, ndiv)
    counter = DistinctCounter(space)
    seen = set()
    for n, seed, as_list in plan:
        rng = np.random.default_rng(seed)
        # a narrow range makes repeats common, within and across batches
        rows = rng.integers(0, min(space.max_index, 3), size=(n, ndim), endpoint=True)
        seen.update(map(tuple, rows.tolist()))
        if not space.flat_fits:
            counter.add(rows)
        elif as_list:
            counter.add_codes(space.flat(rows).tolist())
        else:
            counter.add(space.flat(rows))
    assert counter.count() == len(seen)


def test_modes_follow_the_size_of_the_space():
    assert DistinctCounter(ControlSpace(3, 6)).bytemap_mode  # 274,625 configurations
    big = DistinctCounter(ControlSpace(5, 6))  # 1.16e9
    assert not big.bytemap_mode and big.code_dtype == np.uint32
    assert DistinctCounter(ControlSpace(6, 6)).code_dtype == np.int64  # 7.5e10
    assert not DistinctCounter(ControlSpace(16, 4)).flat


def test_an_empty_counter_counts_nothing():
    assert DistinctCounter(ControlSpace(2, 2)).count() == 0
