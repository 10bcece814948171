"""The report's cost model (harness.report.cost), which the estimate before a run adds."""

from __future__ import annotations

import dataclasses

import pytest
from helpers import bowl_cell, result

import harness.report.cost as cost
import harness.report.figures as figures
from harness.report.stats import target_stats
from harness.specs import Component, TrialSpec
from harness.suite.estimate import GroupEstimate, group_of, summarize


def _specs(cells: int, scenario: str = "sc", trials: int = 2) -> list[TrialSpec]:
    """``cells`` cells of Eq. 1 (two targets each) x rrhc and random x ``trials`` trials."""
    out = []
    for f in range(2, 2 + cells):
        cell = bowl_cell(2, 3, f=f, targets=(0.0, 0.05), cell={"heuristic.f": f})
        cell = dataclasses.replace(cell, scenario=scenario)
        out += [
            TrialSpec(cell, Component(n), k, 0) for n in ("rrhc", "random") for k in range(trials)
        ]
    return out


@pytest.mark.parametrize("cells", [3, figures.ECDF_CELLS + 1])
def test_the_model_counts_the_ecdf_panels_the_report_draws(tmp_path, monkeypatch, cells):
    """A panel per cell and target up to ECDF_CELLS cells, one per target past it (pooled)."""
    specs = _specs(cells)
    drawn = []
    monkeypatch.setattr(figures, "_ecdf_panel", lambda *a, **k: drawn.append(a[3]))
    rows = target_stats([result(s) for s in specs])
    figures.ecdf_figure(figures.Figures(tmp_path), "s", "sc", rows)
    trials, panels, stats, drive_cells = cost.report_work(specs)
    assert panels == len(drawn) == (2 if cells > figures.ECDF_CELLS else 2 * cells)
    assert (trials, stats, drive_cells) == (
        len(specs),
        cells * 2 * 2,
        0,
    )  # cells x searchers x targets


def test_report_seconds_adds_up_its_parts():
    specs = _specs(3) + _specs(20, scenario="wide")
    trials, panels, stats, _ = cost.report_work(specs)
    assert (trials, panels, stats) == (92, 6 + 2, (3 + 20) * 4)
    assert cost.report_seconds(specs) == pytest.approx(
        cost.REPORT_FIXED_S
        + trials * cost.REPORT_PER_TRIAL_S
        + panels * cost.REPORT_PER_PANEL_S
        + stats * cost.REPORT_PER_STAT_S
    )


def test_the_estimate_adds_the_report_it_is_given():
    specs = _specs(3)
    est = {group_of(s): GroupEstimate(100, 0.5, 0) for s in specs}
    plain = summarize("s", specs, est, 1.0)
    priced = summarize("s", specs, est, 1.0, report=cost.report_seconds)
    assert plain.report_s == 0 and " report" not in plain.line(2, 1.0)
    assert priced.report_s == pytest.approx(cost.report_seconds(specs))
    assert priced.total(2, 1.0) - priced.total(2, 1.0, report=False) == pytest.approx(
        priced.report_s
    )
    assert " report = ~" in priced.line(2, 1.0)
