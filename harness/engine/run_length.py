"""Exact run lengths: a trial's cycles to its targets computed from the searcher's closed form.

A searcher that knows when it would first propose any of a set of configurations offers
``exact_visits`` (:class:`harness.protocols.ExactRun`). For such a searcher, in a cell whose
``run_length`` asks for it (:func:`uses_exact`), the trial is not simulated: the harness
lists the configurations that meet the loosest target (:func:`marked`, from the cost table
or the heuristic's ``configurations_at_most``), cheapest first, asks the searcher when it
proposes them, and derives each target's cycles, the best cost and its trace exactly as the
search loop would have counted them. The result says ``run_length = "exact"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness.registry.registry import PluginError, plugin_call
from harness.results import TargetResult
from harness.specs import CellSpec

#: the most configurations meeting a target that an exact run length lists
MARKED_LIMIT = 1 << 20
#: the largest budget an exact run length takes (its cycles are int64 sums)
MAX_EXACT_BUDGET = 2**62


def uses_exact(cell: CellSpec, searcher: object, n_config: int) -> bool:
    """Whether a trial of ``cell`` by ``searcher`` gets an exact run length
    (:meth:`harness.specs.CellSpec.exact_for`, the one place it is decided)."""
    return cell.exact_for(searcher, n_config)


@dataclass
class ExactOutcome:
    """What :func:`exact_trial` measured, in the search loop's terms."""

    budget: int
    cycles: int
    best: float
    distinct: int
    exhausted: bool
    trace: list[tuple[int, float]] = field(default_factory=list)


def marked(parts, thresholds: list[float], where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, costs)``: every configuration costing at most the loosest threshold, cheapest
    first (ties by flat code), so each target's set is a prefix. Costs are the harness's own
    (the table, or the evaluation the search loop uses), so a prefix is exactly the set the
    loop would judge to meet the target."""
    space, loosest = parts.space, max(thresholds)
    if not space.flat_fits:
        raise PluginError(
            f"{where}: an exact run length needs a space with a flat index (n_config <= 2**62, "
            f'this one has {space.n_config:.3e}); use run_length = "simulate"'
        )
    if parts.table is not None:
        costs = parts.table.costs
        flats = np.flatnonzero(costs <= loosest)
        if len(flats) > MARKED_LIMIT:
            raise _too_many(where, len(flats))
        order = np.lexsort((flats, costs[flats]))
        return space.unflat(flats[order]), costs[flats[order]]
    enumerate_ = getattr(parts.heuristic, "configurations_at_most", None)
    if not callable(enumerate_):
        raise PluginError(
            f"{where}: an exact run length needs the configurations that meet a target: the "
            f"space was not tabulated and the heuristic has no configurations_at_most(); "
            f'use run_length = "simulate"'
        )
    rows = plugin_call(
        f"{where}: heuristic configurations_at_most()",
        enumerate_,
        loosest,
        MARKED_LIMIT,
        kind="heuristic",
    )
    if rows is None:
        raise _too_many(where, None)
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, space.ndim)
    costs, _ = parts.evaluation(rows)
    keep = costs <= loosest  # the harness's own costs decide, as in the search loop
    rows, costs = rows[keep], costs[keep]
    flats = space.flat(rows)
    order = np.lexsort((flats, costs))
    if len(np.unique(flats)) != len(flats):
        raise PluginError(f"{where}: heuristic configurations_at_most() repeated a configuration")
    return rows[order], costs[order]


def _too_many(where: str, k: int | None) -> PluginError:
    many = f"{k:,}" if k is not None else f"more than {MARKED_LIMIT:,}"
    return PluginError(
        f"{where}: {many} configurations meet the loosest target, more than an exact run length "
        f'lists ({MARKED_LIMIT:,}); tighten the target or use run_length = "simulate"'
    )


def exact_trial(parts, targets: list[TargetResult], budget: int, names: tuple[str, str]):
    """Fill ``targets[i].cycles`` from the searcher's exact run and return the outcome."""
    s_name = names[0]
    where = f"searcher {s_name!r}"
    thresholds = [t.value + t.tol for t in targets]
    rows, costs = marked(parts, thresholds, where)
    counts = [int(np.searchsorted(costs, thr, side="right")) for thr in thresholds]
    for t, k in zip(targets, counts, strict=True):
        if t.K is not None and k != t.K:
            raise PluginError(
                f"{where}: {k} configurations meet target {t.label}, but K = {t.K} was counted; "
                f"the heuristic's configurations_at_most() and count_at_most() disagree"
            )
    if budget > MAX_EXACT_BUDGET:
        raise PluginError(
            f"{where}: an exact run length counts cycles in int64; the budget {budget} is "
            f"over 2**62: lower it"
        )
    # a target nothing meets (K = 0) never stops the run: it ends at the budget
    run = plugin_call(
        f"{where} exact_visits()",
        parts.searcher.exact_visits,
        rows,
        min(counts),
        int(budget),
        kind="searcher",
    )
    cycles = np.asarray(run.cycles, dtype=np.int64)
    visited = np.asarray(run.rows, dtype=np.int64)
    end = int(run.end)
    if (
        cycles.shape != visited.shape
        or cycles.ndim != 1
        or (len(cycles) and (cycles[0] < 1 or cycles[-1] > end or (np.diff(cycles) <= 0).any()))
        or (len(visited) and (visited.min() < 0 or visited.max() >= len(rows)))
        or not 0 <= end <= budget
    ):
        raise PluginError(
            f"{where} exact_visits() returned visits that are not increasing cycles within "
            f"1..{end} of rows of the {len(rows)} configurations given (end {end}, budget {budget})"
        )
    for t, k in zip(targets, counts, strict=True):
        hit = np.flatnonzero(visited < k)
        t.cycles = int(cycles[hit[0]]) if len(hit) else None
    outcome = ExactOutcome(
        budget=int(budget),
        cycles=end,
        best=float("nan"),
        distinct=int(run.distinct),
        exhausted=bool(run.exhausted),
    )
    if len(visited):  # best so far among the marked: exact below the loosest target
        run_min = np.minimum.accumulate(costs[visited])
        better = np.flatnonzero(np.concatenate(([True], run_min[1:] < run_min[:-1])))
        outcome.trace = [(int(cycles[i]), float(run_min[i])) for i in better]
        outcome.best = float(run_min[-1])
    return outcome
