"""Where trials run: in this process, in a local process pool, or on a Dask cluster.

Every executor runs the same function, :func:`run_task`, on the same :class:`Task` objects,
and every trial takes its seeds from its :class:`~harness.specs.TrialSpec`, never from the
order or the place it runs in: so the three executors give the same numbers.

Trials are grouped into tasks (:func:`make_tasks`) so that the cost of shipping a task to a
worker stays small beside the work in it. The trials of one cell and trial index (all its
searchers) share one world instance, so they go into the same task: the worker's
precomputed cost table for that instance is then reused instead of rebuilt per searcher.

Each worker process loads the plugin registry once (the ``--plugin`` modules and
``HILLBENCH_PLUGINS``, passed explicitly so a remote Dask worker sees the same list) and keeps
it, with its table cache, for every task it runs.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from harness.errors import HillbenchError
from harness.plugins import PluginError, Registry, load_registry
from harness.results import TrialResult, failed_result
from harness.space import ControlSpace
from harness.specs import TrialSpec
from harness.tables import Tables, uses_table
from harness.trial import run_trial

EXECUTORS = ("serial", "process", "dask")
IDLE_S = 5.0  # an executor with nothing finished for this long yields an empty batch


class ExecutorError(HillbenchError):
    """An executor could not start or a worker could not set up; the message says how to fix it."""


@dataclass(frozen=True)
class WorkItem:
    spec: TrialSpec
    identity: str


@dataclass(frozen=True)
class Task:
    """A group of trials run together by one worker, in order."""

    index: int
    items: tuple[WorkItem, ...]
    cost: float = 0.0  # estimated cycles, for ordering (largest first)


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


def estimated_cycles(spec: TrialSpec) -> float:
    """A rough cost: a trial runs at most its budget and rarely much past n_config."""
    n_config = ControlSpace(**spec.cell.space).n_config
    return float(min(spec.cell.budget, n_config)) + 50.0  # + fixed cost of building a trial


def _shares_table(spec: TrialSpec) -> bool:
    """:func:`harness.tables.uses_table` without the heuristic's class (errs towards yes)."""
    return uses_table(spec.cell)


def make_tasks(
    items: Sequence[WorkItem],
    workers: int,
    per_worker: int = 32,
    max_items: int = 64,
    shares_table: Callable[[TrialSpec], bool] = _shares_table,
) -> list[Task]:
    """Group trials into tasks of about 1/(workers*per_worker) of the estimated work.

    The searchers of one cell and trial index stay in one task when they may share a cost
    table (``shares_table``, e.g. :func:`harness.tables.table_predicate`); closed-loop drives
    on the same world instance (every searcher and cell of a trial index) stay in one task,
    so the worker builds the corridor once (harness/closed_loop.py keeps it); other trials
    are independent units. Units are packed in suite order until a task holds its share of
    the work or ``max_items`` trials, so a heavy trial is a task of its own (its result is
    stored, and the progress moves, as soon as it is done) and light ones travel in bulk.
    Tasks come largest first: the long ones start early and the short ones fill the gaps at
    the end.
    """
    units: dict[tuple, list[WorkItem]] = {}
    for n, item in enumerate(items):
        if item.spec.cell.closed_loop is not None:  # every drive on one corridor builds it once
            key = ("drives", item.spec.world_seed)
        else:
            key = (id(item.spec.cell), item.spec.trial) if shares_table(item.spec) else (n,)
        units.setdefault(key, []).append(item)
    costs = [sum(estimated_cycles(i.spec) for i in g) for g in units.values()]
    total = sum(costs)
    chunk = total / max(1, workers * per_worker)
    tasks: list[Task] = []
    current: list[WorkItem] = []
    cost = 0.0
    for unit, ucost in zip(units.values(), costs, strict=True):
        if current and (cost + ucost > chunk or len(current) + len(unit) > max_items):
            tasks.append(Task(len(tasks), tuple(current), cost))
            current, cost = [], 0.0
        current.extend(unit)
        cost += ucost
    if current:
        tasks.append(Task(len(tasks), tuple(current), cost))
    return sorted(tasks, key=lambda t: (-t.cost, t.index))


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
    spec: TrialSpec, registry: Registry, listener=None, tables: Tables | None = None
) -> TrialResult:
    """Run a trial; a plugin that raises gives a failed result instead of an exception."""
    try:
        return run_trial(spec, registry, listener=listener, tables=tables)
    except HillbenchError as err:  # a plugin that raised (PluginError), or a cell it cannot run
        return failed_result(spec, err)
    except Exception as err:  # a bug outside any plugin still must not sink the suite
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        return failed_result(spec, RuntimeError(f"harness error: {tb}"))


def run_task(task: Task, config: WorkerConfig) -> list[tuple[str, TrialResult]]:
    """Run a task's trials in order; what a worker executes. Never raises for a plugin's fault."""
    try:
        registry = _registry(config.plugins)
    except PluginError as err:
        raise ExecutorError(f"worker (pid {os.getpid()}) cannot load the plugins: {err}") from err
    tables = _tables() if config.tables else None
    out = []
    for item in task.items:
        mine = registry.trial_identity(item.spec)
        if mine != item.identity:  # other code here than where the trial was planned
            code = registry.trial_code(item.spec)
            err = PluginError(
                f"worker (pid {os.getpid()}) has other code for this trial than the driver "
                f"(here {code}); install the same plugins and versions on every worker, and do "
                f"not edit plugin sources during a run"
            )
            out.append((item.identity, failed_result(item.spec, err)))
            continue
        listener = None
        if config.recording is not None:
            try:
                listener = config.recording.listener_for(item.spec, item.identity)
            except Exception as err:  # a broken recorder must not sink the suite either
                out.append(
                    (
                        item.identity,
                        failed_result(
                            item.spec, RuntimeError(f"recording: {type(err).__name__}: {err}")
                        ),
                    )
                )
                continue
        out.append((item.identity, run_one(item.spec, registry, listener, tables)))
    return out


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

    from harness.plugins import ENTRY_POINT_GROUP

    try:
        return sorted(
            {ep.module for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
        )
    except Exception:  # a broken distribution: the workers will say so when they load it
        return []


class SerialExecutor(Executor):
    """In this process, one task after another: for debugging and for tiny suites."""

    name = "serial"

    def run(self, tasks, config):
        for task in tasks:
            yield run_task(task, config)


class ProcessExecutor(Executor):
    """A local process pool. Workers fork from a server that has imported the harness once."""

    name = "process"

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = jobs or default_jobs()
        ctx = multiprocessing.get_context("forkserver")
        # the driver may run a progress thread: forking it is unsafe, a fork server is not.
        # The server imports the harness and the installed plugins once; every worker forks
        # from it with them loaded (a module that fails here is simply imported later).
        ctx.set_forkserver_preload(["harness.executors", "harness.trial", *_plugin_modules()])
        self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx)

    def run(self, tasks, config):
        pending = {self._pool.submit(run_task, t, config) for t in tasks}
        try:
            while pending:
                done, pending = wait(pending, timeout=IDLE_S, return_when=FIRST_COMPLETED)
                if not done:
                    yield []  # nothing finished for a while: let the driver show it is alive
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def abort(self) -> None:
        procs = list(getattr(self._pool, "_processes", {}).values())  # no public handle
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()


class DaskExecutor(Executor):
    """A Dask ``distributed`` cluster: an existing scheduler, or ``local`` (a LocalCluster).

    The local cluster listens on 127.0.0.1 only (its dashboard too, on a free port).
    """

    name = "dask"

    def __init__(self, scheduler: str = "local", jobs: int | None = None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:
            raise ExecutorError(
                "--executor dask needs the 'distributed' package: pip install 'hillbench[dask]'"
            ) from err
        self._cluster = None
        if scheduler == "local":
            self.jobs = jobs or default_jobs()
            self._cluster = LocalCluster(
                n_workers=self.jobs,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                scheduler_port=0,
                silence_logs=40,
            )
            self._client = Client(self._cluster)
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

    def run(self, tasks, config):
        from distributed import wait

        tasks = list(tasks)
        if not tasks:
            return
        cfg = self._client.scatter(config, broadcast=True)
        # tasks come largest first; a higher priority runs earlier
        futures = [
            self._client.submit(run_task, t, cfg, pure=False, priority=len(tasks) - i)
            for i, t in enumerate(tasks)
        ]
        pending = set(futures)
        try:
            while pending:
                try:
                    done, pending = wait(pending, timeout=IDLE_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    yield []
                    continue
                for fut in done:
                    yield fut.result()
        finally:
            self._client.cancel(futures)

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def describe(self) -> str:
        where = "local cluster on 127.0.0.1" if self.scheduler == "local" else self.scheduler
        return f"dask ({where}, {self.jobs} workers)"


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
