"""Where trials run: in this process, in a local process pool, or on a Dask cluster.

Every executor runs the same function, :func:`run_task`, on the same :class:`Task` objects,
and every trial takes its seeds from its :class:`~harness.specs.TrialSpec`, never from the
order or the place it runs in: so the three executors give the same numbers.

Design notes: docs/design-notes.md, `harness.suite.executors`.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from harness.engine.alarm import alarm
from harness.engine.tables import Tables, uses_table
from harness.engine.trial import run_trial
from harness.errors import ExecutorError, HillbenchError
from harness.registry.registry import PluginError, Registry, load_registry
from harness.results import TrialResult, failed_result
from harness.space import ControlSpace
from harness.specs import TrialSpec
from harness.suite.estimate import group_of
from harness.suite.pool import STOP, TrialTimedOut, WorkerDied, WorkerPool, run_isolated
from harness.usertext import clip

EXECUTORS = ("serial", "process", "dask")
#: what the serial executor cannot do, said in ``--help``, the docs and a run's first line
NO_ISOLATION = "no crash isolation: a plugin that crashes or exits ends the run"
IDLE_S = 5.0  # an executor with nothing finished for this long yields an empty batch
LOST_RETRIES = 3  # a Dask task that finished but whose result was lost with its worker: reruns
#: seconds a finished task's result (or error) may take to fetch before its worker counts as
#: lost and the task is run again (up to LOST_RETRIES times)
FETCH_TIMEOUT_S = 60.0
#: a local Dask cluster keeps a crashed worker's nanny this long (see DaskExecutor.__init__)
LOST_WORKER_TIMEOUT = {"distributed.deploy.lost-worker-timeout": "1 day"}


@dataclass(frozen=True)
class WorkItem:
    spec: TrialSpec
    identity: str


@dataclass(frozen=True)
class Task:
    """A group of trials run together by one worker, in order."""

    index: int
    items: tuple[WorkItem, ...]
    cost: float = 0.0  # expected seconds, or estimated cycles (make_tasks), for ordering


@dataclass(frozen=True)
class WorkerConfig:
    """What every worker needs besides the task: sent with each task (it is small)."""

    plugins: tuple[str, ...] = ()
    versions: dict[str, str] = field(default_factory=dict)
    recording: Any = None  # a harness.recording.RecordingPolicy, or None
    tables: bool = True


def default_jobs() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# -- task sizing ----------------------------------------------------------------------------


#: what a trial costs a worker besides its own wall time (its result sent and stored), as
#: :meth:`WorkModel.overheads <harness.suite.estimate.WorkModel.overheads>` measures it on
#: paper-systematic's millisecond trials (about 1 ms): a floor under a trial's cost
TRIAL_OVERHEAD_S = 1e-3


def estimated_cycles(spec: TrialSpec) -> float:
    """A rough cost: a trial runs at most its budget and rarely much past n_config."""
    n_config = ControlSpace(**spec.cell.space).n_config
    return float(min(spec.cell.budget, n_config)) + 50.0  # + fixed cost of building a trial


def _shares_table(spec: TrialSpec) -> bool:
    """:func:`harness.engine.tables.uses_table` without the heuristic's class (errs towards yes)."""
    return uses_table(spec.cell)


def make_tasks(
    items: Sequence[WorkItem],
    workers: int,
    per_worker: int = 32,
    max_items: int = 64,
    shares_table: Callable[[TrialSpec], bool] = _shares_table,
    cost: Callable[[TrialSpec], float | None] | None = None,
) -> list[Task]:
    """Group trials into tasks of about 1/(workers*per_worker) of the estimated work.

    ``cost``: a trial's expected seconds (the calibration's: :meth:`WorkModel.expected
    <harness.suite.estimate.WorkModel.expected>`); without it, or where it knows not every trial,
    :func:`estimated_cycles` prices every trial. The searchers of one cell and trial index
    stay in one task when they may share a cost table (``shares_table``, e.g.
    :func:`harness.engine.tables.table_predicate`); closed-loop drives on the same world
    instance (every searcher and cell of a trial index) stay in one task, so the worker builds
    the corridor once (harness/engine/drive.py keeps it); other trials are independent units.
    Before the rest, each searcher-and-cell group's first unit is a task of its own (a probe),
    so that the run's ETA has measured every group once it is about 1% done. The rest come
    heaviest first, by tiers of ten (``_tier``: units within 10x of the heaviest, then those
    10-100x lighter, ...), trial index by trial index within a tier (every cell's trial 1,
    then every cell's trial 2, ...): the heavy groups' trials, which hold most of the time
    and whose run lengths vary most, are then measured early (paper-systematic's rrhc at
    ndim 6, a trial in 70 and three quarters of the time, run length sd 1.2x its mean, had
    9 of its 100 trials measured at a tenth of the run), and the light ones fill the gaps at
    the end; within a tier every group's trials are spread over its stretch, so its ETA
    rests on a share of them, not on its probe alone. A unit worth a task's share of the work
    is a task of its own (its result is stored, and the progress moves, as soon as it is
    done); light ones are packed until a task holds its share or ``max_items`` trials. Within
    a tier the tasks keep that order, not largest first: closed-loop.toml's wide corridor
    drives cost 1.7x its thin ones, and sorted by cost every thin drive waited for the last
    wide one, so half-way through a run its thin groups were known by their probes alone
    (recorded, so apart) and the ETA read 2-3x the time left.
    """
    units: dict[tuple, list[WorkItem]] = {}
    for n, item in enumerate(items):
        if item.spec.cell.closed_loop is not None:  # every drive on one corridor builds it once
            key = ("drives", item.spec.world_seed)
        else:
            key = (id(item.spec.cell), item.spec.trial) if shares_table(item.spec) else (n,)
        units.setdefault(key, []).append(item)
    costs = _unit_costs(list(units.values()), cost)
    total = sum(costs)
    chunk = total / max(1, workers * per_worker)
    heaviest = max(costs, default=0.0)
    probes: list[Task] = []
    rest: list[tuple[list[WorkItem], float, int]] = []
    seen: set[tuple] = set()
    for unit, ucost in zip(units.values(), costs, strict=True):
        groups = {group_of(i.spec) for i in unit}
        if groups <= seen:
            rest.append((unit, ucost, _tier(ucost, heaviest)))
        else:  # a group's first unit: a probe
            seen |= groups
            probes.append(Task(len(probes), tuple(unit), ucost))
    rest.sort(key=lambda u: (u[2], u[0][0].spec.trial))
    tasks = _pack(rest, chunk, max_items, first=len(probes))
    return probes + [t for t, _ in sorted(tasks, key=lambda p: (p[1], p[0].index))]


def _unit_costs(units: list[list[WorkItem]], cost) -> list[float]:
    """Each unit's expected cost: the sum of its trials' ``cost`` (seconds) when it knows
    every trial, else of their :func:`estimated_cycles` (one unit for all)."""
    if cost is not None:
        seconds = [[cost(i.spec) for i in unit] for unit in units]
        if all(s is not None for unit in seconds for s in unit):
            return [sum(TRIAL_OVERHEAD_S + max(0.0, s) for s in unit) for unit in seconds]
    return [sum(estimated_cycles(i.spec) for i in unit) for unit in units]


def _tier(ucost: float, heaviest: float) -> int:
    """0 for a unit within 10x of the heaviest unit's cost, 1 within 100x, and so on."""
    if ucost <= 0 or heaviest <= ucost:
        return 0 if ucost > 0 else 99
    return min(99, int(math.log10(heaviest / ucost)))


def _pack(units: list[tuple[list[WorkItem], float, int]], chunk: float, max_items: int, first: int):
    """Units (with their costs and tiers), in order, as tasks numbered from ``first``, each
    with its tier (its heaviest unit's): one worth ``chunk`` alone, light ones together until
    they are worth it or hold ``max_items`` trials."""
    tasks: list[tuple[Task, int]] = []
    current: list[WorkItem] = []
    cost, tier = 0.0, 99

    def close() -> None:
        tasks.append((Task(first + len(tasks), tuple(current), cost), tier))

    for unit, ucost, utier in units:
        if ucost >= chunk:  # worth a task's share: a task of its own, between light ones
            tasks.append((Task(first + len(tasks), tuple(unit), ucost), utier))
            continue
        if current and (cost + ucost > chunk or len(current) + len(unit) > max_items):
            close()
            current, cost, tier = [], 0.0, 99
        current.extend(unit)
        cost += ucost
        tier = min(tier, utier)
    if current:
        close()
    return tasks


# -- the worker side ------------------------------------------------------------------------

_STATE = threading.local()
_REGISTRIES: dict[tuple[str, ...], Registry] = {}
_LOCK = threading.Lock()


def _registry(plugins: tuple[str, ...]) -> Registry:
    with _LOCK:
        reg = _REGISTRIES.get(plugins)
        if reg is None:
            reg = _REGISTRIES[plugins] = load_registry(plugins)
        return reg


def prime(plugins: Sequence[str], registry: Registry) -> None:
    """Hand this process's already loaded registry to in-process workers (serial executor)."""
    with _LOCK:
        _REGISTRIES[tuple(plugins)] = registry  # the latest: a registry loaded before may be stale


def _tables():
    """This thread's cost-table cache (one per worker process when single-threaded).

    The searchers of one cell and trial index share an instance, and so a table: they run in
    the same task, so the in-memory cache serves all but the first. The disk cache
    (``hillbench-cache/``) is shared by every worker.
    """
    cache = getattr(_STATE, "tables", None)
    if cache is None:
        cache = _STATE.tables = Tables()
    return cache


def run_one(
    spec: TrialSpec,
    registry: Registry,
    listener=None,
    tables: Tables | None = None,
    interruptible: bool = True,
) -> TrialResult:
    """Run a trial; a plugin that raises gives a failed result instead of an exception.

    Anything a plugin raises counts, ``SystemExit`` and other ``BaseException`` included (a
    plugin must not end the process). Ctrl-C (``KeyboardInterrupt``) goes through when
    ``interruptible`` (the driver's own process); in a worker, which ignores SIGINT or runs
    off the main thread, a ``KeyboardInterrupt`` can only be a plugin's and fails its trial.
    """
    try:
        return run_trial(spec, registry, listener=listener, tables=tables)
    except HillbenchError as err:  # a plugin that raised (PluginError), or a cell it cannot run
        return failed_result(spec, err)
    except KeyboardInterrupt as err:
        if interruptible:
            raise
        return failed_result(spec, PluginError(f"a plugin raised KeyboardInterrupt: {err}"))
    except TrialTimedOut as err:
        return failed_result(spec, err)
    except Exception as err:  # a bug outside any plugin still must not sink the suite
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        return failed_result(spec, RuntimeError(f"harness error: {tb}"))
    except BaseException as err:  # SystemExit, GeneratorExit, a plugin's own BaseException
        return failed_result(spec, PluginError(f"a plugin raised {type(err).__name__}: {err}"))


def _worker_setup(config: WorkerConfig) -> tuple[Registry, Tables | None]:
    try:
        registry = _registry(config.plugins)
    except PluginError as err:
        raise ExecutorError(f"worker (pid {os.getpid()}) cannot load the plugins: {err}") from err
    return registry, (_tables() if config.tables else None)


def run_item(
    item: WorkItem,
    config: WorkerConfig,
    registry: Registry,
    tables: Tables | None,
    interruptible: bool = False,
) -> tuple[str, TrialResult]:
    """Run one trial in a worker: check its identity against this worker's code, attach its
    recorder, run it. Never raises for a plugin's fault."""
    mine = registry.trial_identity(item.spec)
    if mine != item.identity:  # other code here than where the trial was planned
        code = registry.trial_code(item.spec)
        err = PluginError(
            f"worker (pid {os.getpid()}) has other code for this trial than the driver "
            f"(here {code}); install the same plugins and versions on every worker, and do "
            f"not edit plugin sources during a run"
        )
        return item.identity, failed_result(item.spec, err)
    listener = None
    if config.recording is not None:
        try:
            listener = config.recording.listener_for(item.spec, item.identity)
        except Exception as err:  # a broken recorder must not sink the suite either
            err = RuntimeError(f"recording: {type(err).__name__}: {err}")
            return item.identity, failed_result(item.spec, err)
    return item.identity, run_one(item.spec, registry, listener, tables, interruptible)


def run_task(task: Task, config: WorkerConfig) -> list[tuple[str, TrialResult]]:
    """Run a task's trials in order; what a worker executes. Never raises for a plugin's fault."""
    registry, tables = _worker_setup(config)
    return [run_item(item, config, registry, tables) for item in task.items]


def _pool_entry(task: Task, config: WorkerConfig, started) -> Iterator[tuple[str, TrialResult]]:
    """What a :class:`~harness.suite.pool.WorkerPool` worker runs: one result per trial, each
    announced (``started(i)``) so that a crash or a timeout is pinned on its trial."""
    registry, tables = _worker_setup(config)
    for i, item in enumerate(task.items):
        started(i)
        yield run_item(item, config, registry, tables)


def _timeout_of(task: Task, i: int) -> float | None:
    return task.items[i].spec.cell.trial_timeout


def _failed_item(task: Task, i: int, err: Exception) -> tuple[str, TrialResult]:
    item = task.items[i]
    return item.identity, failed_result(item.spec, err)


def _split(task: Task, positions: list[int]) -> Task:
    return Task(task.index, tuple(task.items[i] for i in positions), task.cost)


# -- plugin code run outside a task: the time estimate's pilots --------------------------

#: the time-estimate's pilot trials are given up after this long
ESTIMATE_TIMEOUT_S = 120.0


class EstimateFailed(HillbenchError):
    """The pilots of a time estimate crashed, hung or raised; the estimate is skipped."""


def _pilot_estimates(plugins: tuple[str, ...], specs, cache: bool):
    """The pilots, in the process :func:`harness.suite.pool.run_isolated` starts."""
    from harness.suite.estimate import EstimateCache, TimedTables, estimate_suites

    # cache: the workers' table cache, so what the pilots tabulate the trials then load;
    # without it the tables stay in memory and the estimate cache is only read (``validate``
    # writes nothing)
    tables = TimedTables() if cache else TimedTables(cache_dir=False)
    return estimate_suites(specs, _registry(plugins), tables, cache=EstimateCache(write=cache))


def isolated_estimate(
    registry: Registry,
    specs: Sequence[TrialSpec],
    *,
    cache: bool = True,
    limit: float | None = None,
):
    """:func:`harness.suite.estimate.estimate_suites` in a process of its own, with a time limit:
    pilots run plugin code, and a plugin that crashes, exits, hangs or cannot allocate must
    cost the estimate, never the command (``run``'s trials then fail in their workers).

    The limit is ``limit``, else :data:`ESTIMATE_TIMEOUT_S` or twice the longest
    ``trial_timeout``, whichever is less. Raises :class:`EstimateFailed` (one line).
    """
    if limit is None:
        timeouts = [s.cell.trial_timeout for s in specs if s.cell.trial_timeout]
        limit = min([ESTIMATE_TIMEOUT_S, *([2 * max(timeouts)] if timeouts else [])])
    args = (tuple(registry.modules), list(specs), cache)
    try:
        return run_isolated(_pilot_estimates, args, limit)
    except (WorkerDied, TrialTimedOut, RuntimeError) as err:
        raise EstimateFailed(f"the pilot trials failed: {clip(str(err))}") from None


# -- executors ------------------------------------------------------------------------------


class Executor:
    """Runs tasks and yields each task's results as soon as it finishes (any order).

    An empty list now and then means "still working" (nothing finished for ``IDLE_S``).
    """

    name = "base"
    jobs = 1

    def run(
        self, tasks: Iterable[Task], config: WorkerConfig
    ) -> Iterator[list[tuple[str, TrialResult]]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def abort(self) -> None:
        """Stop now: cancel what has not started and end the workers (Ctrl-C)."""
        self.close()

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> str:
        return f"{self.name} ({self.jobs} worker{'s' if self.jobs != 1 else ''})"


def _plugin_modules() -> list[str]:
    import importlib.metadata

    from harness.registry.registry import ENTRY_POINT_GROUP

    try:
        return sorted(
            {ep.module for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
        )
    except Exception:  # a broken distribution: the workers will say so when they load it
        return []


class SerialExecutor(Executor):
    """In this process, one trial after another: for debugging and for tiny suites.

    A trial timeout is enforced with ``SIGALRM`` (main thread only): it stops Python code that
    loops or sleeps, not a hang inside native code. There is **no crash isolation**: a plugin
    that segfaults or calls ``os._exit`` ends the whole run (what finished is stored; the run
    is marked ``killed`` when the store is next opened). Use the process pool for plugins that
    may crash; :data:`NO_ISOLATION` is what ``--help``, the docs and the run's first line say.
    """

    name = "serial"

    def run(self, tasks, config):
        for task in tasks:
            registry, tables = _worker_setup(config)
            for item in task.items:
                if STOP.is_set():
                    return
                limit = item.spec.cell.trial_timeout
                try:
                    with _alarm(limit):
                        out = run_item(item, config, registry, tables, interruptible=True)
                except TrialTimedOut as err:  # it rang outside the trial's own handler
                    out = item.identity, failed_result(item.spec, err)
                yield [out]

    def describe(self) -> str:
        return f"serial (this process; {NO_ISOLATION})"


def _alarm(seconds: float | None):
    """Raise :class:`TrialTimedOut` in this (main) thread after ``seconds``."""
    return alarm(seconds, lambda: TrialTimedOut(f"timed out after {seconds:g} s"))


class ProcessExecutor(Executor):
    """A local process pool (:class:`harness.suite.pool.WorkerPool`): a worker that crashes or hangs
    fails the trial it was running, and is replaced; the other trials go on."""

    name = "process"

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = jobs or default_jobs()
        # the fork server imports the harness and the installed plugins once; every worker
        # forks from it with them loaded (a module that fails here is simply imported later)
        self._pool = WorkerPool(
            self.jobs,
            _pool_entry,
            _timeout_of,
            _failed_item,
            _split,
            preload=["harness.suite.executors", "harness.engine.trial", *_plugin_modules()],
        )

    def run(self, tasks, config):
        yield from self._pool.run(tasks, config, IDLE_S)

    def close(self) -> None:
        self._pool.close()

    def abort(self) -> None:
        self._pool.abort()


@dataclass
class _DaskJob:
    """A task waiting for, or running on, a Dask worker."""

    task: Task
    #: it shared a worker that died: it runs with nothing else on its worker
    solo: bool = False
    lost: int = 0  # times it ran but its result was lost with its worker


def _positions(job: _DaskJob) -> range:
    return range(len(job.task.items))


@dataclass
class _Flight:
    job: _DaskJob
    worker: str  # the address it is pinned to
    alone: bool = True  # no other task was on that worker while it was


class DaskExecutor(Executor):
    """A Dask ``distributed`` cluster: an existing scheduler, or ``local`` (a LocalCluster).

    The local cluster listens on 127.0.0.1 only (its dashboard too, on a free port).

    As safe as the process pool where Dask allows: the small :class:`WorkerConfig` travels with
    every task (a scattered copy would be lost with the worker holding it, and every task with
    it); a ``KeyboardInterrupt`` raised by a plugin fails its trial. A Dask worker cannot stop
    a running task, so ``trial_timeout`` is refused here (:func:`refuse`), not silently ignored.

    **Who killed the worker.** Dask blames a worker's death on every task *assigned* to that
    worker, queued ones too (``allowed-failures`` counts them all), so left to Dask a healthy
    trial queued beside a crashing one can be failed ``KilledWorker``. Here the driver places
    every task itself: pinned to one worker (``workers=``, so never stolen), never more tasks
    on a worker than it has threads, so a task assigned to a worker is a task running there.
    A trial is stored failed only when its worker died while it ran there alone. A task of
    several trials whose worker died is split into its trials, each then run alone; a trial
    that shared its worker (a worker of several threads) is run again alone, on a worker kept
    free for it. The retries are fresh submissions, so the scheduler's own count never
    decides: a local cluster sets ``allowed-failures`` to 0 (a death is reported at once); a
    remote cluster's (Dask's default 3) only matters for a worker that restarts at the same
    address, where Dask itself reruns the task up to that many times, still alone. A trial's
    numbers come from its :class:`~harness.specs.TrialSpec` only, so a retried trial stores
    what the pool stores.
    """

    name = "dask"
    #: a local cluster fails a task at its worker's first death: the driver decides what then
    #: (see the class's notes), not Dask's count
    ALLOWED_FAILURES = 0
    #: seconds between looks at which workers the scheduler has
    LOOK_S = 0.5

    def __init__(self, scheduler: str = "local", jobs: int | None = None) -> None:
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError as err:
            raise ExecutorError(
                "--executor dask needs the 'distributed' package: pip install 'hillbench[dask]'"
            ) from err
        self._cluster = None
        self._kept = contextlib.ExitStack()  # Dask settings that hold while the cluster lives
        if scheduler == "local":
            self.jobs = jobs or default_jobs()
            # a worker a crash took down is restarted by its nanny, and the cluster closes
            # that nanny for good when no worker of its name is back within this timeout
            # (read when a worker is lost): 15 s by default, which a restart under load, or
            # a second crash during one, overruns; a run that lost both workers so stalled
            self._kept.enter_context(dask.config.set(LOST_WORKER_TIMEOUT))
            try:
                failures = {"distributed.scheduler.allowed-failures": self.ALLOWED_FAILURES}
                with dask.config.set(failures):
                    self._cluster = LocalCluster(
                        n_workers=self.jobs,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address="127.0.0.1:0",
                        scheduler_port=0,
                        silence_logs=50,  # a lost worker is said per trial, not as a log flood
                    )
                self._client = Client(self._cluster)
            except BaseException:  # nothing of it left behind
                self.close()
                raise
        else:
            try:
                self._client = Client(scheduler, timeout=30)
            except OSError as err:
                raise ExecutorError(
                    f"cannot reach the Dask scheduler at {scheduler!r}: {err}; check the address "
                    f"(tcp://HOST:8786) or use --dask-scheduler local"
                ) from err
            self.jobs = jobs or max(1, sum(self._client.nthreads().values()))
        self.scheduler = scheduler

    def _submit(self, task: Task, config: WorkerConfig, worker: str):
        return self._client.submit(
            run_task, task, config, pure=False, workers=[worker], allow_other_workers=False
        )

    def _workers(self) -> dict[str, int]:
        """Each worker the scheduler has now, with its threads."""
        try:
            return {w: max(1, int(n)) for w, n in self._client.nthreads().items()}
        except Exception as err:  # the scheduler went away
            if STOP.is_set():
                return {}
            raise ExecutorError(f"lost the Dask scheduler ({self.scheduler}): {err}") from err

    def run(self, tasks, config):
        waiting: list[_DaskJob] = [_DaskJob(t) for t in tasks]  # largest first
        flying: dict[Any, _Flight] = {}
        workers: dict[str, int] = {}
        looked = idle = time.monotonic()
        look = True
        try:
            while waiting or flying:
                if STOP.is_set():
                    return
                if look or time.monotonic() - looked >= self.LOOK_S:
                    workers, looked, look = self._workers(), time.monotonic(), False
                    for fut in [f for f, fl in flying.items() if fl.worker not in workers]:
                        if fut.status == "pending":  # pinned to a worker that left: it died
                            fl = flying.pop(fut)
                            fut.cancel()
                            yield from self._died(fl, waiting, "it left the cluster")
                self._place(waiting, flying, workers, config)
                done = [f for f in flying if f.status != "pending"]
                if not done:
                    if time.monotonic() - idle >= IDLE_S:
                        idle = time.monotonic()
                        yield []
                    self._wait(flying)
                    continue
                idle = time.monotonic()
                for fut in done:
                    fl = flying.pop(fut)
                    what, out = self._outcome(fut)
                    if what == "ok":
                        yield out
                    elif STOP.is_set():  # a group SIGTERM killed the workers too: not their fault
                        return
                    elif what == "died":
                        look = True  # see which workers are left before placing more
                        yield from self._died(fl, waiting, out)
                    elif what == "raised":
                        yield from self._raised(fl, waiting, out)
                    elif fl.job.lost < LOST_RETRIES:  # it ran, but its result went with its worker
                        fl.job.lost += 1
                        waiting.insert(0, fl.job)
                    else:
                        err = WorkerDied(f"the result of this trial was lost each time ({out})")
                        yield [
                            _failed_item(fl.job.task, i, err) for i in range(len(fl.job.task.items))
                        ]
        finally:
            with contextlib.suppress(Exception):
                self._client.cancel(list(flying))

    @staticmethod
    def _died(fl: _Flight, waiting: list[_DaskJob], reason: str):
        """The worker under ``fl`` died: fail its trial if it ran there alone, else make each of
        its trials a suspect, to run alone, first in line."""
        task = fl.job.task
        if len(task.items) == 1 and fl.alone:
            err = WorkerDied(f"the Dask worker running this trial, alone, died: {reason}")
            yield [_failed_item(task, 0, err)]
            return
        waiting[:0] = [_DaskJob(_split(task, [i]), solo=True) for i in _positions(fl.job)]

    @staticmethod
    def _raised(fl: _Flight, waiting: list[_DaskJob], reason: str):
        """The task raised (run_task does not for a plugin's fault: say, a result that cannot
        be sent back): fail a single trial with it, split a task of several to find which."""
        task = fl.job.task
        if len(task.items) == 1:
            yield [_failed_item(task, 0, RuntimeError(f"its Dask task failed: {reason}"))]
            return
        waiting[:0] = [
            _DaskJob(_split(task, [i]), solo=fl.job.solo) for i in range(len(task.items))
        ]

    def _place(self, waiting, flying, workers, config) -> None:
        """Pin waiting jobs, in order, to workers with a free thread. A suspect goes only to a
        worker with nothing else on it, and the least busy worker is kept for it (nothing new
        placed there) until one is."""
        load = dict.fromkeys(workers, 0)
        shut = set()  # workers that take nothing new: running a suspect, or kept for one
        for fl in flying.values():
            if fl.worker in load:
                load[fl.worker] += 1
                if fl.job.solo:
                    shut.add(fl.worker)
        placed = []
        for job in waiting:
            free = sorted((load[w], w) for w in workers if w not in shut and load[w] < workers[w])
            if not free:
                break
            if job.solo:
                if free[0][0] > 0:  # no empty worker: keep the least busy one to drain for it
                    shut.add(free[0][1])
                    continue
                worker = free[0][1]
                shut.add(worker)
            else:
                worker = free[0][1]
            for other in flying.values():
                if other.worker == worker:  # two tasks on one worker: neither runs alone
                    other.alone = False
            flying[self._submit(job.task, config, worker)] = _Flight(job, worker, load[worker] == 0)
            load[worker] += 1
            placed.append(job)
        for job in placed:
            waiting.remove(job)

    @staticmethod
    def _wait(flying) -> None:
        """Until one of ``flying`` ends, or a short while."""
        if not flying:
            time.sleep(0.1)
            return
        from distributed import wait

        with contextlib.suppress(Exception):  # TimeoutError: nothing ended yet
            wait(list(flying), timeout=0.2, return_when="FIRST_COMPLETED")

    @staticmethod
    def _outcome(fut) -> tuple[str, Any]:
        """What became of a task that is no longer pending: ``("ok", results)``, or
        ``("died", reason)`` (its worker died while running it), ``("raised", reason)``, or
        ``("lost", reason)`` (it ran, but its result went with its worker, or was cancelled)."""
        if fut.status == "finished":
            try:  # bounded: fetching from a worker that died waits for ever (a CI run hung so)
                return "ok", fut.result(timeout=FETCH_TIMEOUT_S)
            except Exception as err:  # the result could not be fetched: its worker went away
                return "lost", clip(f"{type(err).__name__}: {err}")
        if fut.status == "error":
            try:
                err = fut.exception(timeout=FETCH_TIMEOUT_S)
            except Exception as why:  # the same: treated as lost
                return "lost", clip(f"{type(why).__name__}: {why}")
            if isinstance(err, HillbenchError):  # the worker cannot set up: say so, once
                raise err
            if type(err).__name__ == "KilledWorker":  # its worker died under it
                return "died", "KilledWorker, a crash in native code or an exit"
            return "raised", clip(f"{type(err).__name__}: {err}")
        return "lost", f"the task was {fut.status}"

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def close(self) -> None:
        # a cluster whose workers a signal already ended may complain on the way out
        with contextlib.suppress(Exception):
            self._client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
        self._kept.close()

    def describe(self) -> str:
        where = "local cluster on 127.0.0.1" if self.scheduler == "local" else self.scheduler
        return f"dask ({where}, {self.jobs} workers)"


def refuse(executor: str, items: Iterable[WorkItem]) -> None:
    """Raise :class:`ExecutorError` (one line) when ``executor`` cannot run these trials as
    their cells ask; called before any executor starts."""
    if executor != "dask":
        return
    for item in items:
        limit = item.spec.cell.trial_timeout
        if limit:
            raise ExecutorError(
                f"scenario {item.spec.cell.scenario!r} sets a trial timeout ({limit:g} s), which "
                f"--executor dask cannot enforce (a Dask worker cannot stop a running task); "
                f"use --executor process, or drop trial_timeout / --trial-timeout"
            )


def make_executor(
    name: str, jobs: int | None = None, dask_scheduler: str | None = None
) -> Executor:
    """The executor a ``--executor`` name asks for."""
    if name == "serial":
        return SerialExecutor()
    if name == "process":
        return ProcessExecutor(jobs)
    if name == "dask":
        return DaskExecutor(dask_scheduler or "local", jobs)
    raise ExecutorError(f"unknown executor {name!r}; choose one of {', '.join(EXECUTORS)}")
