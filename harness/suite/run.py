"""A suite, and running it: every trial of every cell, on an executor, into the results store.

Design notes: docs/design-notes.md, `harness.suite.run`.
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness import __version__
from harness.engine.tables import table_predicate
from harness.errors import Interrupted
from harness.registry.registry import Registry
from harness.results import TrialResult
from harness.specs import Suite, TrialSpec
from harness.store.database import DEFAULT_DB, PlanEntry, ResultsStore, StoredTrial
from harness.suite.executors import (
    Executor,
    WorkerConfig,
    WorkItem,
    make_executor,
    make_tasks,
    prime,
    refuse,
)
from harness.suite.pool import STOP
from harness.suite.progress import SuiteProgress


@dataclass
class SuitePlan:
    """Every trial of the suites, by identity: a cell two scenarios share is one identity."""

    entries: list[PlanEntry] = field(default_factory=list)  # in suite order, with names
    where: dict[str, list[tuple[str, tuple]]] = field(default_factory=lambda: defaultdict(list))
    unique: dict[str, TrialSpec] = field(default_factory=dict)  # identity -> first spec
    cells: dict[str, dict[tuple, list[int]]] = field(default_factory=dict)  # [total, stored]
    done: set[str] = field(default_factory=set)  # stored ok: resumed
    retry: set[str] = field(default_factory=set)  # stored failed: run again
    pending: list[WorkItem] = field(default_factory=list)
    elsewhere: dict[str, int] = field(default_factory=dict)  # claimed by another live run

    @property
    def listed(self) -> int:
        """Trials the suites list (a trial two scenarios share counts in both)."""
        return len(self.entries)

    @property
    def resumed(self) -> int:
        """Listed trials already stored: the run skips them."""
        return sum(len(self.where[i]) for i in self.done)

    @property
    def to_run(self) -> int:
        """Listed trials still to run: ``listed - resumed`` (the progress counts these)."""
        return self.listed - self.resumed


def plan_suites(suites: Sequence[Suite], registry: Registry, store: ResultsStore) -> SuitePlan:
    """What a run of ``suites`` lists, what the store already has, and what is left to run.

    Trials are keyed by :meth:`Registry.trial_identity` (their description and code).
    """
    plan = SuitePlan()
    for suite in suites:
        plan.cells[suite.name] = {}
        for spec in suite.trial_specs():
            ident = registry.trial_identity(spec)
            plan.entries.append(
                PlanEntry(suite.name, spec.cell.scenario, dict(spec.cell.cell), ident)
            )
            key = (spec.cell.scenario, spec.cell.label)
            plan.where[ident].append((suite.name, key))
            plan.cells[suite.name].setdefault(key, [0, 0])[0] += 1
            plan.unique.setdefault(ident, spec)
    plan.done = store.finished(plan.unique)
    plan.retry = store.failed(plan.unique)
    plan.pending = [WorkItem(s, i) for i, s in plan.unique.items() if i not in plan.done]
    for ident in plan.done:
        for suite_name, key in plan.where[ident]:
            plan.cells[suite_name][key][1] += 1
    return plan


@dataclass
class SuiteRun:
    """What a run did: its trials as stored, suite by suite, and its counts."""

    run_id: int
    store_path: Path
    plan: SuitePlan
    trials: dict[str, list[StoredTrial]]  # suite name -> its trials, in suite order
    ran: int  # trials run this time (each identity once)
    failed_now: int  # of those, failed
    wall_s: float

    @property
    def results(self) -> list[TrialResult]:
        """Every listed trial's result, suite after suite, resumed ones included."""
        return [t.result for trials in self.trials.values() for t in trials]

    @property
    def failed(self) -> list[StoredTrial]:
        """The listed trials stored as failed (left out of the statistics)."""
        return [t for trials in self.trials.values() for t in trials if not t.ok]


def run_suite(suite: Suite, registry: Registry, store: ResultsStore | str | Path = DEFAULT_DB,
              **options: Any) -> SuiteRun:  # fmt: skip
    """Run one suite; the options are those of :func:`run_suites`."""
    return run_suites([suite], registry, store, **options)


def run_suites(
    suites: Sequence[Suite],
    registry: Registry,
    store: ResultsStore | str | Path = DEFAULT_DB,
    *,
    executor: str = "process",
    jobs: int | None = None,
    dask_scheduler: str | None = None,
    recording: Any = None,
    argv: Sequence[str] = (),
    progress: SuiteProgress | None = None,
    on_start: Callable[[SuitePlan, Executor], None] | None = None,
) -> SuiteRun:
    """Run every trial of ``suites`` not yet in ``store`` and return what the store then holds.

    Args:
      suites: from :func:`harness.scenario.load_suite`, loaded with ``registry``.
      store: an open :class:`~harness.store.database.ResultsStore`, or the path of one (created).
      executor: ``"serial"``, ``"process"`` (a local pool, ``jobs`` workers, default one per
        core) or ``"dask"`` (``dask_scheduler``: an address, or ``"local"``).
      recording: a :class:`harness.recording.RecordingPolicy`, or None to record nothing.
      argv: the command line, kept with the run in the store.
      progress: shows the counts (default: none shown).
      on_start: called with the plan and the executor once the run is begun, before any trial.

    Raises :class:`~harness.errors.Interrupted` on Ctrl-C (the run is marked interrupted; what
    finished is stored) and :class:`~harness.suite.executors.ExecutorError` when the executor fails.
    A trial whose plugin raises does not raise: it is stored as failed (see ``SuiteRun.failed``).
    """
    if not isinstance(store, ResultsStore):
        with ResultsStore.open(store) as opened:
            return run_suites(
                suites, registry, opened, executor=executor, jobs=jobs,
                dask_scheduler=dask_scheduler, recording=recording, argv=argv,
                progress=progress, on_start=on_start,
            )  # fmt: skip
    versions = registry.versions()
    plan = plan_suites(suites, registry, store)
    if not plan.pending:
        executor = "serial"  # nothing to run: do not start a pool for it
    refuse(executor, plan.pending)  # before any worker starts or any run is recorded
    with make_executor(executor, jobs, dask_scheduler) as ex:
        run_id, progress, config, tasks = _begin(
            suites, registry, store, plan, ex, versions, recording, argv, progress, on_start
        )
        t0 = time.perf_counter()
        ran, failed_now = _execute(ex, tasks, config, plan, store, run_id, progress, recording)
        wall = time.perf_counter() - t0
    trials = {suite.name: store.load_plan(run_id, suite.name) for suite in suites}
    return SuiteRun(run_id, store.path, plan, trials, ran, failed_now, wall)


def _begin(suites, registry, store, plan, ex, versions, recording, argv, progress, on_start):
    """Record the run and its plan, claim its trials, and make the tasks: (run id, progress,
    worker config, tasks). A failure here ends the run as interrupted or failed."""
    run_id = store.begin_run(
        argv,
        ex.name,
        ex.jobs,
        versions,
        str(recording.root) if recording is not None else None,
        __version__,
    )
    try:  # until _execute takes over, a failure (a closed pipe, Ctrl-C) ends the run too
        store.plan(run_id, plan.entries)
        _leave_claimed(plan, store.claim(run_id, [item.identity for item in plan.pending]))
        if on_start is not None:
            on_start(plan, ex)
        progress = progress or SuiteProgress("quiet")
        _add_suites(progress, suites, plan)
        plugins = tuple(registry.modules)
        prime(plugins, registry)  # the serial executor runs here: no second registry load
        config = WorkerConfig(plugins=plugins, versions=versions, recording=recording)
        work = progress.work  # the estimate's seconds size and order the tasks, when known
        tasks = make_tasks(
            plan.pending, ex.jobs, shares_table=table_predicate(registry),
            cost=work.expected if work is not None else None,
        )  # fmt: skip
        if work is not None:  # the ETA follows the workers through the tasks
            work.plan_tasks([[item.spec for item in t.items] for t in tasks])
    except BaseException as err:
        store.end_run(run_id, "interrupted" if isinstance(err, KeyboardInterrupt) else "error")
        raise
    return run_id, progress, config, tasks


def _add_suites(progress: SuiteProgress, suites: Sequence[Suite], plan: SuitePlan) -> None:
    """Tell the progress each suite's trial counts, and its cells'."""
    for suite in suites:
        sc = plan.cells[suite.name]
        progress.add_suite(
            suite.name,
            sum(v[0] for v in sc.values()),
            sum(v[1] for v in sc.values()),
            {key: (f"{key[0]} {key[1]}", v[0], v[1]) for key, v in sc.items()},
        )


def _leave_claimed(plan: SuitePlan, taken: dict[str, int]) -> None:
    """Trials another live run on this store is running are its to run: not run twice here.
    The progress counts them as stored (they will be, by that run)."""
    if not taken:
        return
    plan.elsewhere = taken
    plan.pending = [item for item in plan.pending if item.identity not in taken]
    for ident in taken:
        for suite_name, key in plan.where[ident]:
            plan.cells[suite_name][key][1] += 1


def _execute(ex, tasks, config, plan, store, run_id, progress, recording) -> tuple[int, int]:
    """Run the tasks, storing each result as it arrives; mark the run done or why not."""
    ran = failed_now = 0
    status = "error"
    try:
        if recording is not None:
            recording.start()
        for results in ex.run(tasks, config):
            if not results:
                progress.tick()
                store.heartbeat(run_id)  # alive while its trials take their time
                continue
            store.put(((ident, plan.unique[ident], r) for ident, r in results), run_id)
            for ident, r in results:
                ran += 1
                failed_now += r.error is not None
                if recording is not None:  # a recording that could not be written is counted
                    recording.note(r)
                progress.finished(plan.unique[ident], r)
                for suite_name, key in plan.where[ident]:
                    progress.advance(suite_name, key)
        if STOP.is_set():  # SIGTERM: the executor returned early
            raise KeyboardInterrupt
        status = "done"
    except KeyboardInterrupt:
        status = "interrupted"
        ex.abort()  # workers stop now, not after their current task
        # counted in the store, not by ``ran``: Ctrl-C may land between a commit and the count
        raise Interrupted(
            f"{store.stored_by(run_id)} trials finished this run and are stored in {store.path}; "
            f"run the same command again to resume"
        ) from None
    finally:
        progress.close()
        if recording is not None:
            try:
                recording.close()
            except Exception as err:  # the results are safe; say what went wrong with the files
                print(f"hillbench: warning: closing the recordings failed: {err}", file=sys.stderr)
        store.end_run(run_id, status)
    return ran, failed_now
