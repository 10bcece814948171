"""What a suite will cost before it runs, and how much of it is left while it runs.

**Calibration** (:func:`calibrate`): a few pilot trials of every searcher in every cell, run
here, each capped at ``pilot_cycles`` cycles (then at what ``PILOT_SECONDS`` allows). A pilot
that reaches its targets (or its whole budget) under the cap measured its trial exactly; a
capped one is extrapolated at the cycle rate it showed to random search's expected cycles,
``n_config / K`` for its hardest target (the budget when K is unknown or the trial runs to
its budget). That part is a guess, high for a searcher better than random search, and the
line says how much of the estimate it is. Pilots are timed in CPU
seconds, so the estimate is what the work costs on workers that each have a core, however
busy the machine is while it calibrates. The pilots are real trials
(the same specs, seeds and tables), so a cell's tables computed for them are reused by the
run through the disk cache.

**Remaining work** (:class:`WorkModel`): the run's progress asks it for the seconds left.
Every pending trial is worth its group's estimate (group: suite, cell and searcher), replaced
by the mean wall time of the group's trials finished so far as soon as there is one; the
seconds left are divided by the parallelism actually seen (the wall time of finished trials
per second of the run), not by the number of workers. The ETA is therefore planned work over
measured throughput, not trials left over trials per second: in a suite where one searcher
needs 1000x the cycles of another, the count of trials says little about the time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from harness.plugins import PluginError, Registry
from harness.results import TrialResult
from harness.specs import TrialSpec
from harness.trial import run_trial

PILOT_CYCLES = 50_000  # the most cycles one pilot trial runs
PILOTS_PER_GROUP = 3  # pilot trials of each searcher in each cell (the lowest indices)
PILOT_SECONDS = 0.5  # a group stops piloting once its pilots took this long

GroupKey = tuple[str, str, str, str]  # suite, scenario, cell label, searcher label


def group_of(spec: TrialSpec) -> GroupKey:
    cell = spec.cell
    return (cell.suite, cell.scenario, cell.label, spec.searcher.label)


@dataclass
class GroupEstimate:
    """The expected cost of one trial of a group, from its pilots."""

    cycles: float  # expected cycles per trial
    seconds: float  # expected wall seconds per trial (one worker)
    capped: float  # fraction of the pilots that hit the pilot cap (their share is a bound)
    failed: bool = False  # a pilot's plugin raised: the group's trials will fail fast


@dataclass
class SuiteEstimate:
    """A suite's expected cycles and CPU seconds, and how much of them is extrapolated."""

    name: str
    trials: int
    cycles: float
    seconds: float
    bound_seconds: float  # of ``seconds``, the part extrapolated from pilots cut short
    calibration_s: float

    def line(self, workers: int) -> str:
        """``paper-systematic: 6900 trials to run, ~1.3e10 cycles, ~28 min on 2 workers (...)``
        (a trial two scenarios share is counted once)."""
        wall = self.seconds / max(1, workers)
        share = self.bound_seconds / self.seconds if self.seconds > 0 else 0.0
        bound = (
            f"; {share:.0%} of it extrapolated from pilots cut short, at random search's pace: "
            f"likely high"
            if share >= 0.005
            else ""
        )
        return (
            f"{self.name}: {self.trials} trials to run, ~{self.cycles:.2g} cycles, "
            f"~{duration(wall)} on {workers} idle worker{'s' if workers != 1 else ''} "
            f"(calibrated here in {self.calibration_s:.1f} s{bound})"
        )


def calibrate(
    specs: Iterable[TrialSpec],
    registry: Registry,
    tables=None,
    *,
    pilot_cycles: int = PILOT_CYCLES,
    pilots: int = PILOTS_PER_GROUP,
    group_seconds: float = PILOT_SECONDS,
) -> dict[GroupKey, GroupEstimate]:
    """Run the pilots of every group of ``specs`` here; one estimate per group."""
    groups: dict[GroupKey, list[TrialSpec]] = defaultdict(list)
    for spec in specs:
        groups[group_of(spec)].append(spec)
    out: dict[GroupKey, GroupEstimate] = {}
    for key, members in groups.items():
        members = sorted(members, key=lambda s: s.trial)[:pilots]
        cycles, seconds, capped = [], [], 0
        t0 = time.perf_counter()
        try:
            for spec in members:
                c, sec, was_capped = _pilot(spec, registry, tables, pilot_cycles)
                cycles.append(c)
                seconds.append(sec)
                capped += was_capped
                if was_capped or time.perf_counter() - t0 >= group_seconds:
                    break  # a capped pilot cost its time already: one is enough
        except PluginError:
            out[key] = GroupEstimate(0.0, 0.0, 0.0, failed=True)
            continue
        out[key] = GroupEstimate(
            sum(cycles) / len(cycles), sum(seconds) / len(seconds), capped / len(cycles)
        )
    return out


def _pilot(spec: TrialSpec, registry: Registry, tables, cap: int):
    """``(cycles, CPU seconds, capped)`` of one trial, from at most two capped runs.

    The first runs ``cap`` cycles. If that did not finish the trial, a second runs as many
    cycles as ``PILOT_SECONDS`` allows at the rate seen; the two give the fixed cost of a
    trial and the cost of a cycle, and a trial still capped is extrapolated to its budget.
    """
    budget = int(spec.cell.budget)
    caps = [min(budget, cap)]
    runs = []
    for _ in range(2):
        pilot = dataclasses.replace(spec, cell=dataclasses.replace(spec.cell, budget=caps[-1]))
        t0 = time.process_time()  # CPU time: what a worker with a core to itself would take
        result = run_trial(pilot, registry, tables=tables)
        runs.append((result.cycles, time.process_time() - t0))
        if _finished_under(result, caps[-1], budget):
            return result.cycles, runs[-1][1], False
        if len(runs) == 2:
            break
        rate = runs[0][1] / max(1, result.cycles)
        longer = min(budget, int(PILOT_SECONDS / max(rate, 1e-9)))
        if longer <= 2 * caps[0]:
            break
        caps.append(longer)
    (c1, w1), (c2, w2) = runs[0], runs[-1]
    per_cycle = (w2 - w1) / (c2 - c1) if c2 > c1 and w2 > w1 else w2 / max(1, c2)
    fixed = max(0.0, w2 - per_cycle * c2)
    cycles = _expected_cycles(result, budget, spec.cell.stop == "targets")
    return cycles, fixed + per_cycle * cycles, True


def _expected_cycles(result: TrialResult, budget: int, stops_at_targets: bool) -> int:
    """A capped pilot's guess at its trial's cycles: random search's expectation,
    ``n_config / K`` for the hardest target (at least what the pilot already ran, at most
    the budget), when the trial stops at its targets and every K is known; else the budget."""
    ks = [t.K for t in result.targets.values()]
    if not stops_at_targets or not ks or any(k is None or k < 1 for k in ks):
        return budget
    return int(min(budget, max(result.cycles, result.n_config / min(ks))))


def _finished_under(result: TrialResult, cap: int, budget: int) -> bool:
    """Whether a pilot capped at ``cap`` ran its trial exactly as the real one would."""
    return cap >= budget or result.exhausted or result.cycles < cap


def summarize(
    name: str,
    specs: Sequence[TrialSpec],
    estimates: dict[GroupKey, GroupEstimate],
    calibration_s: float,
) -> SuiteEstimate:
    cycles = seconds = bound = 0.0
    for spec in specs:
        g = estimates[group_of(spec)]
        cycles += g.cycles
        seconds += g.seconds
        bound += g.seconds * g.capped
    return SuiteEstimate(name, len(specs), cycles, seconds, bound, calibration_s)


def estimate_suites(
    specs: Sequence[TrialSpec], registry: Registry, tables=None, pilots: int = PILOTS_PER_GROUP
) -> tuple[list[SuiteEstimate], dict[GroupKey, GroupEstimate]]:
    """Calibrate ``specs`` suite by suite: a :class:`SuiteEstimate` each, and the groups'."""
    by_suite: dict[str, list[TrialSpec]] = defaultdict(list)
    for spec in specs:
        by_suite[spec.cell.suite].append(spec)
    summaries, groups = [], {}
    for name, members in by_suite.items():
        t0 = time.perf_counter()
        estimates = calibrate(members, registry, tables, pilots=pilots)
        summaries.append(summarize(name, members, estimates, time.perf_counter() - t0))
        groups.update(estimates)
    return summaries, groups


class WorkModel:
    """The seconds of work left in a run, re-estimated as its trials finish."""

    def __init__(
        self,
        pending: Iterable[TrialSpec],
        estimates: dict[GroupKey, GroupEstimate],
        workers: int,
        clock=time.monotonic,
    ) -> None:
        self.left: dict[GroupKey, int] = defaultdict(int)
        for spec in pending:
            self.left[group_of(spec)] += 1
        self.prior = {k: estimates[k].seconds for k in self.left if k in estimates}
        self.done_n: dict[GroupKey, int] = defaultdict(int)
        self.done_s: dict[GroupKey, float] = defaultdict(float)
        self.workers = max(1, workers)
        self.clock = clock
        self.t0 = clock()
        self.busy = 0.0  # wall seconds of the trials finished this run, summed

    def finished(self, spec: TrialSpec, result: TrialResult) -> None:
        key = group_of(spec)
        if self.left[key] > 0:
            self.left[key] -= 1
        self.done_n[key] += 1
        self.done_s[key] += result.wall_s
        self.busy += result.wall_s

    def per_trial(self, key: GroupKey) -> float:
        if self.done_n[key]:
            return self.done_s[key] / self.done_n[key]
        return self.prior.get(key, 0.0)

    def seconds_left(self, suite: str | None = None) -> float:
        """Wall seconds until the run (or the work of one suite) ends, at the parallelism
        seen so far."""
        work = sum(
            n * self.per_trial(k)
            for k, n in self.left.items()
            if n and (suite is None or k[0] == suite)
        )
        elapsed = self.clock() - self.t0
        # before a worker has finished much, assume every worker busy
        parallel = self.busy / elapsed if self.busy > 2 * self.workers else self.workers
        return work / max(parallel, 1e-3)


def duration(seconds: float) -> str:
    """``12 min``, ``1.3 h``, ``40 s``: a rough span for an estimate."""
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    if seconds < 5400:
        return f"{round(seconds / 60)} min"
    return f"{seconds / 3600:.1f} h"
