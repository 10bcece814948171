"""What ``hillbench report`` costs: the model the estimate before a run adds for the report.

The commands pass :func:`report_seconds` to :func:`harness.suite.estimate.summarize_suites`
(the suite package knows nothing of the report's figures).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

from harness.report.figures import ecdf_panels
from harness.specs import TrialSpec

#: the report's cost on one idle core, fitted to the report's own time in `hillbench run`
#: (nearly idle) on quick, paper-real-world, paper-systematic (at 5 and 100 trials) and bbob:
#: a fixed part (imports, the document);
REPORT_FIXED_S = 1.5
#: a part per trial (loading, tables, ECDF data): paper-systematic at 100 trials took 7.2 s
#: more than at 5;
REPORT_PER_TRIAL_S = 0.0011
#: a part per ECDF panel (matplotlib's drawing, log ticks and legend): paper-systematic's 50
#: panels about 15 s;
REPORT_PER_PANEL_S = 0.31
#: a part per statistic, an open-loop searcher's cell and target (its bootstraps): bbob's 1,080
#: about 13 s. A model per cell alone had put bbob (72 cells, 9 pooled panels) at 88 s for
#: 26.7 s;
REPORT_PER_STAT_S = 0.012
#: and a closed-loop cell (its drives share a table and figures per corridor and control):
#: closed-loop-physics, 44 cells and 1,200 trials, took 8.1 s
REPORT_PER_DRIVE_CELL_S = 0.12


def report_work(specs: Iterable[TrialSpec]) -> tuple[int, int, int, int]:
    """What the report's time goes with: trials, ECDF panels, statistics, closed-loop cells."""
    trials = 0
    open_cells: dict[str, set[str]] = defaultdict(set)  # scenario -> its open-loop cells
    targets: dict[str, int] = defaultdict(int)  # scenario -> its most targets
    stats: dict[tuple[str, str, str], int] = {}  # (scenario, cell, searcher) -> targets
    drive_cells: set[tuple[str, str]] = set()
    for spec in specs:
        trials += 1
        scenario, cell = spec.cell.scenario, spec.cell.label
        if spec.cell.closed_loop is not None:
            drive_cells.add((scenario, cell))
            continue
        open_cells[scenario].add(cell)
        targets[scenario] = max(targets[scenario], len(spec.cell.targets))
        stats[scenario, cell, spec.searcher.label] = len(spec.cell.targets)
    panels = sum(ecdf_panels(len(cells), targets[s]) for s, cells in open_cells.items())
    return trials, panels, sum(stats.values()), len(drive_cells)


def report_seconds(specs: Iterable[TrialSpec]) -> float:
    """The report's expected seconds on one idle core for the trials ``specs`` (``REPORT_*``)."""
    trials, panels, stats, drive_cells = report_work(specs)
    return (
        REPORT_FIXED_S
        + REPORT_PER_TRIAL_S * trials
        + REPORT_PER_PANEL_S * panels
        + REPORT_PER_STAT_S * stats
        + REPORT_PER_DRIVE_CELL_S * drive_cells
    )
