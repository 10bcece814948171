from __future__ import annotations

import math

from harness.results import TargetResult, TrialResult
from harness.summary import _count, format_table, speedups, summarise


def result(searcher: str, trial: int, cycles: int | None, budget: int = 100, n_config: int = 1000):
    return TrialResult(
        suite="s",
        scenario="sc",
        cell={"space.ndim": 2},
        searcher=searcher,
        searcher_options={},
        trial=trial,
        seed=1,
        n_config=n_config,
        budget=budget,
        instance={},
        targets={"0": TargetResult("0", 0.0, 1e-9, cycles, 1)},
        best_cost=0.0,
        cycles=cycles or budget,
        distinct=1,
        wall_s=0.0,
    )


def test_means_medians_censoring_and_speedups_by_hand():
    rs = [result("rrhc", k, c) for k, c in enumerate([10, 20, 30])]
    rs += [result("random", k, c) for k, c in enumerate([50, None, None])]  # two censored at 100
    rows = {r.searcher: r for r in summarise(rs)}
    assert rows["rrhc"].mean == 20 and rows["rrhc"].median == 20 and not rows["rrhc"].censored
    assert rows["random"].mean == 250 / 3 and rows["random"].censored
    assert math.isinf(rows["random"].median)  # the middle run is censored
    assert rows["random"].successes == 1 and rows["random"].success_rate == 1 / 3
    assert rows["rrhc"].normalised == 20 / 1000
    (ratio,) = speedups(list(rows.values())).values()
    assert ratio == (250 / 3) / 20
    table = format_table(rs)
    assert ">=83.33" in table and "censored" in table and "4.17x*" in table


def test_failed_trials_are_counted_apart():
    rs = [result("rrhc", 0, 10), result("rrhc", 1, 30)]
    rs[1].error = "boom"
    (row,) = summarise(rs)
    assert row.trials == 1 and row.failed == 1 and row.mean == 10


def test_huge_spaces_print_without_overflow():
    assert _count(65) == "65" and _count(17_850_625) == "1.785e+07"
    assert _count(65**400).endswith("e+725")
    rs = [result("rrhc", 0, 10, n_config=65**400)]
    assert "e+725" in format_table(rs)
