"""numba's compiling is kept out of a trial's measured time (harness/engine/jit.py)."""

from __future__ import annotations

import time

import numba

from harness.engine.jit import TrialClock, compiling_s


def test_the_trial_clock_leaves_out_numbas_compiling():
    @numba.njit  # new here, not cached: its first call compiles
    def twice(x):
        return 2 * x

    before = compiling_s()
    clock = TrialClock()
    t0 = time.perf_counter()
    assert twice(21) == 42
    wall = time.perf_counter() - t0
    compiled = compiling_s() - before
    assert compiled > 0.0  # the compile was seen
    assert clock.seconds() <= wall - compiled + 0.01


def test_the_trial_clock_counts_everything_else():
    clock = TrialClock()
    time.sleep(0.05)
    assert clock.seconds() >= 0.05
