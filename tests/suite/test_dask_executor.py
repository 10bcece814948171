"""The Dask executor is as safe as the process pool: one crashing trial fails alone, the rest
are stored, a timeout it cannot enforce is refused, and a group SIGTERM is an interruption.

Each test starts one small LocalCluster (two workers) through ``hillbench run`` and closes it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import serial_run, stored_trials
from test_pool import _alive, _descendants, _rows, _suite, faults  # noqa: F401

from harness.cli import main

pytest.importorskip("distributed")


def _dask_run(scen, db, *extra: str) -> list[str]:
    args = serial_run(scen, db, *extra)
    args[args.index("serial")] = "dask"
    return ["--plugin", "hb_faults", *args, "--jobs", "2", "--no-estimate"]


def _no_timeout(scen):
    scen.write_text(
        "\n".join(ln for ln in scen.read_text().splitlines() if "trial_timeout" not in ln)
    )
    return scen


def test_a_crashing_trial_fails_alone_and_the_others_are_stored(faults, capsys):  # noqa: F811
    kinds = ["segfault", "exit", "keyboard", "sysexit"]
    scen = _no_timeout(
        _suite(faults / "s.toml", ["random", "rrhc", *(f"fault-{k}" for k in kinds)])
    )
    db = faults / "r.sqlite"
    assert main(_dask_run(scen, db)) == 1  # some trials failed; the suite completed
    rows = _rows(db)
    assert len(rows) == 12, rows  # every trial stored, the healthy ones ok
    for name in ("random", "rrhc"):
        assert all(rows[(name, k)] == ("ok", None) for k in range(2)), rows
    expect = {
        "segfault": "Dask worker running this trial died",
        "exit": "Dask worker running this trial died",
        "keyboard": "a plugin raised KeyboardInterrupt",
        "sysexit": "SystemExit: 4",
    }
    for kind, text in expect.items():
        for k in range(2):
            status, err = rows[(f"fault-{kind}", k)]
            assert status == "failed" and text in err, (kind, err)
    import sqlite3

    con = sqlite3.connect(db)
    assert con.execute("SELECT status FROM runs").fetchall() == [("done",)]
    con.close()
    err = capsys.readouterr().err
    assert "Traceback" not in err and "FuturesCancelled" not in err, err


def test_a_trial_timeout_is_refused_on_dask_in_one_line(faults, capsys):  # noqa: F811
    scen = _suite(faults / "s.toml", ["random"], timeout=5.0)
    db = faults / "r.sqlite"
    t0 = time.monotonic()
    assert main(_dask_run(scen, db)) == 2
    assert time.monotonic() - t0 < 10  # refused before any cluster starts
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--executor dask cannot enforce" in err[0], err
    assert stored_trials(db) == 0


def test_a_group_sigterm_is_an_interruption(faults):  # noqa: F811
    scen = _no_timeout(_suite(faults / "s.toml", ["fault-slow"]))
    text = (
        scen.read_text()
        .replace("trials = 2", "trials = 200")
        .replace("budget = 50", "budget = 400")
    )
    scen.write_text(text)
    db = faults / "r.sqlite"
    cmd = [sys.executable, "-m", "harness.cli", *_dask_run(scen, db)]
    env = {**os.environ, "PYTHONPATH": str(faults)}
    driver = subprocess.Popen(
        cmd, cwd=faults, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,  # its own process group, as `timeout` and schedulers see it
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while stored_trials(db) < 2 and time.monotonic() < deadline and driver.poll() is None:
            time.sleep(0.2)
        assert stored_trials(db) >= 2, driver.communicate(timeout=5)
        kids = _alive(_descendants(driver.pid))
        os.killpg(driver.pid, signal.SIGTERM)  # every process of the group: driver and workers
        out, err = driver.communicate(timeout=60)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait(10)
    assert driver.returncode == 130, (out, err)
    assert "interrupted" in err and "Traceback" not in err, err
    import sqlite3

    con = sqlite3.connect(db)
    (status,) = con.execute("SELECT status FROM runs ORDER BY run_id DESC").fetchone()
    failed = con.execute("SELECT COUNT(*) FROM trials WHERE status = 'failed'").fetchone()[0]
    con.close()
    assert status == "interrupted"
    assert failed == 0  # workers ended by the signal are not trials' faults
    time.sleep(2.0)
    assert not _alive(kids), "left running"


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
    assert DaskExecutor._results(fut) is None
    assert fut.waited == [FETCH_TIMEOUT_S]
