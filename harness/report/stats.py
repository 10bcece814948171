"""Statistics of stored trials: the paper's metric and the censoring-aware companions it lacks.

Design notes: docs/design-notes.md, `harness.report.stats`.
"""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from harness.results import TrialResult
from harness.specs import cell_label as _cell_label
from harness.specs import corridor_label, resolution_label, seed_of
from harness.specs import options_label as _searcher_label

CONFIDENCE = 0.95
N_RESAMPLES = 9999
REFERENCE = "rrhc"
NAN_PAIR = (float("nan"), float("nan"))


# -- the plain numbers --------------------------------------------------------------------------


def success_rate(hits: Sequence[bool]) -> float:
    hits = np.asarray(hits, dtype=bool)
    return float(hits.mean()) if hits.size else float("nan")


def wilson_ci(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (sound at 0 and n successes too)."""
    if n <= 0:
        return NAN_PAIR
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # exact at the ends: 0 and n successes give 0 and 1 without rounding dust
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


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


def _rng(key: Any) -> dict:
    """scipy >= 1.15 takes ``rng``; older releases ``random_state``: the same seeded generator."""
    import inspect

    from scipy import stats

    gen = np.random.default_rng(seed_of(key))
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

    x = np.asarray(x, dtype=float)
    if x.size < 2 or not np.all(np.isfinite(x)):
        return NAN_PAIR
    if np.ptp(x) == 0:
        v = float(statistic(x))
        return (v, v)
    return _bootstrap((x,), statistic, key, confidence, n_resamples)


def _bootstrap(
    data: tuple, statistic: Callable, key: Any, confidence: float, n_resamples: int, **options
) -> tuple[float, float]:
    """scipy's bootstrap CI of ``statistic`` over ``data``, seeded by ``key``: BCa, else the
    percentile interval where BCa is undefined, else (nan, nan)."""
    from scipy import stats

    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = stats.bootstrap(
                data,
                statistic,
                vectorized=True,
                axis=-1,
                confidence_level=confidence,
                n_resamples=n_resamples,
                method=method,
                **options,
                **_rng(key),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(lo) and np.isfinite(hi):
            return (lo, hi)
    return NAN_PAIR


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

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if not a.size or not b.size or b.mean() <= 0:
        return float("nan"), NAN_PAIR
    ratio = float(a.mean() / b.mean())
    if min(a.size, b.size) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return ratio, ((ratio, ratio) if a.size >= 2 else NAN_PAIR)
    return ratio, _bootstrap((a, b), _ratio_of_means, key, confidence, n_resamples, paired=paired)


def _ert_of_resamples(spent: np.ndarray, hits: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """ERT of every resample (rows of ``idx``): +inf where a resample holds no success."""
    s = spent[idx].sum(axis=-1)
    n = hits[idx].sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.inf)


def _percentiles(values: np.ndarray, confidence: float) -> tuple[float, float]:
    """The percentile interval without interpolating (so +inf stays +inf, never NaN)."""
    alpha = (1 - confidence) / 2
    lo = float(np.quantile(values, alpha, method="inverted_cdf"))
    hi = float(np.quantile(values, 1 - alpha, method="inverted_cdf"))
    return (lo, hi)


def ert_ci(
    runtimes: Sequence[float],
    hits: Sequence[bool],
    budgets: Sequence[float] | float,
    key: Any = 0,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
) -> tuple[float, float]:
    """The bootstrap percentile interval of the ERT (runs resampled); (nan, nan) below 2 runs."""
    rt = np.asarray(runtimes, dtype=float)
    h = np.asarray(hits, dtype=bool)
    if rt.size < 2 or not h.any():
        return NAN_PAIR
    budget = np.broadcast_to(np.asarray(budgets, dtype=float), rt.shape)
    spent = np.where(h, np.minimum(rt, budget), budget)
    idx = np.random.default_rng(seed_of(key)).integers(0, rt.size, size=(n_resamples, rt.size))
    return _percentiles(_ert_of_resamples(spent, h, idx), confidence)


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


def trial_key(t) -> tuple[str, str, str, str]:
    """(suite, scenario, cell label, searcher label): the group a trial's statistics are in."""
    r, slabel, clabel, _, _ = _parts(t)
    return (r.suite, r.scenario, clabel, slabel)


@dataclass(eq=False)
class TargetStats:
    """One row of the statistics table: a cell, a searcher, a target.

    ``same_as`` lists the further targets that coincide with this one (same K, same first hit
    in every trial of every searcher of the cell): one row stands for all of them.
    """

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
    median: float
    ert: float
    K: list[int]
    target_values: np.ndarray = field(repr=False)
    runtimes: np.ndarray = field(repr=False)  # min(RT, budget) per ok trial
    hits: np.ndarray = field(repr=False)
    trial_index: np.ndarray = field(repr=False)
    budgets: np.ndarray = field(repr=False)
    confidence: float = CONFIDENCE
    n_resamples: int = N_RESAMPLES
    same_as: tuple[str, ...] = ()
    exact: int = 0  # of the ok trials, those whose run length was computed (run_length.py)

    @property
    def run_length(self) -> str:
        """``"simulated"``, ``"exact"`` (every trial computed) or ``"mixed"``."""
        if not self.exact:
            return "simulated"
        return "exact" if self.exact == self.trials else "mixed"

    @property
    def key(self) -> list:
        return [self.suite, self.scenario, self.cell_label, self.searcher, self.target]

    @property
    def censored(self) -> bool:
        return bool((~self.hits).any())

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")

    @cached_property
    def success_ci(self) -> tuple[float, float]:
        return wilson_ci(self.successes, self.trials, self.confidence)

    @cached_property
    def mean_ci(self) -> tuple[float, float]:
        """The bootstrap interval of the mean; none (nan, nan) when it is a lower bound."""
        if self.censored:
            return NAN_PAIR
        return bootstrap_ci(
            self.runtimes, key=self.key, confidence=self.confidence, n_resamples=self.n_resamples
        )

    @cached_property
    def ert_ci(self) -> tuple[float, float]:
        return ert_ci(
            self.runtimes,
            self.hits,
            self.budgets,
            key=[*self.key, "ert"],
            confidence=self.confidence,
            n_resamples=self.n_resamples,
        )

    @property
    def log10_n_config(self) -> float:
        return log10_int(self.n_config)

    @property
    def normalised(self) -> float:
        """mean / n_config as a float (0.0 when it underflows: see ``log10_normalised``)."""
        return per_config(self.mean, self.n_config)

    @property
    def log10_normalised(self) -> float:
        return log10_ratio(self.mean, self.n_config)

    @property
    def normalised_ci(self) -> tuple[float, float]:
        return (
            per_config(self.mean_ci[0], self.n_config),
            per_config(self.mean_ci[1], self.n_config),
        )

    @property
    def K_known(self) -> bool:
        return bool(self.K)

    @property
    def targets(self) -> tuple[str, ...]:
        """This row's target and the ones that coincide with it."""
        return (self.target, *self.same_as)

    @property
    def group(self) -> tuple[str, str, str, str]:
        return (self.suite, self.scenario, self.cell_label, self.target)


def log10_int(n: int) -> float:
    """log10 of a positive integer of any size (math.log10 takes big ints exactly)."""
    return math.log10(n) if n > 0 else -math.inf


def log10_ratio(x: float, n: int) -> float:
    if not (x > 0) or math.isinf(x):
        return float("nan") if math.isnan(x) else (math.inf if x > 0 else -math.inf)
    return math.log10(x) - log10_int(n)


def per_config(x: float, n: int) -> float:
    """x / n for any integer n: a float / int division that cannot overflow."""
    if math.isnan(x) or n <= 0:
        return float("nan")
    if n < 2**1000:
        return x / n
    return 10 ** log10_ratio(x, n) if x > 0 else (0.0 if x == 0 else x)


@dataclass(eq=False)
class Speedup:
    """``searcher`` over ``reference`` on one cell and target, paired by trial index.

    ``kind`` is ``"mean"`` (neither side censored: the ratio of mean cycles, BCa interval) or
    ``"ERT"`` (a side censored: the ratio of ERTs, percentile interval). ``lower_bound``: the
    searcher never reached the target, so its ERT and the ratio are at least the value given.
    """

    suite: str
    scenario: str
    cell_label: str
    target: str
    searcher: str
    reference: str
    ratio: float
    pairs: int
    kind: str
    lower_bound: bool = False
    _a: TargetStats | None = field(default=None, repr=False)
    _b: TargetStats | None = field(default=None, repr=False)
    _common: list[int] = field(default_factory=list, repr=False)

    @property
    def rough(self) -> bool:
        """A side had censored runs (the ratio is of ERTs, not of means)."""
        return self.kind == "ERT"

    @cached_property
    def ci(self) -> tuple[float, float]:
        if self._a is None or self._b is None or self.lower_bound:
            return NAN_PAIR
        a, b = _paired(self._a, self._b, self._common)
        key = [*self.group, self.searcher, self.reference]
        conf, n_res = self._a.confidence, self._a.n_resamples
        if self.kind == "mean":
            return ratio_ci(a[0], b[0], key=key, confidence=conf, n_resamples=n_res)[1]
        return _ert_ratio_ci(a, b, key, conf, n_res)

    @property
    def group(self) -> tuple[str, str, str, str]:
        return (self.suite, self.scenario, self.cell_label, self.target)


def _paired(a: TargetStats, b: TargetStats, common: list[int]):
    """(runtimes, hits, budgets) of ``a`` and ``b`` on the trial indices in ``common``."""

    def pick(s: TargetStats):
        pos = {int(i): k for k, i in enumerate(s.trial_index.tolist())}
        sel = np.array([pos[i] for i in common], dtype=int)
        return s.runtimes[sel], s.hits[sel], s.budgets[sel]

    return pick(a), pick(b)


def _ert_ratio_ci(a, b, key, confidence, n_resamples) -> tuple[float, float]:
    (ra, ha, ba), (rb, hb, bb) = a, b
    if ra.size < 2:
        return NAN_PAIR
    sa = np.where(ha, np.minimum(ra, ba), ba)
    sb = np.where(hb, np.minimum(rb, bb), bb)
    idx = np.random.default_rng(seed_of(key)).integers(0, ra.size, size=(n_resamples, ra.size))
    ea = _ert_of_resamples(sa, ha, idx)
    eb = _ert_of_resamples(sb, hb, idx)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = ea / eb
    r = np.where(np.isinf(ea) & np.isinf(eb), np.nan, r)  # neither side solved: no ratio
    r = r[~np.isnan(r)]
    if r.size < n_resamples // 2:
        return NAN_PAIR
    return _percentiles(r, confidence)


def target_stats(
    trials: Iterable, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES
) -> list[TargetStats]:
    """Statistics per (suite, scenario, cell, searcher, target), in first-seen order.

    Failed trials (a plugin raised) are counted in ``failed`` and left out of everything else.
    Intervals are computed when first read.
    """
    groups: dict[tuple, list] = defaultdict(list)
    meta: dict[tuple, tuple] = {}
    for t in trials:
        r, slabel, clabel, ok, config = _parts(t)
        for label in r.targets:
            key = (r.suite, r.scenario, clabel, slabel, label)
            groups[key].append((r, ok))
            meta.setdefault(key, (r, config))
    return [
        _target_stats(key, members, *meta[key], confidence, n_resamples)
        for key, members in groups.items()
    ]


def _target_stats(
    key: tuple, members: list, first, config, confidence: float, n_resamples: int
) -> TargetStats:
    """One (suite, scenario, cell, searcher, target) group's statistics; ``members`` are its
    (result, stored as ok) pairs, ``first`` and ``config`` its first trial's."""
    suite, scenario, clabel, slabel, label = key
    ok = [r for r, good in members if good]
    rt = np.array(
        [r.targets[label].cycles if r.targets[label].cycles is not None else r.budget for r in ok],
        dtype=float,
    )
    hits = np.array([r.targets[label].cycles is not None for r in ok], dtype=bool)
    budgets = np.array([r.budget for r in ok], dtype=float)
    ks = sorted({int(r.targets[label].K) for r in ok if r.targets[label].K is not None})
    if any(r.targets[label].K is None for r in ok):
        ks = []  # unknown for some trial: the range would claim more than is known
    return TargetStats(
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
        mean=float(rt.mean()) if rt.size else float("nan"),
        median=censored_median(rt, hits),
        ert=ert(rt, hits, budgets),
        K=ks,
        target_values=np.array([r.targets[label].value for r in ok], dtype=float),
        runtimes=rt,
        hits=hits,
        trial_index=np.array([r.trial for r in ok], dtype=int),
        budgets=budgets,
        confidence=confidence,
        n_resamples=n_resamples,
        exact=sum(getattr(r, "run_length", "simulated") == "exact" for r in ok),
    )


def _same_result(a: TargetStats, b: TargetStats) -> bool:
    if not a.K or a.K != b.K or a.trials != b.trials:
        return False
    ia, ib = np.argsort(a.trial_index), np.argsort(b.trial_index)
    return bool(
        np.array_equal(a.trial_index[ia], b.trial_index[ib])
        and np.array_equal(a.hits[ia], b.hits[ib])
        and np.array_equal(a.runtimes[ia], b.runtimes[ib])
    )


def coincident_targets(stats: Sequence[TargetStats]) -> dict[tuple[str, str, str], list[list[str]]]:
    """Per (suite, scenario, cell): its targets in classes that coincide.

    Two targets coincide when, for every searcher, they have the same K and every trial reached
    both at the same cycle (or neither). Classes keep the targets' first-seen order.
    """
    by_cell: dict[tuple, dict[str, dict[str, TargetStats]]] = defaultdict(dict)
    for s in stats:
        by_cell[(s.suite, s.scenario, s.cell_label)].setdefault(s.target, {})[s.searcher] = s
    out: dict[tuple[str, str, str], list[list[str]]] = {}
    for cell, per_target in by_cell.items():
        classes: list[list[str]] = []
        for target, rows in per_target.items():
            for cls in classes:
                other = per_target[cls[0]]
                if set(other) == set(rows) and all(_same_result(other[k], rows[k]) for k in rows):
                    cls.append(target)
                    break
            else:
                classes.append([target])
        out[cell] = classes
    return out


def collapse_coincident(stats: Sequence[TargetStats]) -> list[TargetStats]:
    """The rows with coincident targets merged into the first one's (``same_as`` names the rest)."""
    classes = coincident_targets(stats)
    drop: set[tuple] = set()
    extra: dict[tuple, tuple[str, ...]] = {}
    for cell, groups in classes.items():
        for cls in groups:
            extra[(*cell, cls[0])] = tuple(cls[1:])
            drop.update((*cell, t) for t in cls[1:])
    out = []
    for s in stats:
        key = (s.suite, s.scenario, s.cell_label, s.target)
        if key in drop:
            continue
        s.same_as = extra.get(key, ())
        out.append(s)
    return out


def speedups(stats: Sequence[TargetStats], reference: str | None = REFERENCE) -> list[Speedup]:
    """Each searcher against the reference, per cell and target, paired by trial.

    The reference is ``rrhc`` when the cell has it, else the cell's first searcher. Intervals
    are computed when first read.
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
            common = sorted(set(r.trial_index.tolist()) & set(ref.trial_index.tolist()))
            (ra, ha, ba), (rb, hb, bb) = _paired(r, ref, common)
            censored = not (ha.all() and hb.all())
            lower = False
            if not censored:
                kind = "mean"
                ratio = float(ra.mean() / rb.mean()) if rb.size and rb.mean() > 0 else math.nan
            else:
                kind = "ERT"
                ea, eb = ert(ra, ha, ba), ert(rb, hb, bb)
                if math.isinf(ea) and not math.isinf(eb):
                    # no success: the next run would be the first, so ERT >= all cycles spent
                    ratio, lower = float(np.minimum(ra, ba).sum() / eb), True
                elif math.isinf(eb) or not eb > 0:
                    ratio = math.nan
                else:
                    ratio = ea / eb
            out.append(
                Speedup(
                    *group,
                    searcher=r.searcher,
                    reference=ref.searcher,
                    ratio=ratio,
                    pairs=len(common),
                    kind=kind,
                    lower_bound=lower,
                    _a=r,
                    _b=ref,
                    _common=common,
                )
            )
    return out


# -- closed-loop drives --------------------------------------------------------------------------


@dataclass(eq=False)
class DriveStats:
    """The drives of one cell and searcher (a drive is a trial whose result has a ``drive``).

    ``corridor`` and ``resolution`` name the cell's world and control space (``-`` when the
    trials carry no configuration, as bare results of a run do); ``cycles_per_step`` is the
    cell's budget per control step. Failed drives are counted in ``failed`` only.
    """

    suite: str
    scenario: str
    cell: dict[str, Any]
    cell_label: str
    searcher: str
    corridor: str
    resolution: str
    cycles_per_step: int
    #: the configuration but for the budget per step (and the budget it makes): drives of one
    #: searcher with the same ``setting`` lie on one trade-off curve, whatever their scenario
    setting: str = ""
    drives: list[dict] = field(default_factory=list, repr=False)
    failed: int = 0
    confidence: float = CONFIDENCE

    @property
    def n(self) -> int:
        return len(self.drives)

    @property
    def reached(self) -> int:
        return sum(bool(d["reached"]) for d in self.drives)

    @property
    def success_rate(self) -> float:
        return self.reached / self.n if self.n else float("nan")

    @property
    def success_ci(self) -> tuple[float, float]:
        return wilson_ci(self.reached, self.n, self.confidence)

    @property
    def progress(self) -> float:
        """Mean fraction of the finish distance covered (1 = reached)."""
        if not self.drives:
            return float("nan")
        return float(np.mean([min(1.0, d["progress"] / d["end"]) for d in self.drives]))

    @property
    def progress_m(self) -> float:
        """Mean metres along the centreline where the drives stopped."""
        return float(np.mean([d["progress"] for d in self.drives])) if self.drives else math.nan

    @property
    def steps(self) -> float:
        return float(np.mean([d["steps"] for d in self.drives])) if self.drives else math.nan

    @cached_property
    def regrets(self) -> np.ndarray:
        """Per-step regret (best found - the step's optimum) of every step of every drive."""
        return np.array(
            [
                s["regret"]
                for d in self.drives
                for s in d["step_records"]
                if s.get("regret") is not None
            ],
            dtype=float,
        )

    def regret_quantile(self, q: float) -> float:
        return float(np.quantile(self.regrets, q)) if self.regrets.size else float("nan")

    @property
    def found_rate(self) -> float:
        """The fraction of steps that found their optimum within the step's budget."""
        f = [
            s["found"] for d in self.drives for s in d["step_records"] if s.get("found") is not None
        ]
        return float(np.mean(f)) if f else float("nan")

    @property
    def wall_ms_per_step(self) -> float:
        if not self.drives:
            return float("nan")
        return 1e3 * float(np.mean([d["wall_s_per_step"] for d in self.drives]))

    @cached_property
    def drifts(self) -> np.ndarray:
        """Plan/plant drift (m) of every step of every drive on a plant (``closed_loop.plant``:
        the plant's distance from where the planning model put the step's end); empty when
        no drive had a plant."""
        return np.array(
            [
                s["drift"]
                for d in self.drives
                if d.get("plant") is not None
                for s in d["step_records"]
                if s.get("drift") is not None
            ],
            dtype=float,
        )


def _drive_setting(config: dict) -> str:
    """A drive's configuration without its budget per step: what a trade-off curve holds fixed."""
    rest = {k: v for k, v in config.items() if k != "budget"}
    if isinstance(rest.get("closed_loop"), dict):
        rest["closed_loop"] = {
            k: v for k, v in rest["closed_loop"].items() if k != "cycles_per_step"
        }
    return json.dumps(rest, sort_keys=True, default=str)


def is_drive(t) -> bool:
    """Whether a trial (StoredTrial or TrialResult) is a closed-loop drive, failed ones too:
    it has a drive, or its configuration has ``closed_loop``. The one test everyone asks."""
    r, _, _, _, config = _parts(t)
    return r.drive is not None or "closed_loop" in config


def drive_stats(trials: Iterable, confidence: float = CONFIDENCE) -> list[DriveStats]:
    """Statistics of the drives among ``trials`` (StoredTrials or TrialResults), per suite,
    scenario, cell and searcher, in first-seen order; trials that are no drives are skipped.

    A failed drive (no drive to show) is counted in ``failed`` of its cell and searcher; a cell
    whose every drive failed is a group with ``n = 0``. A bare failed TrialResult carries no
    configuration: it counts when the other trials of its cell and searcher are drives.
    """
    groups: dict[tuple, DriveStats] = {}
    pending_failed: dict[tuple, int] = defaultdict(int)
    for t in trials:
        r, slabel, clabel, ok, config = _parts(t)
        key = (r.suite, r.scenario, clabel, slabel)
        if not is_drive(t):
            if not ok:
                pending_failed[key] += 1
            continue
        if ok and r.drive is None:
            continue
        g = groups.get(key)
        if g is None:
            settings = r.drive["closed_loop"] if r.drive is not None else config["closed_loop"]
            g = groups[key] = DriveStats(
                suite=r.suite,
                scenario=r.scenario,
                cell=dict(r.cell),
                cell_label=clabel,
                searcher=slabel,
                corridor=corridor_label(config) if config else "-",
                resolution=resolution_label(config) if config else "-",
                cycles_per_step=int(settings["cycles_per_step"]),
                setting=_drive_setting(config),
                confidence=confidence,
            )
        if ok:
            g.drives.append(r.drive)
        else:
            g.failed += 1
    for key, n in pending_failed.items():
        if key in groups:
            groups[key].failed += n
    return list(groups.values())


# -- curves --------------------------------------------------------------------------------------


@dataclass
class Ecdf:
    """Fraction of runs that reached the target within x (cycles / n_config, or cycles).

    ``runs`` counts every run, censored ones included, so the curve ends at the success rate.
    """

    x: np.ndarray
    y: np.ndarray
    runs: int

    @property
    def pairs(self) -> int:  # the older name
        return self.runs


def runtime_ecdf(stats: Iterable[TargetStats], normalise: bool = True) -> Ecdf:
    """The ECDF of the rows given (one row: one cell, searcher and target, over its trials).

    ``normalise`` divides by n_config; a space too large for a float's range cannot be, so
    pass ``normalise=False`` for it (``TargetStats.log10_n_config`` tells).
    """
    xs, runs = [], 0
    for s in stats:
        runs += s.trials
        solved = s.runtimes[s.hits]
        xs.append(np.array([per_config(v, s.n_config) for v in solved]) if normalise else solved)
    x = np.sort(np.concatenate(xs)) if xs else np.zeros(0)
    y = np.arange(1, len(x) + 1) / runs if runs else np.zeros(0)
    return Ecdf(x, y, runs)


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
