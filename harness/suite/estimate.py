"""What a suite will cost before it runs, and how much of it is left while it runs.

Design notes: docs/design-notes.md, `harness.suite.estimate`.
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import math
import os
import statistics
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from harness.engine.drive import WORLD_BUILDS
from harness.engine.jit import compiling_s
from harness.engine.tables import Tables, cache_root
from harness.engine.trial import run_trial
from harness.errors import HillbenchError
from harness.registry.registry import Registry
from harness.results import TrialResult
from harness.specs import TrialSpec, canonical, digest

CALIBRATION_S = 8.0  # CPU seconds the pilots may spend (and at most 3x that in wall time)
FIRST_CYCLES = 500  # pass 1: cycles of an open-loop pilot (then 4x that, for a second point)
FIRST_STEPS = 3  # pass 1: control steps of a closed-loop pilot
PILOT_SECONDS = 2.0  # pass 2: the most one group's longer pilot may take (wall)
MORE_TRIALS = 8  # pass 3: at most this many more trials of a group whose pilot finished
#: a worker's start-up (its process and plugins) until a run here has measured it
DEFAULT_STARTUP_S = 3.0
#: pseudo-trials of its estimate that a group's measured mean is blended with (WorkModel)
PRIOR_WEIGHT = 0.5
#: pseudo-groups at ratio 1 the median of the measured groups' wall over estimate is taken with
SCALE_PRIOR_GROUPS = 2
#: the share of the finished trials, and the least number, a trial's overhead is measured on
OVERHEAD_WINDOW = 0.25
OVERHEAD_MIN = 20
#: ... and at least this many tasks ended, when the tasks are known (the window doubles back
#: until it has them): in the last quarter of its trials, a run of paper-systematic ended 2 to
#: 20 tasks, and the per-task cost fitted there swung from -1.2 s to +2.9 s
OVERHEAD_TASKS = 32
OVERHEAD_PARTS = 16  # stretches of that window the per-task and per-trial costs are fitted on
#: what recording a trial (harness/recording) adds to it: a file, its scene and blueprint; per
#: cycle of per-cycle data (at most --record-cycles a trial) its candidate, path and events; a
#: drive's scenes; and a recorded trial runs round by round, so a searcher that computes a
#: trial ahead (``lookahead``) pays the stepped pace for every cycle. Measured here with
#: benchmarks/bench_recording.py (rrhc on the robot's table: 20,000 cycles stepped 41-55 ms,
#: recorded 140 ms, computed ahead 5 ms) and a closed-loop-physics run (a recorded drive
#: 0.13-0.37 s more than the others of its cell and searcher)
RECORD_FIXED_S = 0.03
RECORD_CYCLE_S = 3e-6
RECORD_DRIVE_S = 0.18
STEPPED_CYCLE_S = 2e-6
_FORMAT = "estimate-4"  # part of every cache key: change it when pilots change meaning
#: a drive's hazard of ending early (a collision) per step (see :func:`_survival`): a
#: scenario's pilots count as if half an early end more had been seen, and a cell's hazard
#: is held towards its scenario's by this many of its scenario's steps
HAZARD_PRIOR_ENDS = 0.5
HAZARD_PRIOR_STEPS = 6

GroupKey = tuple[str, str, str, str]  # suite, scenario, cell label, searcher label


def group_of(spec: TrialSpec) -> GroupKey:
    cell = spec.cell
    return (cell.suite, cell.scenario, cell.label, spec.searcher.label)


@dataclass
class GroupEstimate:
    """The expected cost of one trial of a group, from its pilots."""

    cycles: float  # expected cycles per trial
    seconds: float  # expected CPU seconds per trial (one idle worker)
    capped: float  # share of the estimate extrapolated from a pilot cut short (0..1)
    failed: bool = False  # a pilot's plugin raised: the group's trials will fail fast
    error: str = ""  # what the failed pilot raised
    source: str = "pilot"  # "pilot", "cache" (an earlier calibration), "borrowed" (a like group)
    #: CPU seconds of building a drive's world (a corridor and its distance field), when its
    #: pilot built one: paid once per world a run drives on, not by every trial
    world_s: float = 0.0
    ahead: bool = False  # the searcher computes a trial ahead when unrecorded (lookahead)
    exact: bool = False  # its run lengths are computed (run_length): never recorded
    #: share of the estimate put at the budget (0..1): a pilot that fell short of its
    #: targets with no pace to go by (no K, or a searcher with no finished pilots like it) is
    #: counted to its budget, which its trials reach at most (hill-climbers-nevergrad's ran
    #: a third to two thirds of it, bbob's most of it)
    at_budget: float = 0.0


@dataclass
class Calibration:
    """Every group's estimate and what calibrating cost."""

    groups: dict[GroupKey, GroupEstimate] = field(default_factory=dict)
    warmup_s: float = 0.0  # one worker's one-off warm-up (compiled code), CPU seconds
    seconds: float = 0.0  # wall seconds the calibration took
    piloted: int = 0  # groups piloted now
    cached: int = 0  # groups read from the estimate cache
    borrowed: int = 0  # groups the budget did not reach


@dataclass
class SuiteEstimate:
    """A suite's expected cycles and CPU seconds, and how much of them is extrapolated."""

    name: str
    trials: int
    cycles: float
    seconds: float
    bound_seconds: float  # of ``seconds``, the part extrapolated from pilots cut short
    calibration_s: float
    report_s: float = 0.0  # the report's expected seconds (the caller's model), or 0
    borrowed: int = 0  # groups whose estimate is a like group's
    groups: int = 0
    failed: list[str] = field(default_factory=list)  # "searcher 'x' in scenario y: error"
    ceiling_seconds: float = 0.0  # of ``bound_seconds``, the part put at the trials' budget

    def trial_wall(self, workers: int) -> float:
        return self.seconds / max(1, workers)

    def total(self, workers: int, startup_s: float, report: bool = True) -> float:
        """Trials, the workers' start-up and the report: the wall seconds from now."""
        return self.trial_wall(workers) + startup_s + (self.report_s if report else 0.0)

    def line(self, workers: int, startup_s: float | None = None, report: bool = True) -> str:
        """``quick: 180 trials to run, ~8.4e+07 cycles: ~7 s of trials on 2 idle workers``,
        then (when ``startup_s``, the workers' start-up, is given) the fixed costs and the
        total from now, and what is extrapolated or borrowed."""
        wall = self.trial_wall(workers)
        text = (
            f"{self.name}: {self.trials} trials to run, ~{self.cycles:.2g} cycles: "
            f"~{duration(wall)} of trials on {workers} idle worker{'s' if workers != 1 else ''}"
        )
        if startup_s is not None:
            text += f" + ~{duration(startup_s)} worker start-up"
            if report and self.report_s:
                text += f" + ~{duration(self.report_s)} report"
            text += f" = ~{duration(self.total(workers, startup_s, report))} from now"
        notes = [f"calibrated in {self.calibration_s:.1f} s"]
        total = max(self.seconds, 1e-12)
        share = max(0.0, self.bound_seconds - self.ceiling_seconds) / total
        if share >= 0.005:
            notes.append(
                f"{share:.0%} of it extrapolated from pilots cut short (at random search's pace, "
                f"the searcher's own on smaller cells, or to the corridor's end): a guess"
            )
        top = self.ceiling_seconds / total
        if top >= 0.005:
            notes.append(
                f"{top:.0%} of it at the budget, for pilots that fell short of their targets "
                f"with no pace to go by: at most that"
            )
        if self.borrowed:
            notes.append(
                f"{self.borrowed} of {self.groups} searcher-and-cell groups not piloted in the "
                f"time allowed, estimated from like groups"
            )
        return f"{text} ({'; '.join(notes)})"


# -------------------------------------------------------------------------- calibrating


def calibrate(
    specs: Iterable[TrialSpec],
    registry: Registry,
    tables: Tables | None = None,
    *,
    budget_s: float = CALIBRATION_S,
    cache: EstimateCache | None = None,
    say: Callable[[str], None] | None = None,
) -> Calibration:
    """Pilot every group of ``specs`` here within about ``budget_s`` wall seconds (see the
    module); ``cache`` keeps and serves group estimates; ``say`` is told what is being done."""
    t_start = time.perf_counter()
    members = _members(specs)
    groups = {k: m[0] for k, m in members.items()}  # the pilot is the group's lowest trial
    second = {k: m[1] for k, m in members.items() if len(m) > 1}  # a warm-up's
    sizes = {k: len(m) for k, m in members.items()}
    cal = Calibration()
    exact = {k for k, spec in groups.items() if _computed(spec, registry)}
    keys = {k: cache.key(s, registry) for k, s in groups.items()} if cache is not None else {}
    todo: list[GroupKey] = []
    for k in groups:
        hit = cache.get(keys[k]) if cache is not None else None
        if hit is not None:
            cal.groups[k] = dataclasses.replace(hit, source="cache")
            cal.cached += 1
        else:
            todo.append(k)
    warmups = cache.get_fixed("warmup") if cache is not None else None
    cal.warmup_s = warmups or 0.0
    if todo and say is not None:
        say(calibrating_line(len(todo), budget_s))

    compiled0 = compiling_s()
    left = _budget(budget_s, cal)

    def put(k: GroupKey) -> None:
        _put(cache, keys, k, cal)

    final: dict[GroupKey, _Pilot] = {}  # every group's last pilot
    warmed: set[str] = set()
    short = _pass_one(todo, groups, second, exact, registry, tables, cal, final, warmed, left, put)
    _pass_two(short, groups, sizes, registry, tables, cal, final, left, put)
    _pass_three(members, exact, registry, tables, cal, final, left, put)
    for k, est in {**_own_pace(groups, final), **_survival(groups, final)}.items():
        cal.groups[k] = est
        put(k)
    if warmups is None:  # each worker compiles (or loads) what the pilots did, once
        cal.warmup_s += compiling_s() - compiled0
    if cache is not None and warmups is None and warmed:
        cache.put_fixed(warmup=cal.warmup_s)
    _complete(groups, cal, registry)
    cal.seconds = time.perf_counter() - t_start
    return cal


def _budget(budget_s: float, cal: Calibration) -> Callable[[], float]:
    """How many CPU seconds the pilots may still spend from now (never past 3x ``budget_s`` in
    wall). A worker's one-off costs (numba's compiling or loading, ``cal``'s warm-up) are not
    the pilots': a first run that spent 7 s of its 8 s warming up had piloted 1 group of 124."""
    cpu0, wall0, compiled0, warm0 = (
        time.process_time(), time.perf_counter(), compiling_s(), cal.warmup_s
    )  # fmt: skip

    def left() -> float:
        one_off = compiling_s() - compiled0 + cal.warmup_s - warm0
        return min(
            budget_s - (time.process_time() - cpu0 - one_off),
            3 * budget_s - (time.perf_counter() - wall0 - one_off),
        )

    return left


def _complete(groups: dict[GroupKey, TrialSpec], cal: Calibration, registry: Registry) -> None:
    """Every group an estimate (borrowed where the budget did not reach), with how its trials
    run."""
    for k in groups:
        if k not in cal.groups:
            cal.groups[k] = _borrow(k, cal.groups)
            cal.borrowed += 1
        cal.groups[k] = _with_how(cal.groups[k], groups[k], registry)


def _with_how(est: GroupEstimate, spec: TrialSpec, registry: Registry) -> GroupEstimate:
    """``est`` with how its group's trials run (``ahead``, ``exact``): facts of the code, not
    of the pilots, so never taken from the cache."""
    return dataclasses.replace(est, ahead=_ahead(spec, registry), exact=_computed(spec, registry))


def _ahead(spec: TrialSpec, registry: Registry) -> bool:
    """Whether the trial's searcher computes a trial ahead (``lookahead``) when unrecorded."""
    try:
        factory = registry.get("searcher", spec.searcher.name).factory
    except Exception:  # noqa: BLE001 - unknown here: its trials fail, and cost nothing more
        return False
    return spec.cell.closed_loop is None and callable(getattr(factory, "lookahead", None))


def record_seconds(spec: TrialSpec, est: GroupEstimate, max_cycles: int) -> float:
    """What recording one trial of ``spec``'s group adds to it (see ``RECORD_*``);
    ``max_cycles``: the recording's cap on per-cycle data (0: none)."""
    if est.exact:
        return 0.0
    cycles = est.cycles if not max_cycles else min(est.cycles, max_cycles)
    extra = RECORD_FIXED_S + RECORD_CYCLE_S * cycles
    if spec.cell.closed_loop is not None:
        return extra + RECORD_DRIVE_S
    return extra + (STEPPED_CYCLE_S * est.cycles if est.ahead else 0.0)


def _warm_key(spec: TrialSpec) -> str:
    """What a worker's warm-up (compiling, imports, a physics model's set-up) depends on: the
    plugins a trial runs, not its scenario's name (three scenarios of one landscape warm up
    once)."""
    c = spec.cell
    world = c.world.name if c.world is not None else None
    return canonical([c.simulator.name, c.heuristic.name, world, c.closed_loop is not None,
                      (c.closed_loop or {}).get("plant")])  # fmt: skip


def _members(specs: Iterable[TrialSpec]) -> dict[GroupKey, list[TrialSpec]]:
    """The specs by group, lowest trial index first."""
    out: dict[GroupKey, list[TrialSpec]] = defaultdict(list)
    for spec in sorted(specs, key=lambda s: s.trial):
        out[group_of(spec)].append(spec)
    return out


def _pass_one(todo, groups, second, exact, registry, tables, cal, final, warmed, left, put):
    """One pilot per group, round robin while the budget lasts (a second, 4x longer, for one
    cut short); returns the groups whose pilot was still cut short."""
    short: dict[GroupKey, _Pilot] = {}  # groups whose pass-1 pilot was cut short
    for k in _round_robin(todo):
        if left() <= 0:
            break
        spec = groups[k]
        try:
            if k in exact:  # its run length is computed: the whole trial costs what a pilot does
                p = _pilot(spec, registry, tables, _limit(spec))
            elif _warm_key(spec) not in warmed:
                # the first pilot of these plugins runs on another trial first (its own world
                # and table): what that costs more than the pilot is the worker's warm-up
                warmed.add(_warm_key(spec))
                w0 = _pilot(second.get(k, spec), registry, tables, _first_cap(spec))
                p = _pilot(spec, registry, tables, _first_cap(spec))
                cal.warmup_s += max(0.0, w0.cost - p.cost)
            else:
                p = _pilot(spec, registry, tables, _first_cap(spec))
            if not p.finished and spec.cell.closed_loop is None:  # a second point, 4x the cycles
                p = _pilot(spec, registry, tables, 4 * _first_cap(spec), before=p)
        except Exception as err:  # noqa: BLE001 - a plugin's failure is the group's estimate
            cal.groups[k] = _failed(err)
            cal.piloted += 1
            continue
        cal.piloted += 1
        final[k] = p
        cal.groups[k] = p.estimate(spec)
        put(k)  # at once, even if pass 2 refines it: a kill may come now
        if not p.finished:
            short[k] = p
    return short


def _pass_two(short, groups, sizes, registry, tables, cal, final, left, put) -> None:
    """What is left of the budget, for the groups still cut short, each in proportion to what
    it weighs in the estimate (its trials times its pass-1 estimate): the pilots grow 4x at a
    time until they finish or their share is spent."""
    weight = {k: sizes[k] * max(p.estimate(groups[k]).seconds, 1e-9) for k, p in short.items()}
    total = sum(weight.values())
    for k in sorted(short, key=weight.__getitem__, reverse=True):
        spec, p = groups[k], short[k]
        share = min(PILOT_SECONDS, max(0.0, left()) * weight[k] / max(total, 1e-12))
        total -= weight[k]
        t_group = time.process_time()
        try:
            while not p.finished and p.cap < _limit(spec):
                cap = min(_limit(spec), 4 * p.cap)
                spent = time.process_time() - t_group
                if spent + p.per_unit * cap > share or left() <= 0:
                    break
                rate, p = p.per_unit, _pilot(spec, registry, tables, cap, before=p)
                if _stable(rate, p) and not _may_finish(spec, p):
                    break  # its cost per cycle is known and it runs to its budget anyway
        except Exception as err:  # noqa: BLE001
            cal.groups[k] = _failed(err)
            continue
        final[k] = p
        cal.groups[k] = p.estimate(spec)
        put(k)


def _pass_three(members, exact, registry, tables, cal, final, left, put) -> None:
    """What is still left of the budget, for more trials of the open-loop groups whose pilot
    finished (their run length not computed), where a trial more does most for the estimate:
    a run length that varies from trial to trial (rrhc's restarts, random search's luck) is
    one draw per trial, and the first draw of rrhc at ndim 6 in paper-systematic was a
    quarter of its group's mean. Each such group's estimate becomes the mean of its trials
    (``MORE_TRIALS`` more at most); a trial the budget cuts short counts at its cap and ends
    that group's sampling."""
    runs = {
        k: [(float(p.result.cycles), p.cost)]
        for k, p in final.items()
        if p.finished and k not in exact and members[k][0].cell.closed_loop is None
        and len(members[k]) > 1 and not cal.groups[k].failed
    }  # fmt: skip
    open_ = set(runs)

    def gain(k):  # the estimate's variance a trial more removes, per second it costs
        n, mean = len(runs[k]), sum(c for _, c in runs[k]) / len(runs[k])
        return len(members[k]) ** 2 * mean / (n * (n + 1))

    while open_ and left() > 0:
        k = max(open_, key=gain)
        n = len(runs[k])
        cycles, seconds = (sum(v) / n for v in zip(*runs[k], strict=True))
        spec = members[k][n]
        rate = seconds / max(cycles, 1.0)
        cap = int(min(_limit(spec), max(FIRST_CYCLES, left() / max(rate, 1e-12))))
        try:
            p = _pilot(spec, registry, tables, cap)
        except Exception:  # noqa: BLE001 - its first trial ran: keep that estimate
            open_.discard(k)
            continue
        runs[k].append((float(p.result.cycles), p.cost))
        if not p.finished or len(runs[k]) > MORE_TRIALS or len(members[k]) <= n + 1:
            open_.discard(k)
        cycles, seconds = (sum(v) / len(runs[k]) for v in zip(*runs[k], strict=True))
        cal.groups[k] = dataclasses.replace(cal.groups[k], cycles=cycles, seconds=seconds)
        put(k)


def from_cache(
    specs: Iterable[TrialSpec], registry: Registry, cache: EstimateCache
) -> Calibration | None:
    """The calibration of ``specs`` when every group is in ``cache`` (nothing to pilot:
    no process to start), else None."""
    groups: dict[GroupKey, TrialSpec] = {}
    for spec in specs:
        key = group_of(spec)
        if key not in groups or spec.trial < groups[key].trial:
            groups[key] = spec
    cal = Calibration(warmup_s=cache.get_fixed("warmup") or 0.0)
    for k, spec in groups.items():
        hit = cache.get(cache.key(spec, registry))
        if hit is None:
            return None
        cal.groups[k] = _with_how(dataclasses.replace(hit, source="cache"), spec, registry)
    cal.cached = len(groups)
    return cal


def _failed(err: Exception) -> GroupEstimate:
    text = str(err) if isinstance(err, HillbenchError) else f"{type(err).__name__}: {err}"
    return GroupEstimate(0.0, 0.0, 0.0, failed=True, error=text.splitlines()[0] if text else "")


def _put(cache, keys, k, cal) -> None:
    if cache is not None and k in cal.groups:
        cache.put(keys[k], cal.groups[k])


def _round_robin(keys: list[GroupKey]) -> list[GroupKey]:
    """The order groups are piloted in: one group of each scenario in turn, and within a
    scenario every cell and every searcher early (cell j's r-th group is searcher j + r), so
    that a budget that runs out leaves measured groups of every cell and searcher to borrow
    from."""
    by_scenario: dict[tuple[str, str], list[GroupKey]] = defaultdict(list)
    for k in keys:
        by_scenario[k[:2]].append(k)
    lists = []
    for members in by_scenario.values():
        cells = list(dict.fromkeys(k[2] for k in members))
        searchers = list(dict.fromkeys(k[3] for k in members))
        rank = {
            k: (
                (searchers.index(k[3]) - cells.index(k[2])) % len(searchers),
                cells.index(k[2]),
            )
            for k in members
        }
        lists.append(sorted(members, key=rank.__getitem__))
    out: list[GroupKey] = []
    for i in range(max((len(v) for v in lists), default=0)):
        out.extend(v[i] for v in lists if i < len(v))
    return out


def _borrow(key: GroupKey, known: dict[GroupKey, GroupEstimate]) -> GroupEstimate:
    """A group not piloted, from the piloted groups of its scenario: a cell effect times a
    searcher effect (fitted on the logarithms) when its cell and its searcher were both
    piloted elsewhere; else the mean of its searcher's groups, of its cell's, of its
    scenario's, of everything piloted."""
    mine = {
        k: e
        for k, e in known.items()
        if k[:2] == key[:2] and not e.failed and e.source != "borrowed" and e.seconds > 0
    }
    cells = {k[2] for k in mine}
    searchers = {k[3] for k in mine}
    if key[2] in cells and key[3] in searchers and len(mine) >= 3:
        seconds = _two_factor(mine, key, lambda e: e.seconds)
        cycles = _two_factor(mine, key, lambda e: max(e.cycles, 1.0))
        capped = sum(e.capped for e in mine.values()) / len(mine)
        at_budget = sum(e.at_budget for e in mine.values()) / len(mine)
        return GroupEstimate(cycles, seconds, capped, source="borrowed", at_budget=at_budget)
    everything = [e for e in known.values() if not e.failed and e.source != "borrowed"]
    for ests in (
        [e for k, e in mine.items() if k[3] == key[3]],
        [e for k, e in mine.items() if k[2] == key[2]],
        list(mine.values()),
        everything,
    ):
        if ests:
            n = len(ests)
            return GroupEstimate(
                sum(e.cycles for e in ests) / n,
                sum(e.seconds for e in ests) / n,
                sum(e.capped for e in ests) / n,
                source="borrowed",
                at_budget=sum(e.at_budget for e in ests) / n,
            )
    return GroupEstimate(0.0, 0.0, 0.0, source="borrowed")


def _two_factor(known: dict[GroupKey, GroupEstimate], key: GroupKey, value) -> float:
    """``exp(cell effect + searcher effect)`` fitted to ``log(value)`` of the known groups by a
    few rounds of alternating means."""
    logs = {k: math.log(max(value(e), 1e-12)) for k, e in known.items()}
    cell = {k[2]: 0.0 for k in logs}
    searcher = {k[3]: 0.0 for k in logs}
    for _ in range(50):
        for c in cell:
            vals = [v - searcher[k[3]] for k, v in logs.items() if k[2] == c]
            cell[c] = sum(vals) / len(vals)
        for s in searcher:
            vals = [v - cell[k[2]] for k, v in logs.items() if k[3] == s]
            searcher[s] = sum(vals) / len(vals)
    return math.exp(cell[key[2]] + searcher[key[3]])


def _computed(spec: TrialSpec, registry: Registry) -> bool:
    """Whether the trial's run length is computed, not simulated (harness/engine/run_length.py): its
    cost does not grow with its budget, so its pilot is the whole trial."""
    from harness.space import ControlSpace

    try:
        factory = registry.get("searcher", spec.searcher.name).factory
        return spec.cell.exact_for(factory, ControlSpace(**spec.cell.space).n_config)
    except Exception:  # noqa: BLE001 - a searcher that cannot be looked up pilots as usual
        return False


def _first_cap(spec: TrialSpec) -> int:
    return FIRST_STEPS if spec.cell.closed_loop is not None else FIRST_CYCLES


def _limit(spec: TrialSpec) -> int:
    """The most a pilot can be given: the trial's budget (cycles), or its step limit."""
    loop = spec.cell.closed_loop
    if loop is not None:
        return int(loop.get("max_steps", 200))
    return int(spec.cell.budget)


def _units(spec: TrialSpec, result: TrialResult) -> int:
    """What a pilot's cost is proportional to: cycles, or a drive's control steps."""
    if spec.cell.closed_loop is not None:
        return int((result.drive or {}).get("steps", 0))
    return int(result.cycles)


def _capped_spec(spec: TrialSpec, cap: int) -> TrialSpec:
    cell = spec.cell
    if cell.closed_loop is not None:
        loop = {**cell.closed_loop, "max_steps": min(cap, _limit(spec))}
        return dataclasses.replace(spec, cell=dataclasses.replace(cell, closed_loop=loop))
    return dataclasses.replace(spec, cell=dataclasses.replace(cell, budget=min(cap, cell.budget)))


@dataclass
class _Pilot:
    """What a group's pilots measured: the last one's result, cap and costs, and a fit of
    its trial's cost as ``fixed + per_unit * units`` (units: cycles, or a drive's steps)."""

    result: TrialResult
    cap: int
    finished: bool  # the last pilot ran its trial exactly as the real one will
    cost: float  # CPU seconds of the last pilot, its table included
    table: float  # of which tabulating (once per instance: the first searcher's)
    fixed: float  # CPU seconds of a trial besides its units (its table included)
    per_unit: float
    world: float = 0.0  # of ``cost``, building the drive's world (it was not built before)

    def estimate(self, spec: TrialSpec, hazard: float = 0.0) -> GroupEstimate:
        """The group's estimate; ``hazard``: a drive cut short ends early with this chance a
        step (:func:`_expected_steps`)."""
        if self.finished:
            cost = self.cost - self.world
            return GroupEstimate(float(self.result.cycles), cost, 0.0, world_s=self.world)
        if spec.cell.closed_loop is not None:
            steps = _expected_steps(spec, self.result, hazard)
            cycles = steps * self.result.cycles / max(1, _units(spec, self.result))
            seconds = self.fixed + self.per_unit * steps
            return GroupEstimate(cycles, seconds, 1.0, world_s=self.world)
        targets = spec.cell.stop == "targets"
        cycles = _expected_cycles(self.result, int(spec.cell.budget), targets)
        # a trial that runs to its budget has known cycles: only their rate is extrapolated
        seconds = self.fixed + self.per_unit * cycles
        top = _at_budget(cycles, spec) if targets else 0.0
        return GroupEstimate(float(cycles), seconds, float(targets), at_budget=top)


def _at_budget(cycles: float, spec: TrialSpec) -> float:
    """1 when a trial cut short is put at its budget (``GroupEstimate.at_budget``), else 0."""
    return float(cycles >= spec.cell.budget)


def _random_pace(result: TrialResult) -> float | None:
    """Random search's expected cycles to the hardest target, ``n_config / K`` (None when a K
    is unknown)."""
    ks = [t.K for t in result.targets.values()]
    if not ks or any(k is None or k < 1 for k in ks):
        return None
    return result.n_config / min(ks)


def _own_pace(groups: dict[GroupKey, TrialSpec], final: dict[GroupKey, _Pilot]) -> dict:
    """Better guesses for searchers cut short that have a pace of their own (not random or grid
    search): a power law ``cycles = a (n_config / K) ** b`` (0 <= b <= 1) fitted to the same
    searcher's finished pilots in the same scenario when they differ in n_config / K, else
    their median share of random search's pace; at least what the pilot ran, at most the
    budget."""
    points: dict[tuple, list[tuple[float, float]]] = defaultdict(list)
    for k, p in final.items():
        x = _random_pace(p.result)
        reached = all(t.cycles is not None for t in p.result.targets.values())
        if p.finished and x and reached and p.result.cycles > 0:
            points[(k[0], k[1], k[3])].append((math.log(x), math.log(p.result.cycles)))
    out = {}
    for k, p in final.items():
        spec = groups[k]
        pts = points.get((k[0], k[1], k[3]), [])
        x = _random_pace(p.result)
        if (
            p.finished
            or x is None
            or spec.cell.closed_loop is not None
            or spec.cell.stop != "targets"
            or spec.searcher.name in _BUDGET_BOUND
            or not pts
        ):
            continue
        mx = sum(a for a, _ in pts) / len(pts)
        my = sum(b for _, b in pts) / len(pts)
        sxx = sum((a - mx) ** 2 for a, _ in pts)
        if sxx > 1e-9:
            slope = min(1.0, max(0.0, sum((a - mx) * (b - my) for a, b in pts) / sxx))
            cycles = math.exp(my + slope * (math.log(x) - mx))
        else:  # one n_config / K among them: its median share of random search's pace
            ratios = sorted(b - a for a, b in pts)
            cycles = x * math.exp(ratios[len(ratios) // 2])
        cycles = min(float(spec.cell.budget), max(float(p.result.cycles), cycles))
        top = _at_budget(cycles, spec)
        out[k] = GroupEstimate(cycles, p.fixed + p.per_unit * cycles, 1.0, at_budget=top)
    return out


def _stable(rate: float, p: _Pilot) -> bool:
    """The cost per unit barely moved with 4x the units."""
    return p.cap >= 64 * FIRST_CYCLES and abs(p.per_unit - rate) <= 0.15 * max(rate, 1e-12)


def _may_finish(spec: TrialSpec, p: _Pilot) -> bool:
    """Whether a longer pilot might end the trial: it stops at targets, and random search's
    pace would reach them within the budget (else it is a random or grid search bound to run
    to its budget, whose cycles are known)."""
    if spec.cell.closed_loop is not None or spec.cell.stop != "targets":
        return spec.cell.closed_loop is not None
    return spec.searcher.name not in _BUDGET_BOUND or (
        _expected_cycles(p.result, int(spec.cell.budget), True) < spec.cell.budget
    )


#: searchers whose cycles to a target are those of sampling (random) or of a fixed order
#: (grid refinement): a pilot cut short predicts them from K and n_config, not from its length
_BUDGET_BOUND = ("random", "grid-refinement")


def _pilot(spec, registry, tables, cap: int, before: _Pilot | None = None) -> _Pilot:
    """Run ``spec`` capped at ``cap`` (cycles, or steps of a drive) and fit its cost: from
    this pilot and ``before`` (a pilot of the same trial at a lower cap), or for a drive from
    its own steps (the first step of a drive builds the corridor's lazy parts: its later
    steps are the cost of a step)."""
    t0, w0, c0 = time.process_time(), time.perf_counter(), compiling_s()
    tab0 = tables.cpu_s if isinstance(tables, TimedTables) else 0.0
    built = WORLD_BUILDS["count"]
    result = run_trial(_capped_spec(spec, cap), registry, tables=tables)
    # numba's compiling (or loading compiled code) is a worker's one-off cost: calibrate()
    # counts it in the warm-up, not in the trial (as a trial's wall_s leaves it out)
    compiled = compiling_s() - c0
    cpu = max(0.0, time.process_time() - t0 - compiled)
    wall = max(0.0, time.perf_counter() - w0 - compiled)
    table = (tables.cpu_s if isinstance(tables, TimedTables) else 0.0) - tab0
    units = max(1, _units(spec, result))
    finished = _finished_under(spec, result, cap)
    search = max(0.0, cpu - table)
    if spec.cell.closed_loop is not None:
        steps = [r["wall_s"] + r["table_s"] for r in (result.drive or {}).get("step_records", [])]
        later = sorted(steps[1:]) or steps or [wall]
        step_wall = later[len(later) // 2]
        cpu_per_wall = cpu / wall if wall > 0 else 1.0
        per_unit = step_wall * cpu_per_wall
        fixed = max(0.0, cpu - per_unit * units)
        if WORLD_BUILDS["count"] > built:  # it built its world: what its steps do not explain
            return _Pilot(result, cap, finished, cpu, table, 0.0, per_unit, world=fixed)
        # its first step beyond a step's cost is the world's lazy parts this space reaches
        # (closed-loop-collision's ndiv-5 drives: 83 ms, then 4-9 ms a step, and 8 ms for the
        # first step of every later drive on that world): the world's, paid once, not the
        # group's, which had charged it to each of 40 trials
        lazy = max(0.0, (steps[0] if steps else 0.0) - step_wall) * cpu_per_wall
        world = min(fixed, lazy)
        return _Pilot(result, cap, finished, cpu, table, fixed - world, per_unit, world=world)
    if before is not None:
        table = before.table  # tabulated by the first pilot; the instance's cost
        b_search = max(0.0, before.cost - before.table)
        b_units = max(1, _units(spec, before.result))
        if units > b_units and search > b_search:
            per_unit = (search - b_search) / (units - b_units)
            fixed = max(0.0, search - per_unit * units) + table
            return _Pilot(result, cap, finished, cpu + table, table, fixed, per_unit)
    return _Pilot(result, cap, finished, cpu, table, table, search / units)


class TimedTables(Tables):
    """:class:`~harness.engine.tables.Tables` that also counts the CPU seconds spent tabulating, so
    that a pilot's table (a cost of its cell's instance, paid once by the first searcher)
    is told apart from its search (a cost per cycle)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.cpu_s = 0.0

    def compute(self, *args, **kwargs):
        t0 = time.process_time()
        try:
            return super().compute(*args, **kwargs)
        finally:
            self.cpu_s += time.process_time() - t0


def _finished_under(spec: TrialSpec, result: TrialResult, cap: int) -> bool:
    """Whether a pilot capped at ``cap`` ran its trial exactly as the real one would."""
    if spec.cell.closed_loop is not None:
        drive = result.drive or {}
        return cap >= _limit(spec) or drive.get("stop") != "max_steps"
    return cap >= spec.cell.budget or result.exhausted or result.cycles < cap


def _expected_steps(spec: TrialSpec, result: TrialResult, hazard: float = 0.0) -> float:
    """A drive cut short: the steps its pace along the corridor needs to reach the end (at
    most its step limit), or with a ``hazard`` of ending early (a collision) at each step,
    the expected steps until it ends either way: ``steps + (1 - (1 - h) ** r) / h`` for the
    ``r`` steps it has still to go."""
    drive = result.drive or {}
    steps, progress, end = drive.get("steps", 0), drive.get("progress", 0.0), drive.get("end")
    limit = _limit(spec)
    if not steps or not end or progress <= 0:
        to_end = limit
    else:
        to_end = int(min(limit, max(steps, math.ceil(steps * end / progress))))
    more = to_end - steps
    if hazard <= 0 or more <= 0:
        return float(to_end)
    return steps + (1 - (1 - min(1.0, hazard)) ** more) / min(1.0, hazard)


def _survival(groups: dict[GroupKey, TrialSpec], final: dict[GroupKey, _Pilot]) -> dict:
    """Drives cut short, re-estimated with a hazard of ending early (a collision) at each
    step: their cell's early ends among its pilots (every searcher's) over the steps they
    drove, held towards their scenario's by ``HAZARD_PRIOR_STEPS`` steps at the scenario's
    rate (its ends plus ``HAZARD_PRIOR_ENDS`` over its steps). A pilot of 3 steps that did
    not collide says little of step 4: in a thin corridor most drives collide within a few
    steps, and a pace to the corridor's end overestimated their cost 3-8x."""
    ends: dict[tuple, float] = defaultdict(float)  # by scenario (k[:2]) and by cell (k[:3])
    steps: dict[tuple, int] = defaultdict(int)
    for k, p in final.items():
        if groups[k].cell.closed_loop is not None:
            drive = p.result.drive or {}
            for where in (k[:2], k[:3]):
                steps[where] += int(drive.get("steps", 0))
                ends[where] += drive.get("stop") not in (None, "end", "max_steps")
    out = {}
    for k, p in final.items():
        if groups[k].cell.closed_loop is None or p.finished or not steps[k[:2]]:
            continue
        scenario = (ends[k[:2]] + HAZARD_PRIOR_ENDS) / steps[k[:2]]
        cell = (ends[k[:3]] + HAZARD_PRIOR_STEPS * scenario) / (steps[k[:3]] + HAZARD_PRIOR_STEPS)
        out[k] = p.estimate(groups[k], cell)
    return out


def _expected_cycles(result: TrialResult, budget: int, stops_at_targets: bool) -> int:
    """A capped pilot's guess at its trial's cycles: random search's expectation,
    ``n_config / K`` for the hardest target (at least what the pilot already ran, at most
    the budget), when the trial stops at its targets and every K is known; else the budget."""
    ks = [t.K for t in result.targets.values()]
    if not stops_at_targets or not ks or any(k is None or k < 1 for k in ks):
        return budget
    return int(min(budget, max(result.cycles, result.n_config / min(ks))))


class EstimateCache:
    """Group estimates on disk, one small JSON file each (atomic; concurrent runs are safe).

    ``root`` None: ``hillbench-cache/estimates/`` (or under ``HILLBENCH_CACHE``); ``write``
    False reads only (``validate`` writes nothing)."""

    def __init__(self, root: str | Path | None = None, write: bool = True) -> None:
        self.root = Path(root) if root is not None else cache_root().parent / "estimates"
        self.write = write

    @staticmethod
    def key(spec: TrialSpec, registry: Registry) -> str:
        return digest({"format": _FORMAT, "trial": registry.trial_identity(spec)}, 24)

    def get(self, key: str) -> GroupEstimate | None:
        try:
            data = json.loads((self.root / f"{key}.json").read_text())
            return GroupEstimate(**data)
        except (OSError, ValueError, TypeError):
            return None

    def put(self, key: str, est: GroupEstimate) -> None:
        self._write(f"{key}.json", dataclasses.asdict(est))

    def get_fixed(self, what: str) -> float | None:
        """A worker's fixed cost measured before: ``"warmup"`` or ``"startup"`` seconds."""
        try:
            return float(json.loads((self.root / "fixed.json").read_text())[what])
        except (OSError, ValueError, TypeError, KeyError):
            return None

    def put_fixed(self, **seconds: float) -> None:
        try:
            data = json.loads((self.root / "fixed.json").read_text())
        except (OSError, ValueError):
            data = {}
        self._write("fixed.json", {**data, **seconds})

    def _write(self, name: str, data: dict) -> None:
        if not self.write:
            return
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            tmp = self.root / f".{name}.{os.getpid()}.tmp"
            tmp.write_text(json.dumps(data))
            os.replace(tmp, self.root / name)
        except OSError:  # an unwritable cache costs the next run its calibration, nothing else
            pass


# -------------------------------------------------------------------------- summaries


def summarize(
    name: str,
    specs: Sequence[TrialSpec],
    estimates: dict[GroupKey, GroupEstimate],
    calibration_s: float,
    recording=None,
    report: Callable[[Sequence[TrialSpec]], float] | None = None,
) -> SuiteEstimate:
    """Suite ``name``'s estimate: its trials', each drive world's build once, and what the
    trials ``recording`` (a :class:`~harness.recording.RecordingPolicy`, or None) records
    add; ``report``, the report's cost model (:func:`harness.report.cost.report_seconds`),
    prices the report."""
    cycles = seconds = bound = ceiling = 0.0
    borrowed: set[GroupKey] = set()
    failed: dict[GroupKey, str] = {}
    builds: dict[str, float] = {}  # a drive's world (plugin and options): CPU s of a build
    worlds: set[tuple[str, int]] = set()  # the world instances the drives are on
    for spec in specs:
        key = group_of(spec)
        g = estimates[key]
        cycles += g.cycles
        seconds += g.seconds
        bound += g.seconds * g.capped
        ceiling += g.seconds * g.at_budget
        if recording is not None and recording.records(spec):
            seconds += record_seconds(spec, g, recording.max_cycles)
        if spec.cell.closed_loop is not None and spec.cell.world is not None:
            world = canonical(spec.cell.world.describe())
            builds[world] = max(builds.get(world, 0.0), g.world_s)
            worlds.add((world, spec.world_seed))
        if g.source == "borrowed":
            borrowed.add(key)
        if g.failed:
            failed[key] = (
                f"searcher {spec.searcher.label!r} in {spec.cell.scenario} "
                f"{spec.cell.label}: {g.error}"
            )
    guess = max(builds.values(), default=0.0)  # a world none of whose pilots built it
    seconds += sum(builds[w] or guess for w, _ in worlds)  # each built once (a task's drives)
    n_groups = len({group_of(s) for s in specs})
    return SuiteEstimate(
        name, len(specs), cycles, seconds, bound, calibration_s,
        report_s=report(specs) if report is not None else 0.0, borrowed=len(borrowed),
        groups=n_groups, failed=list(failed.values()), ceiling_seconds=ceiling,
    )  # fmt: skip


def estimate_suites(
    specs: Sequence[TrialSpec],
    registry: Registry,
    tables: Tables | None = None,
    *,
    budget_s: float = CALIBRATION_S,
    cache: EstimateCache | None = None,
    say: Callable[[str], None] | None = None,
) -> tuple[list[SuiteEstimate], Calibration]:
    """Calibrate ``specs`` (one budget for all) and summarize them suite by suite."""
    cal = calibrate(specs, registry, tables, budget_s=budget_s, cache=cache, say=say)
    return summarize_suites(specs, cal), cal


def summarize_suites(
    specs: Sequence[TrialSpec],
    cal: Calibration,
    recording=None,
    report: Callable[[Sequence[TrialSpec]], float] | None = None,
) -> list[SuiteEstimate]:
    """One :class:`SuiteEstimate` per suite of ``specs``, from a calibration; ``recording``:
    the run's recording policy, or None; ``report``: the report's cost model, or None."""
    by_suite: dict[str, list[TrialSpec]] = defaultdict(list)
    for spec in specs:
        by_suite[spec.cell.suite].append(spec)
    return [
        summarize(n, members, cal.groups, cal.seconds, recording, report)
        for n, members in by_suite.items()
    ]


def calibrating_line(n: int, budget_s: float = CALIBRATION_S) -> str:
    """What a calibration about to pilot ``n`` groups says first (``run`` and ``validate``)."""
    return (
        f"calibrating {n} searcher-and-cell group{'s' if n != 1 else ''} here (at most "
        f"~{budget_s:.0f} s of pilots, and any one-off compiling; --no-estimate skips this)"
    )


def uncached(specs: Iterable[TrialSpec], registry: Registry, cache: EstimateCache) -> int:
    """How many groups of ``specs`` a calibration would pilot (not in ``cache``)."""
    firsts: dict[GroupKey, TrialSpec] = {}
    for spec in specs:
        key = group_of(spec)
        if key not in firsts or spec.trial < firsts[key].trial:
            firsts[key] = spec
    return sum(cache.get(cache.key(s, registry)) is None for s in firsts.values())


def load_note(workers: int, own: float = 0.0, seconds: float | None = None) -> str:
    """``""`` on an idle machine, else how busy it is and what that does to the estimate.

    ``own``: processes of this run already counted in the load average (the calibration);
    ``seconds``: the idle estimate, to say what the load makes of it."""
    try:
        load = os.getloadavg()[0]
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return ""
    others = max(0.0, load - own)
    factor = max(1.0, (others + workers) / cores)
    if factor < 1.3:
        return ""
    return (
        f"the machine is busy now (load average {load:.1f} on {cores} cores): this estimate "
        f"assumes idle workers; at this load expect up to ~{factor:.1f}x as long"
        + (f" (~{duration(seconds * factor)})" if seconds is not None else "")
    )


# -------------------------------------------------------------------------- during the run


class WorkModel:
    """The seconds left in a run, re-estimated as its trials finish.

    A pending trial is worth its group's measured mean wall time (held towards the group's
    scaled estimate while few have finished) plus what a trial costs outside its own wall
    time, and a task what a task costs (both measured over the recent trials). Given the
    run's tasks (:meth:`plan_tasks`), the time left is when the workers taking them in order
    finish the last; else the work is shared by the workers. The trials ``recording`` (the
    run's recording policy, or None) records are a group of their own: a group's first trial
    is recorded and run first, and recording costs it several times its wall time."""

    def __init__(
        self,
        pending: Iterable[TrialSpec],
        estimates: dict[GroupKey, GroupEstimate],
        workers: int,
        clock=time.monotonic,
        recording=None,
    ) -> None:
        self.recording = recording
        self.left: dict[tuple, int] = defaultdict(int)
        extra: dict[tuple, float] = {}
        for spec in pending:
            key = self._key(spec)
            self.left[key] += 1
            if len(key) > 4 and key[:4] in estimates:
                extra[key] = record_seconds(spec, estimates[key[:4]], recording.max_cycles)
        self.prior = {
            k: estimates[k[:4]].seconds + extra.get(k, 0.0) for k in self.left if k[:4] in estimates
        }
        self.done_n: dict[tuple, int] = defaultdict(int)
        self.done_s: dict[tuple, float] = defaultdict(float)
        self.workers = max(1, workers)
        self.clock = clock
        self.busy = 0.0  # wall seconds of the trials finished this run, summed
        # (when, busy, workers with a task, tasks ended) as each trial finished: overheads()
        self._marks: list[tuple[float, float, int, int]] = []
        self._task_of: dict[int, int] = {}  # id(spec) -> its task (plan_tasks)
        self._tasks: list[dict[GroupKey, int]] = []  # each task's trials left, by group
        self._begun: set[int] = set()  # tasks with a trial finished: under way
        self._open = 0  # tasks with trials left
        # the tasks on a worker now -> since when on its current trial (_in_flight): the task's
        # last trial's end, or when a worker was freed to take it (tasks go out in order)
        self._since: dict[int, float] = {}
        self._handed = 0  # tasks handed out so far

    def _key(self, spec: TrialSpec) -> tuple:
        """The trial's group, and ``"recorded"`` after it when the run records it."""
        group = group_of(spec)
        recorded = self.recording is not None and self.recording.records(spec)
        return (*group, "recorded") if recorded else group

    def expected(self, spec: TrialSpec) -> float | None:
        """A pending trial's wall seconds as estimated before the run (its group's estimate,
        its recording's cost included), or None for a trial the estimate does not know: what
        :func:`~harness.suite.executors.make_tasks` sizes and orders the tasks by."""
        return self.prior.get(self._key(spec))

    def plan_tasks(self, tasks: Sequence[Sequence[TrialSpec]]) -> None:
        """The run's tasks (each run by one worker, in order), in the order they are handed
        out: the time left is then that of the workers taking them, not the work over the
        workers, which is wrong when few tasks are left (a closed-loop run's are a corridor's
        drives each, a few dozen trials)."""
        self._task_of = {id(spec): n for n, task in enumerate(tasks) for spec in task}
        self._tasks = []
        for task in tasks:
            left: dict[tuple, int] = defaultdict(int)
            for spec in task:
                left[self._key(spec)] += 1
            self._tasks.append(left)
        self._open = sum(1 for t in self._tasks if t)

    def finished(self, spec: TrialSpec, result: TrialResult) -> None:
        key = self._key(spec)
        if self.left[key] > 0:
            self.left[key] -= 1
        self.done_n[key] += 1
        self.done_s[key] += result.wall_s
        now = self.clock()
        if not self._marks:  # the trials began when the first one did
            self._marks.append((now - result.wall_s, 0.0, self.workers, 0))
            self._hand_out(self.workers, now - result.wall_s)
        task = self._task_of.get(id(spec))
        if task is not None and self._tasks[task].get(key, 0) > 0:
            self._tasks[task][key] -= 1
            self._begun.add(task)
            self._since[task] = now
            if not any(self._tasks[task].values()):
                self._open -= 1
                del self._since[task]
                self._hand_out(1, now)  # its worker takes the next task
        self.busy += result.wall_s
        closed = len(self._tasks) - self._open if self._tasks else 0
        self._marks.append((now, self.busy + self._in_flight(now), self._occupied(), closed))

    def _in_flight(self, now: float) -> float:
        """Worker seconds spent so far on the trials running now (0 when the tasks are not
        known): a task under way has been on its next trial since its last one ended, and a
        task handed out with none ended since a worker was freed to take it (the run's start,
        or when a task ended: the tasks go out in order). Counted as work, not as overhead:
        while one worker was inside a 5-s trial the other finished a hundred light ones, and
        that stretch had charged the 5 s to them, 85 ms a trial (the ETA read 513 s for 77 s
        left)."""
        return sum(now - since for since in self._since.values())

    def _hand_out(self, n: int, when: float) -> None:
        """The next ``n`` tasks, in order, go to workers freed at ``when`` (a task an executor
        ran out of order, done already, is not on a worker)."""
        for task in range(self._handed, min(len(self._tasks), self._handed + n)):
            if any(self._tasks[task].values()):
                self._since.setdefault(task, when)
        self._handed = min(len(self._tasks), self._handed + n)

    def _occupied(self) -> int:
        """Workers with a task to run (all of them, when the tasks are not known)."""
        if not self._tasks:
            return self.workers
        return min(self.workers, self._open)

    def scale(self) -> float:
        """How the finished trials' wall time compared with their estimates (1 before any):
        the median over the groups measured so far of their mean over their estimate. A
        median, not a ratio of sums: in a suite where one group costs 1000x the others, its
        misestimate (a heavy-tailed run length its pilots missed) must not scale them all."""
        ratios = [
            self.done_s[k] / self.done_n[k] / self.prior[k]
            for k in self.done_n
            if self.done_n[k] and self.prior.get(k, 0.0) > 0 and len(k) == 4  # not recorded
        ]
        ratios = [r for r in ratios if r > 0]
        # held towards 1 by SCALE_PRIOR_GROUPS pseudo-groups: one group's first trial (a
        # corridor built in it, 100x its estimate) had scaled every group, and the ETA read
        # 16.9 h for a 5-min run until the next trials came in
        return statistics.median([*ratios, *[1.0] * SCALE_PRIOR_GROUPS]) if ratios else 1.0

    def per_trial(self, key: tuple, scale: float | None = None) -> float:
        """A pending trial's wall seconds: the group's finished trials' mean, held towards its
        (scaled) estimate by ``PRIOR_WEIGHT`` pseudo-trials while few have finished (the
        first to finish are the short ones: a mean of two says little about a long tail).
        ``scale``: :meth:`scale`, when the caller has it already."""
        prior = self.prior.get(key, 0.0) * (self.scale() if scale is None else scale)
        n = self.done_n[key]
        if not n:
            return prior
        if key not in self.prior:
            return self.done_s[key] / n
        return (self.done_s[key] + PRIOR_WEIGHT * prior) / (n + PRIOR_WEIGHT)

    def overhead(self) -> float:
        """Worker seconds a trial costs beyond its own wall time (see :meth:`overheads`)."""
        return self.overheads()[1]

    def overheads(self) -> tuple[float, float]:
        """Worker seconds beyond the trials' wall times, per task and per trial, from the last
        ``OVERHEAD_WINDOW`` share of the finished trials (at least ``OVERHEAD_MIN``): the
        workers' time there not spent inside a trial, in ``OVERHEAD_PARTS`` stretches, fitted
        as ``per_task * tasks ended + per_trial * trials ended``. Thousands of millisecond
        trials are paced by them, not by their wall times; a task's share (handing it out,
        its worker's set-up) must not be charged to each of the 64 trials of a later task.
        Where every stretch ended as many tasks as trials, it is all the tasks'."""
        n = len(self._marks) - 1
        if n < OVERHEAD_MIN:
            return 0.0, 0.0
        back = max(OVERHEAD_MIN, int(OVERHEAD_WINDOW * n))
        ended = self._marks[-1][3]
        while self._tasks and back < n and ended - self._marks[-1 - back][3] < OVERHEAD_TASKS:
            back = min(n, 2 * back)
        marks = self._marks[-1 - back :]
        step = max(1, back // OVERHEAD_PARTS)
        rows = []  # (idle worker seconds, tasks ended, trials ended) per stretch
        for i in range(0, back, step):
            part = marks[i : i + step + 1]
            worked = sum(m[2] * (m[0] - b[0]) for b, m in zip(part, part[1:], strict=False))
            idle = worked - (part[-1][1] - part[0][1])
            rows.append((idle, part[-1][3] - part[0][3], len(part) - 1))
        return _two_costs(rows) if self._tasks else (0.0, max(0.0, _ratio(rows, 2)))

    def seconds_left(self, suite: str | None = None) -> float:
        """Wall seconds until the run (or the work of one suite) ends."""
        scale = self.scale()  # once: the progress asks after every trial
        if self._tasks:
            return self._makespan(suite, scale, *self.overheads())
        overhead = self.overhead()
        mine = [(k, n) for k, n in self.left.items() if n and (suite is None or k[0] == suite)]
        work = sum(n * self.per_trial(k, scale) for k, n in mine)
        trials = sum(n for _, n in mine)
        return (work + trials * overhead) / min(self.workers, max(1, trials))

    def _makespan(self, suite: str | None, scale: float, per_task: float, overhead: float) -> float:
        """When the last task holding ``suite``'s trials (any, for None) ends, the workers
        taking the tasks left in order, each as soon as it is free: tasks under way (some
        trials done) first, each on a worker of its own."""
        cost = [
            sum(n * (self.per_trial(k, scale) + overhead) for k, n in t.items() if n) + per_task
            for t in self._tasks
        ]
        left = [n for n, t in enumerate(self._tasks) if any(t.values())]
        started = [n for n in left if n in self._begun]
        queued = [n for n in left if n not in self._begun]
        free = sorted(cost[n] for n in started) + [0.0] * max(0, self.workers - len(started))
        heapq.heapify(free)
        ends = {n: cost[n] for n in started}
        for n in queued:
            ends[n] = heapq.heappop(free) + cost[n]
            heapq.heappush(free, ends[n])
        mine = [
            end
            for n, end in ends.items()
            if suite is None or any(k[0] == suite and c for k, c in self._tasks[n].items())
        ]
        return max(mine, default=0.0)


def _ratio(rows: list[tuple[float, int, int]], column: int) -> float:
    """``sum(y * x) / sum(x * x)`` of the rows' first column on ``column``: y = c x."""
    xx = sum(r[column] ** 2 for r in rows)
    return sum(r[0] * r[column] for r in rows) / xx if xx else 0.0


def _two_costs(rows: list[tuple[float, int, int]]) -> tuple[float, float]:
    """Non-negative ``(a, b)`` fitting ``y = a * tasks + b * trials`` to ``rows`` of
    ``(y, tasks, trials)`` by least squares; all of it ``a`` where the two cannot be told
    apart (every row ended as many tasks as trials), all ``b`` where no task ended."""
    skk = sum(r[1] * r[1] for r in rows)
    snn = sum(r[2] * r[2] for r in rows)
    skn = sum(r[1] * r[2] for r in rows)
    syk = sum(r[0] * r[1] for r in rows)
    syn = sum(r[0] * r[2] for r in rows)
    det = skk * snn - skn * skn
    if not skk:  # no task ended: all of it the trials'
        return 0.0, max(0.0, _ratio(rows, 2))
    if all(r[1] == r[2] for r in rows) or det <= 1e-9 * max(1.0, skk * snn):
        return max(0.0, _ratio(rows, 1)), 0.0
    a, b = (syk * snn - syn * skn) / det, (syn * skk - syk * skn) / det
    if a < 0:
        return 0.0, max(0.0, _ratio(rows, 2))
    if b < 0:
        return max(0.0, _ratio(rows, 1)), 0.0
    return a, b


def duration(seconds: float) -> str:
    """``12 min``, ``1.3 h``, ``40 s``: a rough span for an estimate."""
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    if seconds < 5400:
        return f"{round(seconds / 60)} min"
    return f"{seconds / 3600:.1f} h"
