"""The Dask executor is as safe as the process pool: one crashing trial fails alone, the rest
are stored, a timeout it cannot enforce is refused, and a group SIGTERM is an interruption.

Each test starts one small LocalCluster (two workers) through ``hillbench run`` and closes it.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys

import pytest
from helpers import serial_run, stop_group, stored_trials, wait_until
from test_pool import (  # noqa: F401
    _alive,
    _descendants,
    _gone,
    _process_run,
    _rows,
    _suite,
    faults,
)

from harness.cli import main

pytest.importorskip("distributed")


def _dask_run(scen, db, *extra: str) -> list[str]:
    args = serial_run(scen, db, *extra)
    args[args.index("serial")] = "dask"
    return ["--plugin", "hb_faults", *args, "--jobs", "2", "--no-estimate"]


def _numbers(db) -> dict[tuple[str, int], tuple]:
    """What each ok trial measured (its wall time aside)."""
    con = sqlite3.connect(db)
    rows = con.execute(
        "SELECT searcher, trial, seed, cycles, distinct_configs, best_cost, trace FROM trials"
        " WHERE status = 'ok'"
    ).fetchall()
    con.close()
    return {(s, t): rest for s, t, *rest in rows}


#: the healthy searchers, and the faults of the crash test with what their trials store
HEALTHY = ("random", "rrhc")
FAULTS = {
    "segfault": "the Dask worker running this trial, alone, died: KilledWorker",
    "exit": "the Dask worker running this trial, alone, died: KilledWorker",
    "keyboard": "a plugin raised KeyboardInterrupt",
    "sysexit": "SystemExit: 4",
}


def test_a_crashing_trial_fails_alone_and_the_others_are_stored(faults, capsys):  # noqa: F811
    """Two trials a searcher, all of a trial index in one task: each task's worker is killed,
    its trials then run alone. Every healthy trial is stored ok with the pool's numbers, even
    when it was queued on a worker a crashing trial took down (Dask alone failed those
    ``KilledWorker``: 2 runs in 7 at load 1.5)."""
    trials = 3
    searchers = [*HEALTHY, *(f"fault-{k}" for k in FAULTS)]
    scen = _suite(faults / "s.toml", searchers, None, trials=trials)
    db = faults / "r.sqlite"
    assert main(_dask_run(scen, db)) == 1  # some trials failed; the suite completed
    rows = _rows(db)
    assert len(rows) == len(searchers) * trials, rows  # every trial stored
    bad = {key: row for key, row in rows.items() if key[0] in HEALTHY and row != ("ok", None)}
    assert not bad, bad  # a healthy trial never dies with its neighbour's worker
    for kind, text in FAULTS.items():
        for k in range(trials):
            status, err = rows[(f"fault-{kind}", k)]
            assert status == "failed" and text in err, (kind, err)
    con = sqlite3.connect(db)
    assert con.execute("SELECT status FROM runs").fetchall() == [("done",)]
    con.close()
    err = capsys.readouterr().err
    assert "Traceback" not in err and "FuturesCancelled" not in err, err
    pool = faults / "pool.sqlite"
    assert main(_process_run(scen, pool, "--no-estimate")) == 1
    assert _numbers(db) == _numbers(pool)  # retried or not, the pool's numbers
    assert len(_numbers(db)) == len(HEALTHY) * trials


def test_a_trial_timeout_is_refused_on_dask_in_one_line(faults, capsys, monkeypatch):  # noqa: F811
    import distributed

    def no_cluster(*args, **kw):
        raise AssertionError("a cluster started: the timeout is refused only after")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)  # refused before any starts
    scen = _suite(faults / "s.toml", ["random"], timeout=5.0)
    db = faults / "r.sqlite"
    assert main(_dask_run(scen, db)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--executor dask cannot enforce" in err[0], err
    assert stored_trials(db) == 0


def test_a_group_sigterm_is_an_interruption(faults):  # noqa: F811
    scen = _suite(faults / "s.toml", ["fault-slow"], None, trials=200, budget=400)
    db = faults / "r.sqlite"
    cmd = [sys.executable, "-m", "harness.cli", *_dask_run(scen, db)]
    env = {**os.environ, "PYTHONPATH": str(faults)}
    driver = subprocess.Popen(
        cmd, cwd=faults, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,  # its own process group, as `timeout` and schedulers see it
    )  # fmt: skip
    try:
        wait_until(lambda: stored_trials(db) >= 2 or driver.poll() is not None, 90, "2 trials")
        assert stored_trials(db) >= 2, driver.communicate(timeout=5)
        kids = _alive(_descendants(driver.pid))
    finally:  # every process of the group: driver and workers (60 s: a guard, not a timing)
        out, err = stop_group(driver, signal.SIGTERM, 60)
    assert driver.returncode == 130, (out, err)
    assert "interrupted" in err and "Traceback" not in err, err

    con = sqlite3.connect(db)
    (status,) = con.execute("SELECT status FROM runs ORDER BY run_id DESC").fetchone()
    failed = con.execute("SELECT COUNT(*) FROM trials WHERE status = 'failed'").fetchone()[0]
    con.close()
    assert status == "interrupted"
    assert failed == 0  # workers ended by the signal are not trials' faults
    _gone(kids)


def test_a_result_that_cannot_be_fetched_counts_as_lost_not_a_hang():
    """A finished task whose worker died before its result was fetched: the fetch is bounded
    (unbounded, it hung a CI run for 15 minutes under load), and the task counts as lost, so
    it runs again."""
    from harness.suite.executors import FETCH_TIMEOUT_S, DaskExecutor

    class WorkerGone:
        status = "finished"
        waited: list = []

        def result(self, timeout=None):
            self.waited.append(timeout)
            raise TimeoutError("the worker holding the result is gone")

    fut = WorkerGone()
    assert DaskExecutor._outcome(fut)[0] == "lost"
    assert fut.waited == [FETCH_TIMEOUT_S]


# -- who is blamed: the driver's rules on a scripted cluster (no Dask) ---------------------


class KilledWorker(Exception):
    """What Dask raises for a task whose worker died (matched by name)."""


class FakeFuture:
    def __init__(self, task, worker):
        self.task, self.worker, self.status, self.value = task, worker, "pending", None

    def result(self, timeout=None):
        return self.value

    def exception(self, timeout=None):
        return self.value

    def cancel(self):
        self.status = "cancelled"


class FakeCluster:
    """Workers of ``threads`` threads; a tick runs every task placed: a task holding a trial
    of a ``crashing`` searcher kills its worker, and with it every task placed there (local:
    each errs KilledWorker at once; ``remote``: each stays pending on a worker that left the
    cluster). A dead worker is replaced by one of a new address."""

    def __init__(self, workers: int, threads: int, remote: bool = False):
        self.threads, self.remote, self.born, self.ticks = threads, remote, 0, 0
        self.live = [self._new() for _ in range(workers)]
        self.futures: list[FakeFuture] = []

    def _new(self) -> str:
        self.born += 1
        return f"tcp://w{self.born}"

    def nthreads(self):
        return dict.fromkeys(self.live, self.threads)

    def submit(self, fn, task, config, *, pure, workers, allow_other_workers):
        (worker,) = workers
        assert worker in self.live and not allow_other_workers
        placed = [f for f in self.futures if f.worker == worker and f.status == "pending"]
        assert len(placed) < self.threads, "more tasks on a worker than it has threads"
        self.futures.append(FakeFuture(task, worker))
        return self.futures[-1]

    def cancel(self, futures):
        for f in futures:
            f.cancel()

    def tick(self, *args):
        self.ticks += 1
        assert self.ticks < 1000, "the run makes no progress"
        for worker in list(self.live):
            here = [f for f in self.futures if f.worker == worker and f.status == "pending"]
            if any(i.spec.searcher.name == "crash" for f in here for i in f.task.items):
                self.live[self.live.index(worker)] = self._new()
                for f in here:
                    if not self.remote:
                        f.status, f.value = "error", KilledWorker(f.task.index)
            else:
                for f in here:
                    f.status = "finished"
                    f.value = [(i.identity, "ok") for i in f.task.items]


def _scripted_run(cluster: FakeCluster, names: list[str], per_task: int) -> dict[str, object]:
    from helpers import bowl_cell

    from harness.specs import Component, TrialSpec
    from harness.suite.executors import DaskExecutor, Task, WorkItem

    cell = bowl_cell(2, 3)
    items = [WorkItem(TrialSpec(cell, Component(n), k, 0), f"{n}-{k}") for k, n in enumerate(names)]
    tasks = [
        Task(j, tuple(items[i : i + per_task]))
        for j, i in enumerate(range(0, len(items), per_task))
    ]
    ex = DaskExecutor.__new__(DaskExecutor)
    ex._client, ex.scheduler, ex.LOOK_S = cluster, "fake", 0.0
    ex._wait = cluster.tick
    out = {}
    for batch in ex.run(tasks, None):
        for ident, res in batch:
            assert ident not in out, f"{ident} stored twice"
            out[ident] = res
    assert len(out) == len(items)
    return out


@pytest.mark.parametrize("remote", [False, True], ids=["local", "remote"])
@pytest.mark.parametrize("threads", [1, 3])
@pytest.mark.parametrize("per_task", [1, 4])
def test_only_a_trial_whose_worker_died_while_it_ran_alone_is_failed(remote, threads, per_task):
    """Healthy trials in the crashing trials' tasks, or beside them on a worker of several
    threads, are run again and stored ok; each crashing trial is failed, alone."""
    names = ["ok", "crash", "ok", "ok", "crash", "ok", "ok", "ok", "crash", "ok", "ok", "ok"]
    out = _scripted_run(FakeCluster(2, threads, remote), names, per_task)
    for k, name in enumerate(names):
        res = out[f"{name}-{k}"]
        if name == "ok":
            assert res == "ok", (k, res)
        else:
            assert res != "ok" and res.error, (k, res)
            assert "the Dask worker running this trial, alone, died" in res.error, res.error
            assert ("left the cluster" if remote else "KilledWorker") in res.error, res.error
