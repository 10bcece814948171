"""A store two runs can share: each trial computed once, a busy store called busy, a store in a
read-only folder readable, and a run whose driver is gone marked ``killed``."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import bowl, serial_run, suite
from test_run import SLOW_SUITE, _cli, plugin_dir  # noqa: F401

from harness.cli import main
from harness.store.database import ResultsStore, StoreError

SMALL = suite("share", 2, None, bowl("b", low=None, high=None, f=None, budget=200))


def test_the_same_suite_run_twice_at_once_computes_each_trial_once(plugin_dir):  # noqa: F811
    scen = plugin_dir / "slow.toml"
    scen.write_text(SLOW_SUITE)
    db = plugin_dir / "results.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_dir), *sys.path])}
    args = _cli(str(scen), "--db", str(db), "--jobs", "1", "--record", "none", "--no-report",
                "--no-estimate", "--trials", "100")  # fmt: skip
    # both started at once, as a script or two terminals would; under load one may start
    # seconds after the other: the suite is long enough (600 trials) for them to overlap
    procs = [
        subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    try:
        outs = [p.communicate(timeout=900) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
    assert [p.returncode for p in procs] == [0, 0], outs
    said = [out for out, _ in outs if "being run by another run on this store" in out]
    assert len(said) == 1, outs  # the one that claimed second says what it leaves to the other
    con = sqlite3.connect(db)
    n, attempts = con.execute("SELECT COUNT(*), SUM(attempts) FROM trials").fetchone()
    claims = con.execute("SELECT COUNT(*) FROM claims").fetchone()[0]
    statuses = con.execute("SELECT status FROM runs ORDER BY run_id").fetchall()
    con.close()
    assert n == 3 * 2 * 100 and attempts == n  # every trial stored, none computed twice
    assert claims == 0 and statuses == [("done",), ("done",)]


def test_a_busy_store_is_called_busy_not_damaged(tmp_path):
    db = tmp_path / "r.sqlite"
    with ResultsStore.open(db):
        pass
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("PRAGMA journal_mode = DELETE")  # an exclusive lock blocks readers too
    holder.execute("BEGIN EXCLUSIVE")
    try:
        for create in (True, False):
            with pytest.raises(StoreError) as err:
                ResultsStore.open(db, create=create, busy_timeout=0.5)
            text = str(err.value)
            assert "busy" in text and "not damaged" in text and "recover" not in text, text
    finally:
        holder.execute("ROLLBACK")
        holder.close()


def test_a_run_whose_driver_is_gone_is_marked_killed_when_the_store_opens(tmp_path):
    db = tmp_path / "r.sqlite"
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    with ResultsStore.open(db) as store:
        mine = store.begin_run([], "serial", 1, {}, None, "0")
        dead = store.begin_run([], "serial", 1, {}, None, "0")
        store._conn.execute("UPDATE runs SET pid = ? WHERE run_id = ?", (gone.pid, dead))
        store._conn.execute("INSERT INTO claims VALUES ('x', ?, '')", (dead,))
    with ResultsStore.open(db, create=False) as store:  # reading changes nothing
        assert [r["status"] for r in store.runs()] == ["running", "running"]
    with ResultsStore.open(db) as store:
        status = {r["run_id"]: r["status"] for r in store.runs()}
        assert status == {mine: "running", dead: "killed"}  # this process is alive
        assert store.claim(mine, ["x"]) == {}  # the dead run's claim is free again


@contextlib.contextmanager
def _read_only(directory: Path):
    """``directory`` mounted read-only over itself (root: a bind mount), else chmod 555."""
    if os.geteuid() == 0:
        done = subprocess.run(
            ["mount", "--bind", str(directory), str(directory)], capture_output=True
        )
        if done.returncode != 0:
            pytest.skip(f"cannot bind-mount a read-only folder here: {done.stderr.strip()}")
        try:
            subprocess.run(["mount", "-o", "remount,ro,bind", str(directory)], check=True)
            yield
        finally:
            subprocess.run(["umount", str(directory)], check=False)
    else:
        directory.chmod(0o555)
        try:
            yield
        finally:
            directory.chmod(0o755)


def test_report_and_export_read_a_store_in_a_read_only_folder(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    scen = tmp_path / "s.toml"
    scen.write_text(SMALL)
    db = folder / "results.sqlite"
    assert main([*serial_run(scen, db), "--no-estimate", "--quiet"]) == 0
    with _read_only(folder):
        with pytest.raises(OSError):
            (folder / "probe").write_text("x")  # it is read-only
        capsys.readouterr()
        assert main(["export", "--db", str(db), "--format", "csv", "--file", "-"]) == 0
        assert capsys.readouterr().out.count("\n") == 1 + 4  # the header and the 4 trials
        assert main(["report", "--db", str(db), "--out", str(tmp_path / "rep")]) == 0
        assert (tmp_path / "rep" / "report.md").is_file()
        # the report's default place is the read-only folder: one line naming it
        assert main(["report", "--db", str(db)]) == 2
        err = capsys.readouterr().err
        assert "None" not in err and "cannot write the report" in err and "--out" in err, err
