"""The run table: a formatter over harness/report/stats.py, its numbers, censoring and coincident targets."""

from __future__ import annotations

import math

import pytest

from harness.report.stats import target_stats
from harness.report.text import fmt, fmt_log10, format_table, table_rows
from harness.results import TargetResult, TrialResult


def result(
    searcher: str,
    trial: int,
    cycles: int | None,
    budget: int = 100,
    n_config: int = 1000,
    targets: dict | None = None,
    cell: dict | None = None,
):
    return TrialResult(
        suite="s",
        scenario="sc",
        cell={"space.ndim": 2} if cell is None else cell,
        searcher=searcher,
        searcher_options={},
        trial=trial,
        seed=1,
        n_config=n_config,
        budget=budget,
        instance={},
        targets=targets or {"0": TargetResult("0", 0.0, 1e-9, cycles, 1)},
        best_cost=0.0,
        cycles=cycles or budget,
        distinct=1,
        wall_s=0.0,
    )


def test_one_number_formatter():
    assert [fmt(x) for x in (8930.0, 14987.0, 83.333, 0.1057, 4.1666)] == [
        "8930",
        "14987",
        "83.33",
        "0.1057",
        "4.167",
    ]
    # one style from 1e5 up: never 1.001e+05 in one place and 1e5 in another
    assert fmt(100_100.0) == "1.001e5" and fmt(1.79e7) == "1.79e7" and fmt(2.5e-4) == "2.5e-4"
    # exact counts round from the integer, so any size prints
    assert fmt(65) == "65" and fmt(17_850_625) == "1.785e7" and fmt(2_000_000) == "2e6"
    assert fmt(99_999_999) == "1e8"
    assert fmt(65**400) == "1.463e725"  # 65**400 = 1.4633...e725
    assert fmt(float("nan")) == "-" and fmt(math.inf) == "∞" and fmt(None) == "-"
    assert fmt_log10(-720.0) == "1e-720" and fmt_log10(math.log10(0.25)) == "0.25"


def test_means_medians_censoring_and_speedups_by_hand():
    rs = [result("rrhc", k, c) for k, c in enumerate([10, 20, 30])]
    rs += [result("random", k, c) for k, c in enumerate([50, None, None])]  # two censored at 100
    rows, ups = table_rows(rs)
    by = {r.searcher: r for r in rows}
    assert by["rrhc"].mean == 20 and by["rrhc"].median == 20 and not by["rrhc"].censored
    assert by["random"].mean == 250 / 3 and by["random"].censored
    assert math.isinf(by["random"].median)  # the middle run is censored
    assert by["random"].successes == 1 and by["random"].success_rate == 1 / 3
    assert by["rrhc"].normalised == 20 / 1000
    (up,) = ups.values()
    # censored: the ratio of ERTs, (50 + 100 + 100) / 1 over (10 + 20 + 30) / 3
    assert up.kind == "ERT" and up.ratio == pytest.approx(250 / 20)
    table = format_table(rs)
    # the lower bound carries the budget beside it, and no interval
    assert "≥83.33 (budget 100)" in table and ">100 (budget)" in table
    assert "12.5x ERT" in table and "1/3" in table and "250" in table


def test_a_searcher_that_never_succeeds_gets_a_bound_not_a_number():
    rs = [result("rrhc", k, c) for k, c in enumerate([10, 20])]
    rs += [result("random", k, None) for k in range(2)]
    table = format_table(rs)
    assert "∞ (none reached)" in table
    # its ERT is at least all it spent (200 cycles) over rrhc's 15
    assert "≥13.33x ERT (none reached)" in table


def test_failed_trials_are_counted_apart():
    rs = [result("rrhc", 0, 10), result("rrhc", 1, 30)]
    rs[1].error = "boom"
    (row,) = target_stats(rs)
    assert row.trials == 1 and row.failed == 1 and row.mean == 10
    assert "1/1 (+1 failed)" in format_table(rs)


def test_huge_spaces_print_without_overflow():
    rs = [result("rrhc", 0, 10, n_config=65**400), result("random", 0, 20, n_config=65**400)]
    table = format_table(rs)
    assert "1.463e725" in table and "6.834e-725" in table  # 10 / 65**400
    assert "2x" in table


def test_unknown_K_is_said_unknown():
    t = {"0": TargetResult("0", 0.0, 1e-9, 5, None)}
    table = format_table([result("rrhc", 0, 5, targets=t)])
    assert " unknown " in table and "K unknown" in table


def _two_targets(c0, c1, k0=1, k1=1):
    return {
        "0": TargetResult("0", 0.0, 1e-9, c0, k0),
        "0.05": TargetResult("0.05", 0.05, 1e-9, c1, k1),
    }


def test_coincident_targets_collapse_with_their_sentence():
    rs = [
        result(s, k, None, targets=_two_targets(10 + k, 10 + k))
        for s in ("rrhc", "random")
        for k in range(3)
    ]
    rows, _ = table_rows(rs)
    assert [(r.searcher, r.targets) for r in rows] == [
        ("rrhc", ("0", "0.05")),
        ("random", ("0", "0.05")),
    ]
    table = format_table(rs)
    assert "Targets 0 and 0.05 coincide in every cell of sc" in table
    assert table.count("0, 0.05") == 2


def test_targets_that_differ_in_one_trial_or_in_K_stay_apart():
    same = [result("rrhc", k, None, targets=_two_targets(10, 10)) for k in range(2)]
    one_off = same + [result("rrhc", 2, None, targets=_two_targets(10, 9))]
    assert len(table_rows(one_off)[0]) == 2
    other_k = [result("rrhc", k, None, targets=_two_targets(10, 10, 1, 3)) for k in range(2)]
    assert len(table_rows(other_k)[0]) == 2
    assert "coincide" not in format_table(other_k)
