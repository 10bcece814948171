"""A plugin that crashes, exits, hangs or raises BaseException fails its own trials, never the suite."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import bowl, serial_run, stop_group, stored_trials, suite, wait_until

from harness.cli import main
from harness.suite.pool import death_reason

FAULTS = '''
import ctypes
import os
import time
from pathlib import Path

from harness import hookimpl
from plugins.searchers.random_search import RandomSearch


class Fault(RandomSearch):
    """Random search whose ask() does something no plugin should, on trial 1 only
    (the trial index is not known to a searcher: the instance's rng decides, so use a flag)."""

    how = "none"

    def ask(self):
        how = self.how
        if how == "segfault":
            ctypes.string_at(0)
        elif how == "exit":
            os._exit(3)
        elif how == "sysexit":
            raise SystemExit(4)
        elif how == "base":
            raise Weird("a BaseException of the plugin's own")
        elif how == "hang":
            time.sleep(600)
        elif how == "keyboard":
            raise KeyboardInterrupt("a plugin's own Ctrl-C")
        elif how == "slow":  # and says this process is in a trial: a file beside this module
            Path(__file__).with_name(f"asking-{os.getpid()}").touch()
            time.sleep(0.05)
        return super().ask()


class Weird(BaseException):
    pass


def _kind(how):
    return type(f"Fault_{how}", (Fault,), {"how": how})


@hookimpl
def register_searchers(register):
    for how in ("segfault", "exit", "sysexit", "base", "hang", "slow", "keyboard"):
        register(f"fault-{how}", _kind(how))
'''


@pytest.fixture
def faults(tmp_path, monkeypatch):
    (tmp_path / "hb_faults.py").write_text(FAULTS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the fork server imports it too
    return tmp_path


def _bowl(name: str, searchers: list[str], timeout: float | None, budget: int) -> str:
    return bowl(
        name, f=None, budget=budget, trial_timeout=None if timeout is None else str(timeout),
        searchers=json.dumps(searchers),
    )  # fmt: skip


def _suite(
    path: Path,
    searchers: list[str],
    timeout: float | None = 3.0,
    *,
    trials: int = 2,
    budget: int = 50,
) -> Path:
    """Eq. 1 with the default frequency, ``trials`` trials a searcher (seed 3); ``timeout``
    None leaves the scenario's trial_timeout out."""
    path.write_text(suite("faults", trials, 3, _bowl("bowl", searchers, timeout, budget)))
    return path


def _rows(db: Path) -> dict[tuple[str, int], tuple[str, str | None]]:
    con = sqlite3.connect(db)
    rows = con.execute("SELECT searcher, trial, status, error FROM trials").fetchall()
    con.close()
    return {(s, t): (st, err) for s, t, st, err in rows}


def _process_run(scen: Path, db: Path, *extra: str) -> list[str]:
    args = serial_run(scen, db, *extra)
    args[args.index("serial")] = "process"
    return ["--plugin", "hb_faults", *args, "--jobs", "2"]


def test_crashing_exiting_and_hanging_plugins_fail_only_their_trials(faults, capsys):
    kinds = ["segfault", "exit", "sysexit", "base", "hang", "keyboard"]
    # a generous timeout: a healthy first trial in a fresh worker may compile (numba) on a
    # loaded machine
    scen = _suite(faults / "s.toml", ["random", *(f"fault-{k}" for k in kinds)], timeout=8.0)
    db = faults / "r.sqlite"
    assert main(_process_run(scen, db)) == 1  # some trials failed; the suite completed
    rows = _rows(db)
    assert len(rows) == 14, rows  # every trial is stored: none lost with a dead worker
    assert all(rows[("random", k)] == ("ok", None) for k in range(2))
    expect = {
        "segfault": "killed by SIGSEGV",
        "exit": "exited with status 3",
        "sysexit": "SystemExit: 4",
        "base": "Weird: a BaseException of the plugin's own",
        "hang": "timed out after 8 s",
        "keyboard": "a plugin raised KeyboardInterrupt",  # not "os._exit", no traceback
    }
    for kind, text in expect.items():
        for k in range(2):
            status, err = rows[(f"fault-{kind}", k)]
            assert status == "failed" and text in err, (kind, err)
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_the_serial_executor_fails_systemexit_and_timeouts_too(faults):
    scen = _suite(faults / "s.toml", ["random", "fault-sysexit", "fault-base", "fault-hang"], 8.0)
    db = faults / "r.sqlite"
    assert main(["--plugin", "hb_faults", *serial_run(scen, db)]) == 1
    rows = _rows(db)
    assert rows[("random", 0)] == ("ok", None)
    assert "SystemExit: 4" in rows[("fault-sysexit", 1)][1]
    assert "Weird" in rows[("fault-base", 0)][1]
    assert "timed out after 8 s" in rows[("fault-hang", 0)][1]


def test_trial_timeout_flag_overrides_the_scenario(faults):
    scen = _suite(faults / "s.toml", ["fault-hang"], timeout=100.0)
    db = faults / "r.sqlite"
    assert main(_process_run(scen, db, "--trial-timeout", "1")) == 1
    assert all("timed out after 1 s" in err for _, err in _rows(db).values())


def test_death_reasons_name_the_signal_or_status():
    assert "SIGSEGV" in death_reason(-11) and "native code" in death_reason(-11)
    assert "SIGKILL" in death_reason(-9) and "out-of-memory" in death_reason(-9)
    assert "status 3" in death_reason(3)


def _descendants(pid: int) -> set[int]:
    """Every live process whose parent chain leads to ``pid`` (from /proc)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parent[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out.update(kids)
        todo.extend(kids)
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(p)
    return alive


def _start_driver(faults: Path, db: Path, **popen) -> subprocess.Popen:
    scen = _suite(faults / "s.toml", ["fault-slow"], timeout=100.0, trials=40, budget=400)
    cmd = [sys.executable, "-m", "harness.cli", *_process_run(scen, db)]
    env = {**os.environ, "PYTHONPATH": str(faults)}
    return subprocess.Popen(
        cmd, cwd=faults, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        **popen,
    )  # fmt: skip


def _wait_for_workers(driver: subprocess.Popen, faults: Path, n: int) -> set[int]:
    """The driver's ``n`` or more processes, once two workers are inside a trial (each
    fault-slow ask marks its process); fails if the driver ends first or after 120 s."""

    def ready() -> set[int] | None:
        assert driver.poll() is None, f"the run ended first: {driver.communicate(timeout=5)}"
        kids = _alive(_descendants(driver.pid))
        asking = {int(p.name.split("-")[1]) for p in faults.glob("asking-*")}
        return kids if len(kids) >= n and len(asking & kids) >= 2 else None

    return wait_until(ready, 120, "two workers in a trial")


def _gone(pids: set[int], seconds: float = 30) -> None:
    """Fails naming what still runs of ``pids`` after ``seconds`` (a guard, not a timing)."""
    wait_until(lambda: not _alive(pids), seconds, f"exit of {_alive(pids)}")


def test_a_killed_driver_leaves_no_worker_behind(faults):
    driver = _start_driver(faults, faults / "r.sqlite")
    kids = _wait_for_workers(driver, faults, 3)  # the fork server and two workers at least
    driver.send_signal(signal.SIGKILL)
    driver.wait(10)
    _gone(kids)


def test_sigterm_stops_the_run_in_order(faults):
    db = faults / "r.sqlite"
    driver = _start_driver(faults, db)
    kids = _wait_for_workers(driver, faults, 3)
    driver.send_signal(signal.SIGTERM)
    out, err = driver.communicate(timeout=60)  # a guard against a hang, not a timing
    assert driver.returncode == 130, (out, err)
    assert "interrupted" in err and "Traceback" not in err, err
    con = sqlite3.connect(db)
    (status,) = con.execute("SELECT status FROM runs ORDER BY run_id DESC").fetchone()
    con.close()
    assert status == "interrupted" and stored_trials(db) < 40  # stopped, not finished
    _gone(kids)


def test_a_group_sigterm_is_an_interruption_not_failed_trials(faults):
    """``timeout`` and batch schedulers signal the whole process group: workers die with it."""
    db = faults / "r.sqlite"
    driver = _start_driver(faults, db, start_new_session=True)
    try:
        _wait_for_workers(driver, faults, 3)
    finally:
        out, err = stop_group(driver, signal.SIGTERM, 60)  # the group: driver and workers
    assert driver.returncode == 130, (out, err)
    assert "Traceback" not in err, err
    con = sqlite3.connect(db)
    (status,) = con.execute("SELECT status FROM runs ORDER BY run_id DESC").fetchone()
    failed = con.execute("SELECT error FROM trials WHERE status = 'failed'").fetchall()
    con.close()
    assert status == "interrupted"
    assert failed == []


def test_a_plugin_killing_every_worker_at_import_is_one_error(tmp_path, monkeypatch, capsys):
    (tmp_path / "hb_killer.py").write_text(
        textwrap.dedent("""
        import os
        import multiprocessing

        from harness import hookimpl
        from plugins.searchers.random_search import RandomSearch

        if multiprocessing.parent_process() is not None:
            os._exit(9)  # only in workers: the driver loads it fine


        @hookimpl
        def register_searchers(register):
            register("killer", RandomSearch)
        """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    scen = _suite(tmp_path / "s.toml", ["killer"])
    args = _process_run(scen, tmp_path / "r.sqlite")
    args[args.index("hb_faults")] = "hb_killer"
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "before running any trial" in err[0], err


BAD_INSTANCE = """
from harness import hookimpl
from plugins.heuristics.bowl_cosine import BowlCosine


class OpaqueInstance(BowlCosine):
    def instance(self):
        return {"d": object()}


@hookimpl
def register_heuristics(register):
    register("opaque-instance", OpaqueInstance)
"""


def test_a_heuristic_instance_that_is_not_json_fails_only_its_trials(tmp_path, monkeypatch):
    (tmp_path / "hb_opaque.py").write_text(BAD_INSTANCE)
    monkeypatch.syspath_prepend(str(tmp_path))
    searchers = ["random", "rrhc"]
    opaque = _bowl("opaque", searchers, 3.0, 50).replace('"bowl-cosine"', '"opaque-instance"')
    scen = tmp_path / "s.toml"
    scen.write_text(suite("faults", 2, 3, _bowl("bowl", searchers, 3.0, 50), opaque))
    db = tmp_path / "r.sqlite"
    assert main(["--plugin", "hb_opaque", *serial_run(scen, db)]) == 1
    con = sqlite3.connect(db)
    rows = con.execute("SELECT scenario, status, error FROM trials").fetchall()
    con.close()
    assert len(rows) == 8
    assert {s for sc, s, _ in rows if sc == "bowl"} == {"ok"}
    bad = [e for sc, s, e in rows if sc == "opaque"]
    assert len(bad) == 4 and all("instance() returned something that is not JSON" in e for e in bad)


@pytest.mark.parametrize("seed", ["10**30", "-1"])
def test_a_seed_the_store_cannot_hold_is_refused_at_validation(tmp_path, capsys, seed):
    scen = _suite(tmp_path / "s.toml", ["random"])
    value = str(10**30) if seed == "10**30" else seed
    scen.write_text(scen.read_text().replace("seed = 3", f"seed = {value}"))
    assert main(["validate", str(scen)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "s.toml:4: seed:" in err[0], err
    assert main(["run", str(scen), "--seed", str(2**63), "--record", "none"]) == 2
    assert "must be an integer from 0 to 9223372036854775807" in capsys.readouterr().err
