"""Statistics against hand-computed cases and simulations whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.report.stats import (
    anytime,
    best_so_far,
    bootstrap_ci,
    censored_median,
    ert,
    ert_ci,
    ratio_ci,
    runtime_ecdf,
    speedups,
    success_rate,
    target_stats,
    wilson_ci,
)
from harness.results import TargetResult, TrialResult
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.suite.executors import run_one
from harness.suite.run import Suite


def _result(
    searcher: str, trial: int, cycles: int | None, budget: int = 100, n_config: int = 1000, trace=()
) -> TrialResult:
    return TrialResult(
        suite="s",
        scenario="sc",
        cell={"space.ndim": 2},
        searcher=searcher,
        searcher_options={},
        trial=trial,
        seed=trial,
        n_config=n_config,
        budget=budget,
        instance={},
        targets={"0": TargetResult("0", 0.0, 1e-9, cycles, 3)},
        best_cost=0.0,
        cycles=cycles or budget,
        distinct=0,
        wall_s=0.0,
        trace=list(trace),
    )


# -- hand-computed ------------------------------------------------------------------------------


def test_ert_counts_censored_runs_at_their_budget():
    # runs: 10, 20, censored (budget 100), 30 -> (10 + 20 + 100 + 30) / 3 successes
    assert ert([10, 20, 999, 30], [True, True, False, True], 100) == pytest.approx(160 / 3)
    assert ert([5, 7], [False, False], 50) == math.inf
    # a success recorded past its budget cannot happen, but min(RT, budget) caps it anyway
    assert ert([150], [True], 100) == 100


def test_success_rate_and_censored_median():
    assert success_rate([True, False, True, True]) == 0.75
    assert censored_median([1, 2, 3], [True, True, True]) == 2
    assert censored_median([1, 2, 3, 4], [True, True, True, True]) == 2.5
    # the middle run censored: the median is not a number of cycles
    assert censored_median([1, 2, 100, 100], [True, True, False, False]) == math.inf
    assert censored_median([1, 2, 3, 100], [True, True, True, False]) == 2.5


def test_target_stats_on_a_hand_made_group():
    results = [
        _result("rrhc", 0, 10),
        _result("rrhc", 1, 20),
        _result("rrhc", 2, None),
        _result("rrhc", 3, 30),
    ]
    (s,) = target_stats(results, n_resamples=999)
    assert (s.trials, s.successes, s.failed) == (4, 3, 0)
    assert s.mean == pytest.approx(40.0)  # (10 + 20 + 100 + 30) / 4, a lower bound
    assert s.censored
    assert s.ert == pytest.approx(160 / 3)
    assert s.median == pytest.approx(25.0)
    assert s.normalised == pytest.approx(0.04)
    assert s.K == [3]
    # a mean with a censored run is a lower bound: no interval around it
    assert all(math.isnan(v) for v in s.mean_ci)
    lo, hi = s.ert_ci
    assert lo <= s.ert <= hi
    lo, hi = s.success_ci
    assert lo < 0.75 < hi


def test_an_uncensored_mean_has_its_bootstrap_interval():
    (s,) = target_stats([_result("rrhc", k, c) for k, c in enumerate([10, 20, 40, 30])])
    lo, hi = s.mean_ci
    assert lo < s.mean == 25.0 < hi


def test_wilson_interval_against_known_values():
    # Wilson 95% for 8/10 (z = 1.95996): [0.4902, 0.9433]; for 0/20: [0, 0.1611]
    lo, hi = wilson_ci(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_ci(0, 20) == (0.0, pytest.approx(0.1611, abs=1e-4))
    assert wilson_ci(20, 20)[1] == 1.0


def test_wilson_interval_matches_scipy():
    from scipy.stats import binomtest

    for k, n in [(0, 4), (3, 4), (4, 4), (5, 10), (17, 40)]:
        ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_ci(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)


def test_ert_interval_covers_one_over_p():
    # geometric runtimes with p = 0.02 censored at 60: the ERT interval should cover 1/p = 50
    rng = np.random.default_rng(5)
    covered, reps = 0, 60
    for i in range(reps):
        t = rng.geometric(0.02, size=80)
        lo, hi = ert_ci(t, t <= 60, 60, key=i, n_resamples=999)
        covered += lo <= 50 <= hi
    assert 0.85 <= covered / reps <= 1.0


def test_censored_speedups_are_ratios_of_ERTs():
    rrhc = [_result("rrhc", k, c) for k, c in enumerate([10, 20, 30, 40])]
    rand = [_result("random", k, c) for k, c in enumerate([50, None, 70, None])]
    (up,) = speedups(target_stats(rrhc + rand, n_resamples=999))
    # ERT(random) = (50 + 100 + 70 + 100) / 2 = 160; ERT(rrhc) = 25
    assert up.kind == "ERT" and up.rough and up.ratio == pytest.approx(160 / 25)
    lo, hi = up.ci
    assert lo <= up.ratio <= hi


def test_failed_trials_are_counted_but_left_out():
    bad = _result("rrhc", 1, None)
    bad.error = "RuntimeError: boom"
    (s,) = target_stats([_result("rrhc", 0, 10), bad], n_resamples=999)
    assert (s.trials, s.failed, s.successes, s.mean) == (1, 1, 1, 10.0)


def test_bootstrap_is_seeded_and_degenerate_cases_are_exact():
    x = np.random.default_rng(1).exponential(10.0, size=40)
    assert bootstrap_ci(x, key="a") == bootstrap_ci(x, key="a")
    assert bootstrap_ci([5.0, 5.0, 5.0]) == (5.0, 5.0)
    assert all(math.isnan(v) for v in bootstrap_ci([5.0]))


def test_bootstrap_matches_the_normal_interval_for_a_large_sample():
    # for n = 400 the bootstrap CI of the mean is ~ mean +- 1.96 s / sqrt(n)
    x = np.random.default_rng(2).normal(50.0, 8.0, size=400)
    lo, hi = bootstrap_ci(x, key="normal")
    half = 1.96 * x.std(ddof=1) / math.sqrt(len(x))
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1)
    assert (lo + hi) / 2 == pytest.approx(x.mean(), abs=0.1 * half)


def test_bootstrap_coverage_of_a_known_mean():
    # skewed data (exponential, mean 10): the BCa interval should cover ~95% of the time
    rng = np.random.default_rng(3)
    hits = 0
    reps = 150
    for i in range(reps):
        x = rng.exponential(10.0, size=40)
        lo, hi = bootstrap_ci(x, key=i, n_resamples=1999)
        hits += lo <= 10.0 <= hi
    assert 0.87 <= hits / reps <= 0.995


def test_ratio_ci_exact_and_paired():
    b = np.array([10.0, 20.0, 30.0, 40.0])
    ratio, (lo, hi) = ratio_ci(2 * b, b, key="x")
    # paired: every resample has the same ratio, so the interval is the point
    assert ratio == 2.0 and lo == pytest.approx(2.0) and hi == pytest.approx(2.0)
    ratio, (lo, hi) = ratio_ci(2 * b, b, key="x", paired=False)
    assert lo < 2.0 < hi  # unpaired resampling breaks the pairs: a real interval


def test_speedups_pair_trials_by_index():
    rrhc = [_result("rrhc", k, c) for k, c in enumerate([10, 20, 30, 40])]
    grid = [_result("grid-refinement", k, c) for k, c in enumerate([20, 40, 60, 80])]
    stats = target_stats(rrhc + list(reversed(grid)), n_resamples=999)
    (up,) = speedups(stats)
    assert up.searcher == "grid-refinement" and up.reference == "rrhc"
    assert up.ratio == pytest.approx(2.0)
    assert up.ci == pytest.approx((2.0, 2.0))  # pairs found by trial index, not order
    assert up.pairs == 4 and up.kind == "mean" and not up.rough


def test_runtime_ecdf_hand_computed():
    rows = target_stats(
        [
            _result("rrhc", 0, 100),
            _result("rrhc", 1, 300),
            _result("rrhc", 2, None, budget=500),
            _result("rrhc", 3, 200),
        ],
        n_resamples=999,
    )
    e = runtime_ecdf(rows)
    assert e.runs == 4  # trials, the censored one included
    assert e.x.tolist() == [0.1, 0.2, 0.3]  # cycles / n_config of the solved runs
    assert e.y.tolist() == [0.25, 0.5, 0.75]  # the censored run never counts


def test_best_so_far_and_anytime_hand_computed():
    grid = np.array([1, 2, 5, 10, 20])
    trace = [(1, 9.0), (5, 4.0), (12, 1.0)]
    assert best_so_far(trace, grid).tolist() == [9.0, 9.0, 4.0, 4.0, 1.0]
    assert np.isnan(best_so_far([(3, 2.0)], grid)[0])
    a = anytime([trace, [(1, 5.0), (2, 3.0)], [(1, 1.0)]], grid)
    assert a.mean.tolist() == pytest.approx([5.0, 13 / 3, 8 / 3, 8 / 3, 5 / 3])
    assert a.median.tolist() == [5.0, 3.0, 3.0, 3.0, 1.0]
    assert a.trials == 3


# -- simulations with known answers ---------------------------------------------------------


def test_ert_of_geometric_runtimes_is_one_over_p_whatever_the_budget():
    # success per cycle with probability p: E[min(T, B)] / P(T <= B) = 1 / p exactly
    rng = np.random.default_rng(4)
    p, budget = 0.01, 60
    t = rng.geometric(p, size=40_000)
    hits = t <= budget
    assert ert(t, hits, budget) == pytest.approx(1 / p, rel=0.05)
    assert success_rate(hits) == pytest.approx(1 - (1 - p) ** budget, abs=0.01)


def test_random_search_needs_n_config_over_K_cycles(registry):
    # uniform sampling with replacement: cycles to the single global minimum ~ Geometric(1/81)
    space = {"ndim": 2, "ndiv": 3, "low": 0.0, "high": 1.0}
    cell = CellSpec(
        suite="sim",
        scenario="random",
        cell={},
        space=space,
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": 2}),
        world=None,
        targets=(Target(0.0),),
        budget=120,
    )
    suite = Suite(
        path=None, name="sim", trials=300, seed=11, cells=[(cell, [Component("random")], 300)]
    )
    results = [run_one(spec, registry) for spec in suite.trial_specs()]
    (s,) = target_stats(results)
    assert s.K == [1]
    n_config = 81
    assert s.ert == pytest.approx(n_config, rel=0.2)  # 1/p, censoring at 120 included
    assert s.success_rate == pytest.approx(1 - (1 - 1 / n_config) ** 120, abs=0.08)


def test_trial_spec_pairs_are_what_speedups_pair():
    # the same cell and trial index give the same instance seed for every searcher
    cell = CellSpec(
        suite="s",
        scenario="x",
        cell={},
        space={"ndim": 2, "ndiv": 3, "low": 0.0, "high": 1.0},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine"),
        world=None,
        targets=(Target(0.0),),
        budget=10,
    )
    a = TrialSpec(cell, Component("rrhc"), 3, 0)
    b = TrialSpec(cell, Component("random"), 3, 0)
    assert a.seed == b.seed and a.identity() != b.identity()
