"""A local process pool in which a plugin that crashes, hangs or exits fails only its own trial.

Design notes: docs/design-notes.md, `harness.suite.pool`.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection, wait
from typing import Any

from harness.errors import ExecutorError

#: set by :func:`request_stop` (SIGTERM); the pools return as soon as they see it
STOP = threading.Event()
#: how long the driver waits at most between looks at timeouts and :data:`STOP`
TICK_S = 0.5
#: how long :func:`run_isolated` waits for its process to start before the call's limit runs
START_S = 120.0
#: a worker that died is not its trial's fault when a stop request follows within this long
#: (a SIGTERM sent to the whole process group reaches the workers and the driver together)
STOP_GRACE_S = 0.3
#: a worker that dies this many times in a row before starting any trial is a setup failure
START_DEATHS = 3


def request_stop() -> None:
    """Ask every running pool to stop now (safe to call from a signal handler)."""
    STOP.set()


def death_reason(exitcode: int | None) -> str:
    """Why a worker process ended, in words: a signal's name or the exit status."""
    if exitcode is None:
        return "ended for an unknown reason"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = {
            "SIGSEGV": "a crash in native code",
            "SIGKILL": "killed, perhaps by the out-of-memory killer",
            "SIGABRT": "an abort in native code",
            "SIGBUS": "a crash in native code",
        }.get(name)
        return f"was killed by {name} ({-exitcode})" + (f": {hint}" if hint else "")
    return f"exited with status {exitcode} (os._exit or an exit from native code)"


class WorkerDied(Exception):
    """The worker process running a trial ended before the trial did."""


class TrialTimedOut(BaseException):
    """A trial ran past its timeout (its worker was killed, or the serial alarm rang).

    A ``BaseException``, as ``KeyboardInterrupt`` is: the harness's own limit passes through a
    plugin call's ``except Exception`` instead of being blamed on the plugin it interrupted.
    """


def _watch_driver(lifeline: Connection) -> None:
    """End this worker when the driver is gone: the lifeline reads EOF only then."""
    with contextlib.suppress(OSError, EOFError):
        lifeline.poll(None)
    os._exit(70)


def _worker_main(conn: Connection, lifeline: Connection, entry: Callable) -> None:
    """A worker: run tasks sent over ``conn`` with ``entry`` until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    threading.Thread(target=_watch_driver, args=(lifeline,), daemon=True).start()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        task, config = msg
        try:
            for out in entry(task, config, lambda i: conn.send(("start", i))):
                conn.send(("result", out))
        except Exception as err:  # a setup failure (the plugins cannot load): the driver says
            conn.send(("error", f"{type(err).__name__}: {err}"))
            return
        conn.send(("done", None))


def _isolated_main(conn: Connection, lifeline: Connection, fn: Callable, args: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_driver, args=(lifeline,), daemon=True).start()
    conn.send(None)  # started: the time limit counts from here, not from the process's start
    try:
        conn.send((True, fn(*args)))
    except BaseException as err:  # noqa: BLE001 - reported to the driver, which decides
        conn.send((False, f"{type(err).__name__}: {err}"))


def run_isolated(fn: Callable, args: tuple, timeout: float) -> Any:
    """``fn(*args)`` in a fresh worker process, so that plugin code run outside the pool (the
    run's time estimate) cannot crash or hang the driver either.

    Raises :class:`WorkerDied`, :class:`TrialTimedOut`, or RuntimeError with what ``fn`` raised.
    """
    ctx = multiprocessing.get_context("forkserver")
    parent, child = ctx.Pipe(duplex=False)
    lifeline_r, lifeline = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_isolated_main, args=(child, lifeline_r, fn, args), daemon=True)
    proc.start()
    child.close()
    lifeline_r.close()
    try:
        try:  # a loaded machine may take long to start a process: that is not the call's time
            if parent.poll(START_S):
                parent.recv()
        except (EOFError, OSError):
            pass  # it died starting: said below
        if not parent.poll(timeout):
            raise TrialTimedOut(f"timed out after {timeout:g} s")
        try:
            ok, value = parent.recv()
        except (EOFError, OSError):
            proc.join(5)
            raise WorkerDied(f"the process running it {death_reason(proc.exitcode)}") from None
        if not ok:
            raise RuntimeError(value)
        return value
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        parent.close()
        lifeline.close()


class _Worker:
    def __init__(self, ctx, entry: Callable) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        lifeline_r, self.lifeline = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_worker_main, args=(child, lifeline_r, entry), daemon=True)
        self.proc.start()
        child.close()
        lifeline_r.close()
        self.task: Any = None  # the task it runs
        self.started: set[int] = set()  # item positions of that task it has started
        self.finished: set[int] = set()  # ... and finished
        self.current: int | None = None
        self.since = 0.0  # when the current item started
        self.ran_any = False

    def give(self, task, config) -> None:
        self.task, self.started, self.finished, self.current = task, set(), set(), None
        self.conn.send((task, config))

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.close()

    def close(self) -> None:
        for c in (self.conn, self.lifeline):
            with contextlib.suppress(OSError):
                c.close()


class WorkerPool:
    """``jobs`` worker processes running tasks, isolated from each other's crashes.

    ``entry(task, config, started)`` runs in a worker: it yields one result per item of the
    task, calling ``started(i)`` before item ``i`` begins. ``timeout_of(task, i)`` is item
    ``i``'s time limit in seconds (None: none). ``failed(task, i, error)`` makes the result
    stored for an item whose worker died or timed out. ``split(task, positions)`` makes a task
    of the given items, to requeue what a dead worker had not started.
    """

    def __init__(
        self,
        jobs: int,
        entry: Callable,
        timeout_of: Callable[[Any, int], float | None],
        failed: Callable[[Any, int, Exception], Any],
        split: Callable[[Any, list[int]], Any],
        preload: Iterable[str] = (),
    ) -> None:
        self.jobs = jobs
        self._ctx = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(list(preload))
        self._entry, self._timeout_of, self._failed, self._split = entry, timeout_of, failed, split
        self._workers: list[_Worker] = []
        self._start_deaths = 0

    def _spawn(self) -> _Worker:
        w = _Worker(self._ctx, self._entry)
        self._workers.append(w)
        return w

    def run(self, tasks: Iterable[Any], config: Any, idle_s: float = 5.0) -> Iterator[list]:
        """Yield each item's result as it arrives (a list of one), ``[]`` when idle for
        ``idle_s``. Returns early when :data:`STOP` is set."""
        queue = deque(tasks)
        last = time.monotonic()
        while queue or any(w.task is not None for w in self._workers):
            if STOP.is_set():
                return
            for w in [w for w in self._workers if w.task is None]:
                if not queue:
                    break
                w.give(queue.popleft(), config)
            while queue and len(self._workers) < self.jobs:
                self._spawn().give(queue.popleft(), config)
            out: list = []
            now = time.monotonic()
            deadlines = [
                w.since + t
                for w in self._workers
                if w.current is not None and (t := self._timeout_of(w.task, w.current))
            ]
            wait_s = min([TICK_S, *(max(0.0, d - now) for d in deadlines)])
            busy = [w for w in self._workers if w.task is not None]
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], wait_s))
            for w in busy:
                alive = True
                if w.conn in ready:
                    alive = self._read(w, out)
                if w.task is not None and (not alive or w.proc.sentinel in ready):
                    w.proc.join(1.0)
                    if w.proc.is_alive():
                        continue
                    while alive and w.task is not None and w.conn.poll():
                        alive = self._read(w, out)  # what it said before it died
                    if w.task is not None:
                        if STOP.wait(STOP_GRACE_S):  # a group SIGTERM ended it with the
                            return  # driver (`timeout`, a scheduler): not its trial's fault
                        self._died(w, out, queue)
            now = time.monotonic()
            for w in [w for w in self._workers if w.current is not None]:
                limit = self._timeout_of(w.task, w.current)
                if limit and now - w.since > limit:
                    self._lost(w, out, queue, TrialTimedOut(f"timed out after {limit:g} s"))
            if out:
                last = time.monotonic()
                yield out
            elif time.monotonic() - last >= idle_s:
                last = time.monotonic()
                yield []

    def _read(self, w: _Worker, out: list) -> bool:
        """Take one message from a worker; False when its pipe is closed (it died)."""
        try:
            kind, value = w.conn.recv()
        except (EOFError, OSError):
            return False
        if kind == "start":
            w.current, w.since, w.ran_any = value, time.monotonic(), True
            w.started.add(value)
            self._start_deaths = 0
        elif kind == "result":
            if w.current is not None:
                w.finished.add(w.current)
            w.current = None
            out.append(value)
        elif kind == "done":
            w.task, w.current = None, None
        elif kind == "error":
            raise ExecutorError(f"a worker could not set up: {value}")
        return True

    def _died(self, w: _Worker, out: list, queue: deque) -> None:
        reason = death_reason(w.proc.exitcode)
        if w.current is None and not w.ran_any:
            self._start_deaths += 1
            if self._start_deaths >= START_DEATHS:
                raise ExecutorError(
                    f"{START_DEATHS} worker processes in a row {reason} before running any "
                    f"trial: a plugin that kills the process when imported? Try --executor serial"
                )
        self._lost(w, out, queue, WorkerDied(f"the worker process running this trial {reason}"))

    def _lost(self, w: _Worker, out: list, queue: deque, err: Exception) -> None:
        """Fail the item a worker was running, requeue its unstarted ones, replace it."""
        task, current = w.task, w.current
        w.kill()
        self._workers.remove(w)
        if task is None:
            return
        if current is not None:
            out.append(self._failed(task, current, err))
        rest = [i for i in range(len(task.items)) if i not in w.started]
        if rest:
            queue.appendleft(self._split(task, rest))

    def abort(self) -> None:
        """End every worker now."""
        for w in self._workers:
            if w.proc.is_alive():
                w.proc.terminate()
        deadline = time.monotonic() + 2.0
        for w in self._workers:
            w.proc.join(max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(1.0)
            w.close()
        self._workers.clear()

    def close(self) -> None:
        """Tell idle workers to stop and wait for them; end any still busy."""
        for w in self._workers:
            if w.task is None:
                with contextlib.suppress(OSError):
                    w.conn.send(None)
        deadline = time.monotonic() + 5.0
        for w in self._workers:
            w.proc.join(max(0.0, deadline - time.monotonic()))
        self.abort()
