"""Statistics as text: the one number formatter, the texts of each statistic, and the run table.

``hillbench run`` prints :func:`format_table`; the report (``harness/report/document.py``, and its
closed-loop section ``harness/report/drives.py``) builds its tables from the same texts, so the
terminal and the report print the same digits for the same statistic. The numbers themselves
come from ``harness/report/stats.py``; the labels (searcher, cell, corridor, resolution) from
``harness/store/database.py``.

Design notes: docs/design-notes.md, `harness.report.text`.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from harness.report.stats import (
    REFERENCE,
    DriveStats,
    Speedup,
    TargetStats,
    collapse_coincident,
    drive_stats,
    is_drive,
    speedups,
    target_stats,
    trial_key,
)

LOWER = "≥"
INF = "∞"


# -- numbers -------------------------------------------------------------------------------------


def _exact(n: int) -> str:
    """An integer in four significant digits, rounded without floats (so any size prints)."""
    sign, n = ("-" if n < 0 else ""), abs(n)
    if n < 100_000:
        return sign + str(n)
    d = len(str(n))
    q = (n + 5 * 10 ** (d - 5)) // 10 ** (d - 4)
    if q == 10_000:  # 99995.. rounds up a digit
        q, d = 1000, d + 1
    mant = f"{q // 1000}.{q % 1000:03d}".rstrip("0").rstrip(".")
    return f"{sign}{mant}e{d - 1}"


def fmt(x: float | int | None) -> str:
    """The number formatter of the table and the report: four significant digits.

    ``1.887e6`` from 1e5 up and below 1e-3, ``8930`` and ``83.33`` in between, ``-`` for none
    or NaN, ``∞`` for infinity.
    """
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return _exact(int(x))
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return INF if x > 0 else "-" + INF
    a = abs(x)
    if a == 0:
        return "0"
    if a >= 1e5 or a < 1e-3:
        mant, exp = f"{x:.3e}".split("e")
        mant = mant.rstrip("0").rstrip(".")
        return f"{mant}e{int(exp)}"
    if a >= 1000:
        return f"{x:.0f}"
    return f"{x:.4g}"


def fmt_log10(v: float) -> str:
    """A positive number given by its log10, for ratios beyond a float's range (1.5e-720)."""
    if math.isnan(v):
        return "-"
    if -300 < v < 300:
        return fmt(10**v)
    exp = math.floor(v)
    mant = 10 ** (v - exp)
    if round(mant, 3) >= 10:
        mant, exp = mant / 10, exp + 1
    return f"{mant:.3f}".rstrip("0").rstrip(".") + f"e{exp}"


def interval(ci: tuple[float, float]) -> str:
    """`` [lo, hi]``, or nothing when there is no interval."""
    lo, hi = ci
    if math.isnan(lo) or math.isnan(hi):
        return ""
    return f" [{fmt(lo)}, {fmt(hi)}]"


def percent(p: float) -> str:
    return "-" if math.isnan(p) else f"{100 * p:.3g}%"


# -- the texts of one row -----------------------------------------------------------------------


def target_text(s: TargetStats) -> str:
    """``0``, or ``0, 0.05`` when targets coincide (one row stands for both)."""
    return ", ".join(s.targets)


def K_text(s: TargetStats) -> str:
    if not s.K:
        return "unknown"
    return str(s.K[0]) if len(s.K) == 1 else f"{s.K[0]}-{s.K[-1]}"


def searcher_text(s: TargetStats) -> str:
    """The searcher, marked ``(exact)`` / ``(part exact)`` where run lengths were computed."""
    mark = {"simulated": "", "exact": " (exact)", "mixed": " (part exact)"}[s.run_length]
    return s.searcher + mark


def budget_text(s: TargetStats) -> str:
    budgets = sorted({int(b) for b in s.budgets.tolist()}) or [s.budget]
    if len(budgets) == 1:
        return fmt(budgets[0])
    return f"{fmt(budgets[0])}-{fmt(budgets[-1])}"


def mean_text(s: TargetStats, ci: bool = False) -> str:
    """The mean cycles: with its interval when measured, a lower bound with the budget if not."""
    if not s.trials:
        return "-"
    if s.censored:
        return f"{LOWER}{fmt(s.mean)} (budget {budget_text(s)})"
    return fmt(s.mean) + (interval(s.mean_ci) if ci else "")


def median_text(s: TargetStats) -> str:
    if not s.trials:
        return "-"
    if math.isinf(s.median):
        return f">{budget_text(s)} (budget)"
    return fmt(s.median)


def per_config_text(s: TargetStats, ci: bool = False) -> str:
    """mean / n_config (the paper's metric); a lower bound when censored, any n_config."""
    if not s.trials:
        return "-"
    text = fmt_log10(s.log10_normalised) if s.mean > 0 else fmt(0.0)
    if s.censored:
        cap = fmt_log10(math.log10(max(s.budget, 1)) - s.log10_n_config)
        return f"{LOWER}{text} (budget {cap})"
    if ci and s.n_config < 2**1000:
        return text + interval(s.normalised_ci)
    return text


def ert_text(s: TargetStats, ci: bool = False) -> str:
    if not s.trials:
        return "-"
    if math.isinf(s.ert):
        return f"{INF} (none reached)"
    if not ci:
        return fmt(s.ert)
    lo, hi = s.ert_ci
    if math.isnan(lo):
        return fmt(s.ert)
    return f"{fmt(s.ert)} [{fmt(lo)}, {fmt(hi)}]"


def proportion_text(k: int, n: int, failed: int = 0, ci: tuple[float, float] | None = None) -> str:
    """``8/10``, with ``ci`` (a Wilson interval) ``8/10 (80%) [49%, 94.3%]``; ``(+1 failed)``."""
    text = f"{k}/{n}"
    if ci is not None and n:
        text += f" ({percent(k / n)}) [{percent(ci[0])}, {percent(ci[1])}]"
    if failed:
        text += f" (+{failed} failed)"
    return text


def success_text(s: TargetStats, ci: bool = False) -> str:
    return proportion_text(s.successes, s.trials, s.failed, s.success_ci if ci else None)


def speedup_text(u: Speedup | None, ci: bool = False) -> str:
    """``4.167x`` (of means), ``4.167x ERT`` (of ERTs: a side censored), ``≥…x`` (none reached)."""
    if u is None or math.isnan(u.ratio):
        return "-"
    if u.lower_bound:
        return f"{LOWER}{fmt(u.ratio)}x ERT (none reached)"
    text = f"{fmt(u.ratio)}x" + (" ERT" if u.kind == "ERT" else "")
    return text + (interval(u.ci) if ci else "")


# -- the texts of one closed-loop row ----------------------------------------------------------


def reached_text(g: DriveStats, ci: bool = False) -> str:
    """Drives that reached the end: ``2/3``, with ``ci`` its Wilson interval."""
    return proportion_text(g.reached, g.n, g.failed, g.success_ci if ci else None)


def progress_text(g: DriveStats) -> str:
    """Mean progress as a fraction of the finish distance, and in metres: ``0.6667 (2.333 m)``."""
    if not g.n:
        return "-"
    return f"{fmt(g.progress)} ({fmt(g.progress_m)} m)"


def regret_text(g: DriveStats, q: float) -> str:
    """A quantile of the per-step regret over every step of the drives."""
    return fmt(g.regret_quantile(q))


def drift_text(g: DriveStats) -> str:
    """Plan/plant drift over every step of the drives, in mm: ``6.812 (max 34.1)``; ``-``
    without a plant."""
    if not g.drifts.size:
        return "-"
    return f"{fmt(1e3 * g.drifts.mean())} (max {fmt(1e3 * g.drifts.max())})"


# -- notes shared by the table and the report ------------------------------------------------------


def coincidence_notes(rows: Sequence[TargetStats]) -> list[str]:
    """One sentence per scenario whose cells have coincident targets (rows already collapsed)."""
    all_cells: dict[tuple[str, str], list[str]] = {}
    seen: dict[tuple[str, str, tuple[str, ...]], list[str]] = {}
    for s in rows:
        cells = all_cells.setdefault((s.suite, s.scenario), [])
        if s.cell_label not in cells:
            cells.append(s.cell_label)
        if s.same_as:
            cells = seen.setdefault((s.suite, s.scenario, s.targets), [])
            if s.cell_label not in cells:
                cells.append(s.cell_label)
    out = []
    for (suite, scenario, targets), cells in seen.items():
        names = " and ".join(", ".join(targets).rsplit(", ", 1))
        where = (
            f"every cell of {scenario}"
            if cells == all_cells[(suite, scenario)]
            else f"{scenario} {', '.join(cells)}"
        )
        out.append(
            f"Targets {names} coincide in {where}: the same K configurations meet them and "
            "every trial reached them at the same cycle, so they are shown once."
        )
    return out


def legend_notes(rows: Sequence[TargetStats]) -> list[str]:
    out = [
        f"{REFERENCE} speed-up = a searcher's cycles / {REFERENCE}'s on the same cell and target, "
        "paired by trial (same world and heuristic instance)."
    ]
    if any(s.censored for s in rows):
        out.append(
            f"{LOWER} : some runs did not reach the target within the budget (censored, counted "
            "at the budget): the mean is a lower bound and the median, when the middle run is "
            "censored, is past the budget. ERT = cycles spent over all runs / successes, an "
            f"estimate also with censored runs ({INF}: none reached). A speed-up marked ERT is "
            "the ratio of ERTs, because a side was censored."
        )
    if any(not s.K for s in rows if s.trials):
        out.append("K unknown: the configurations meeting the target were not counted.")
    if any(s.exact for s in rows):
        out.append(
            "(exact): the cycles were computed from the searcher's closed form instead of "
            "simulated (run_length): grid refinement's visiting order gives them trial by trial, "
            "random search's first-hit law in distribution; tests hold both to simulation."
        )
    return out


# -- the run table ------------------------------------------------------------------------------


def table_rows(trials: Iterable[Any]) -> tuple[list[TargetStats], dict[tuple, Speedup]]:
    """The statistics rows (coincident targets collapsed) and their speed-ups, by row key."""
    rows = collapse_coincident(target_stats(trials))
    ups = {(u.suite, u.scenario, u.cell_label, u.target, u.searcher): u for u in speedups(rows)}
    return rows, ups


def speedup_of(ups: dict[tuple, Speedup], s: TargetStats) -> Speedup | None:
    return ups.get((s.suite, s.scenario, s.cell_label, s.target, s.searcher))


def format_table(trials: Iterable[Any]) -> str:
    """The table ``hillbench run`` prints: per cell, target and searcher, the run's statistics.

    ``trials``: TrialResults or StoredTrials.
    """
    trials = list(trials)
    drives = drive_stats(trials)
    if drives:  # closed-loop drives: a table of their own, failed ones counted there
        cells = {(g.suite, g.scenario, g.cell_label, g.searcher) for g in drives}
        rest = [t for t in trials if not is_drive(t) and trial_key(t) not in cells]
        return "\n\n".join(([format_table(rest)] if rest else []) + [format_drive_table(drives)])
    rows, ups = table_rows(trials)
    head = [
        "scenario",
        "cell",
        "target",
        "searcher",
        "n_config",
        "K",
        "success",
        "mean",
        "median",
        "mean/n_config",
        "ERT",
        f"{REFERENCE} speed-up",
    ]
    lines = [head]
    for s in rows:
        lines.append(
            [
                s.scenario,
                s.cell_label,
                target_text(s),
                searcher_text(s),
                fmt(s.n_config),
                K_text(s),
                success_text(s),
                mean_text(s),
                median_text(s),
                per_config_text(s),
                ert_text(s),
                speedup_text(speedup_of(ups, s)),
            ]
        )
    out = _columns(lines)
    out += [textwrap.fill(n, 100) for n in coincidence_notes(rows) + legend_notes(rows)]
    return "\n".join(out)


def format_drive_table(drives: Sequence[DriveStats]) -> str:
    """The table ``hillbench run`` prints for closed-loop drives, per cell and searcher, in the
    texts of the report's closed-loop table (``harness/report/drives.py``)."""
    drift = any(g.drifts.size for g in drives)  # some drove a plant (closed_loop.plant)
    lines = [
        ["scenario", "cell", "searcher", "cycles/step", "reached the end", "mean progress", "steps"]
        + (["drift mm/step"] if drift else [])
    ]
    for g in drives:
        lines.append(
            [
                g.scenario,
                g.cell_label,
                g.searcher,
                fmt(g.cycles_per_step),
                reached_text(g),
                progress_text(g),
                fmt(g.steps),
                *([drift_text(g)] if drift else []),
            ]
        )
    out = _columns(lines)
    note = (
        "closed-loop drives; mean progress: the fraction of the finish distance (1 = reached) "
        "and metres along the centreline"
    )
    if drift:
        note += "; drift: how far the plant drove from the plan, mm a step, mean (max)"
    out.append(textwrap.fill(note, 100))
    return "\n".join(out)


def _columns(lines: list[list[str]]) -> list[str]:
    """Rows as left-aligned columns, the first a header underlined with dashes."""
    widths = [max(len(str(row[i])) for row in lines) for i in range(len(lines[0]))]
    out = []
    for n, row in enumerate(lines):
        out.append("  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if n == 0:
            out.append("  ".join("-" * w for w in widths))
    return out
