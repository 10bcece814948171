"""The serial executor: honest where it cannot isolate, and it never outlives its work."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from helpers import bowl, serial_run, suite, write

from harness.cli import main

THREADS = """
import threading
import time

from harness import hookimpl
from plugins.searchers.random_search import RandomSearch


class LeavesAThread(RandomSearch):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        threading.Thread(target=time.sleep, args=(600,), name="plugin-sleeper").start()


@hookimpl
def register_searchers(register):
    register("leaves-a-thread", LeavesAThread)
"""


def _scenario(tmp_path, searchers):
    scen = bowl("b", low=None, high=None, f=None, budget=200, searchers=json.dumps(searchers))
    return write(tmp_path, suite("serial", 2, None, scen), "s.toml")


def test_a_thread_a_plugin_leaves_does_not_keep_the_driver_alive(tmp_path):
    (tmp_path / "hb_threads.py").write_text(THREADS)
    scen = _scenario(tmp_path, ["leaves-a-thread"])
    cmd = [sys.executable, "-m", "harness.cli", "--plugin", "hb_threads",
           *serial_run(scen, tmp_path / "r.sqlite"), "--no-estimate", "--quiet"]  # fmt: skip
    done = subprocess.run(  # the plugin's thread sleeps 600 s: waiting for it would time out
        cmd, cwd=tmp_path, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "thread(s) a plugin started are still running (plugin-sleeper)" in done.stderr


def test_the_first_line_says_serial_has_no_crash_isolation(tmp_path, capsys):
    scen = _scenario(tmp_path, ["random"])
    assert main([*serial_run(scen, tmp_path / "r.sqlite"), "--no-estimate"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "serial (this process; no crash isolation" in first, first


def test_run_help_says_serial_has_no_crash_isolation(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "no crash isolation" in " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_a_tiny_timeout_fails_the_trials_and_a_huge_one_is_refused(tmp_path, capsys, executor):
    scen = _scenario(tmp_path, ["random"])
    args = serial_run(scen, tmp_path / "r.sqlite", "--no-estimate", "--executor", executor)
    assert main([*args, "--trial-timeout", "1e-9"]) == 1
    err = capsys.readouterr().err
    assert err.count("timed out after 1e-09 s") == 2 and "Traceback" not in err, err
    assert main([*args, "--trial-timeout", "1e300"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at most 1e+09" in err[0], err


def test_a_huge_trial_timeout_in_a_file_is_refused_at_validation(tmp_path, capsys):
    scen = _scenario(tmp_path, ["random"])
    scen.write_text(scen.read_text().replace("budget = 200", "budget = 200\ntrial_timeout = 1e300"))
    assert main(["validate", "--no-estimate", str(scen)]) == 2
    err = capsys.readouterr().err
    assert "trial_timeout: must be a number of seconds > 0 and at most 1e+09" in err, err


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_a_drive_past_its_timeout_says_the_same_on_every_executor(tmp_path, capsys, executor):
    """The harness's own limit, not the heuristic it interrupted (it said "heuristic
    'path-clearance' tabulate() raised TrialTimedOut" on serial)."""
    from helpers import drive, suite

    path = tmp_path / "d.toml"
    path.write_text(suite("dr", 1, 1, drive(cycles_per_step=2000, max_steps=400, length=20.0)))
    args = serial_run(path, tmp_path / "r.sqlite", "--no-estimate", "--executor", executor)
    assert main([*args, "--jobs", "1", "--trial-timeout", "1"]) == 1
    err = capsys.readouterr().err
    assert "trial 0: TrialTimedOut: timed out after 1 s" in err and "heuristic" not in err, err
