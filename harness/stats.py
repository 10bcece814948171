"""Statistics of stored trials: the paper's metric and the honest companions it lacks.

Per cell, searcher and target:

- ``mean`` / ``median`` cycles to the target. A run that never reached it is *censored*: it
  counts at its budget in the mean (which then is a lower bound, flagged ``censored``) and as
  +inf in the median (so a median past the budget reads "censored", not a number).
- ``normalised``: mean cycles / n_config, the paper's plotted metric (Eq. 2).
- ``success_rate``: the fraction of runs that reached the target within the budget.
- ``ert``: expected running time, sum over runs of min(RT, budget) divided by the number of
  successes (Hansen et al., COCO): the cycles spent per success, restarts of failed runs
  included. With no success it is +inf.
- ``mean_ci``: a bootstrap 95% confidence interval for the mean (BCa, scipy.stats.bootstrap),
  seeded from the group's names, so the same data always give the same interval.
- ``K``: how many configurations meet the target (ties): random and grid search depend on it.

Between searchers: the speed-up ``mean(other) / mean(reference)`` (how many times more cycles
the other needs), with a paired bootstrap CI: trials of one cell and index share the world and
heuristic instance, so they are resampled together.

Over targets and cells: runtime ECDFs (the fraction of (trial, target) pairs solved by
x * n_config cycles) and anytime curves (mean, median and quartiles of the best-so-far cost
against cycles) from the stored traces.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from harness.specs import digest
from harness.store import cell_label as _cell_label
from harness.store import searcher_label as _searcher_label
from harness.trial import TrialResult

CONFIDENCE = 0.95
N_RESAMPLES = 9999
REFERENCE = "rrhc"


# -- the plain numbers --------------------------------------------------------------------------


def success_rate(hits: Sequence[bool]) -> float:
    hits = np.asarray(hits, dtype=bool)
    return float(hits.mean()) if hits.size else float("nan")


def ert(runtimes: Sequence[float], hits: Sequence[bool], budgets: Sequence[float] | float) -> float:
    """Expected running time: sum of min(RT, budget) over all runs / number of successes.

    ``runtimes`` of censored runs may be anything (their budget is used); +inf with no success.
    """
    rt = np.asarray(runtimes, dtype=float)
    hits = np.asarray(hits, dtype=bool)
    budget = np.broadcast_to(np.asarray(budgets, dtype=float), rt.shape)
    if not rt.size:
        return float("nan")
    spent = np.where(hits, np.minimum(rt, budget), budget).sum()
    n = int(hits.sum())
    return float(spent / n) if n else math.inf


def censored_median(runtimes: Sequence[float], hits: Sequence[bool]) -> float:
    """The median with censored runs as +inf: a number only if the middle run succeeded."""
    rt = np.where(np.asarray(hits, dtype=bool), np.asarray(runtimes, dtype=float), np.inf)
    if not rt.size:
        return float("nan")
    srt = np.sort(rt)
    n = len(srt)
    lo, hi = srt[(n - 1) // 2], srt[n // 2]
    return float((lo + hi) / 2) if np.isfinite(hi) else math.inf


def _seed(key: Any) -> int:
    return int(digest(key, 15), 16)


def _rng(key: Any) -> dict:
    """scipy >= 1.15 takes ``rng``; older releases ``random_state``: the same seeded generator."""
    import inspect

    from scipy import stats

    gen = np.random.default_rng(_seed(key))
    if "rng" in inspect.signature(stats.bootstrap).parameters:
        return {"rng": gen}
    return {"random_state": gen}


def bootstrap_ci(
    x: Sequence[float],
    key: Any = 0,
    statistic: Callable = np.mean,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
) -> tuple[float, float]:
    """A bootstrap CI of ``statistic`` (BCa; percentile where BCa is undefined), seeded by ``key``.

    Fewer than two values give (nan, nan); identical values give (x, x).
    """
    from scipy import stats

    x = np.asarray(x, dtype=float)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return (float("nan"), float("nan"))
    if np.ptp(x) == 0:
        v = float(statistic(x))
        return (v, v)
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = stats.bootstrap(
                (x,),
                statistic,
                vectorized=True,
                axis=-1,
                confidence_level=confidence,
                n_resamples=n_resamples,
                method=method,
                **_rng(key),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            return (lo, hi)
    return (float("nan"), float("nan"))


def _ratio_of_means(a, b, axis=-1):
    return np.mean(a, axis=axis) / np.mean(b, axis=axis)


def ratio_ci(
    a: Sequence[float],
    b: Sequence[float],
    key: Any = 0,
    paired: bool = True,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
) -> tuple[float, tuple[float, float]]:
    """``mean(a) / mean(b)`` and its bootstrap CI; ``paired`` resamples (a_i, b_i) together."""
    from scipy import stats

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if not a.size or not b.size or b.mean() <= 0:
        return float("nan"), (float("nan"), float("nan"))
    ratio = float(a.mean() / b.mean())
    if min(a.size, b.size) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return ratio, ((ratio, ratio) if a.size >= 2 else (float("nan"), float("nan")))
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = stats.bootstrap(
                (a, b),
                _ratio_of_means,
                vectorized=True,
                paired=paired,
                axis=-1,
                confidence_level=confidence,
                n_resamples=n_resamples,
                method=method,
                **_rng(key),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            return ratio, (lo, hi)
    return ratio, (float("nan"), float("nan"))


# -- grouping stored trials -----------------------------------------------------------------


def _parts(t) -> tuple[TrialResult, str, str, bool, dict]:
    """(result, searcher label, cell label, ok, config) of a StoredTrial or a bare TrialResult."""
    if hasattr(t, "result"):
        return t.result, t.searcher_label, t.cell_label, t.ok, t.config
    r: TrialResult = t
    return (
        r,
        _searcher_label(r.searcher, r.searcher_options),
        _cell_label(r.cell),
        r.error is None,
        {},
    )


@dataclass
class TargetStats:
    """One row of the statistics table: a cell, a searcher, a target."""

    suite: str
    scenario: str
    cell: dict[str, Any]
    cell_label: str
    searcher: str
    target: str
    n_config: int
    budget: int
    config: dict[str, Any]
    trials: int
    failed: int
    successes: int
    mean: float
    mean_ci: tuple[float, float]
    median: float
    ert: float
    K: list[int]
    target_values: np.ndarray = field(repr=False)
    runtimes: np.ndarray = field(repr=False)  # min(RT, budget) per ok trial
    hits: np.ndarray = field(repr=False)
    trial_index: np.ndarray = field(repr=False)

    @property
    def censored(self) -> bool:
        return bool((~self.hits).any())

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")

    @property
    def normalised(self) -> float:
        return self.mean / self.n_config

    @property
    def normalised_ci(self) -> tuple[float, float]:
        return (self.mean_ci[0] / self.n_config, self.mean_ci[1] / self.n_config)

    @property
    def K_text(self) -> str:
        if not self.K:
            return "?"
        return str(self.K[0]) if len(self.K) == 1 else f"{self.K[0]}-{self.K[-1]}"

    @property
    def group(self) -> tuple[str, str, str, str]:
        return (self.suite, self.scenario, self.cell_label, self.target)


@dataclass
class Speedup:
    suite: str
    scenario: str
    cell_label: str
    target: str
    searcher: str
    reference: str
    ratio: float
    ci: tuple[float, float]
    pairs: int
    rough: bool  # a side had censored runs: the ratio is one of lower bounds


def target_stats(
    trials: Iterable, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES
) -> list[TargetStats]:
    """Statistics per (suite, scenario, cell, searcher, target), in first-seen order.

    Failed trials (a plugin raised) are counted in ``failed`` and left out of everything else.
    """
    groups: dict[tuple, list] = defaultdict(list)
    meta: dict[tuple, tuple] = {}
    for t in trials:
        r, slabel, clabel, ok, config = _parts(t)
        for label in r.targets:
            key = (r.suite, r.scenario, clabel, slabel, label)
            groups[key].append((r, ok))
            meta.setdefault(key, (r, config))
    out = []
    for key, members in groups.items():
        suite, scenario, clabel, slabel, label = key
        first, config = meta[key]
        ok = [r for r, good in members if good]
        rt = np.array(
            [
                r.targets[label].cycles if r.targets[label].cycles is not None else r.budget
                for r in ok
            ],
            dtype=float,
        )
        hits = np.array([r.targets[label].cycles is not None for r in ok], dtype=bool)
        budgets = np.array([r.budget for r in ok], dtype=float)
        ks = sorted({int(r.targets[label].K) for r in ok if r.targets[label].K is not None})
        mean = float(rt.mean()) if rt.size else float("nan")
        out.append(
            TargetStats(
                suite=suite,
                scenario=scenario,
                cell=dict(first.cell),
                cell_label=clabel,
                searcher=slabel,
                target=label,
                n_config=int(first.n_config),
                budget=int(first.budget),
                config=config,
                trials=len(ok),
                failed=len(members) - len(ok),
                successes=int(hits.sum()),
                mean=mean,
                mean_ci=bootstrap_ci(
                    rt, key=list(key), confidence=confidence, n_resamples=n_resamples
                ),
                median=censored_median(rt, hits),
                ert=ert(rt, hits, budgets),
                K=ks,
                target_values=np.array([r.targets[label].value for r in ok], dtype=float),
                runtimes=rt,
                hits=hits,
                trial_index=np.array([r.trial for r in ok], dtype=int),
            )
        )
    return out


def speedups(
    stats: Sequence[TargetStats],
    reference: str | None = REFERENCE,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
) -> list[Speedup]:
    """Each searcher's mean cycles over the reference's, per cell and target, paired by trial.

    The reference is ``rrhc`` when the cell has it, else the cell's first searcher.
    """
    by_group: dict[tuple, list[TargetStats]] = defaultdict(list)
    for s in stats:
        by_group[s.group].append(s)
    out = []
    for group, rows in by_group.items():
        ref = next((r for r in rows if r.searcher == reference), rows[0])
        for r in rows:
            if r is ref or not r.trials or not ref.trials:
                continue
            ra = dict(zip(r.trial_index.tolist(), r.runtimes.tolist(), strict=True))
            rb = dict(zip(ref.trial_index.tolist(), ref.runtimes.tolist(), strict=True))
            common = sorted(set(ra) & set(rb))
            a = np.array([ra[i] for i in common])
            b = np.array([rb[i] for i in common])
            ratio, ci = ratio_ci(
                a,
                b,
                key=[*group, r.searcher, ref.searcher],
                paired=True,
                confidence=confidence,
                n_resamples=n_resamples,
            )
            out.append(
                Speedup(
                    *group[:2],
                    group[2],
                    group[3],
                    r.searcher,
                    ref.searcher,
                    ratio,
                    ci,
                    len(common),
                    r.censored or ref.censored,
                )
            )
    return out


# -- curves --------------------------------------------------------------------------------------


@dataclass
class Ecdf:
    """Fraction of (trial, target) pairs solved within x (cycles / n_config, or cycles)."""

    x: np.ndarray
    y: np.ndarray
    pairs: int


def runtime_ecdf(stats: Iterable[TargetStats], normalise: bool = True) -> Ecdf:
    """Pool the rows given (e.g. one searcher over a scenario's cells and targets)."""
    xs, pairs = [], 0
    for s in stats:
        pairs += s.trials
        solved = s.runtimes[s.hits]
        xs.append(solved / s.n_config if normalise else solved)
    x = np.sort(np.concatenate(xs)) if xs else np.zeros(0)
    y = np.arange(1, len(x) + 1) / pairs if pairs else np.zeros(0)
    return Ecdf(x, y, pairs)


@dataclass
class Anytime:
    """Best-so-far cost against cycles over a set of trials."""

    cycles: np.ndarray
    mean: np.ndarray
    median: np.ndarray
    q25: np.ndarray
    q75: np.ndarray
    trials: int


def cycle_grid(max_cycles: int, points: int = 200) -> np.ndarray:
    """Log-spaced integer cycles from 1 to ``max_cycles``."""
    return np.unique(np.geomspace(1, max(1, max_cycles), points).astype(np.int64))


def best_so_far(trace: Sequence[tuple[int, float]], grid: np.ndarray) -> np.ndarray:
    """The trace (improvements only) read at ``grid``: NaN before the first evaluation.

    A run that stopped early keeps its last best: it would not have got worse.
    """
    if not trace:
        return np.full(len(grid), np.nan)
    tc = np.array([c for c, _ in trace], dtype=np.int64)
    tv = np.array([v for _, v in trace], dtype=float)
    idx = np.searchsorted(tc, grid, side="right") - 1
    out = np.where(idx >= 0, tv[np.clip(idx, 0, None)], np.nan)
    return out


def anytime(traces: Sequence[Sequence[tuple[int, float]]], grid: np.ndarray) -> Anytime:
    if not traces:
        nan = np.full(len(grid), np.nan)
        return Anytime(grid, nan, nan, nan, nan, 0)
    m = np.vstack([best_so_far(t, grid) for t in traces])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns before cycle 1
        return Anytime(
            grid,
            np.nanmean(m, axis=0),
            np.nanmedian(m, axis=0),
            np.nanpercentile(m, 25, axis=0),
            np.nanpercentile(m, 75, axis=0),
            len(traces),
        )
