"""Resume: a killed suite loses nothing and repeats nothing; an edited one gets new trials."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import NDIM_1_2, bowl, serial_run, stored_trials, suite, wait_until

from harness.cli import main
from harness.registry.registry import load_registry
from harness.scenario import ScenarioError, load_suite
from harness.store.database import ResultsStore

SLOW_PLUGIN = '''
import os
import time

from harness import hookimpl
from plugins.heuristics.bowl_cosine import BowlCosine
from plugins.searchers.random_search import RandomSearch


class SlowBowl(BowlCosine):
    """Eq. 1 that takes 30 ms a batch, so a suite lasts long enough to be killed part-way."""

    def cost(self, rollout):
        time.sleep(0.03)
        return super().cost(rollout)


class Flaky(RandomSearch):
    """Random search that raises while the file named by ``flag`` exists."""

    def __init__(self, space, rng, *, flag="", batch=4):
        super().__init__(space, rng, batch=batch)
        self.flag = flag

    def ask(self):
        if self.flag and os.path.exists(self.flag):
            raise RuntimeError("flaky searcher: flag file present")
        return super().ask()


@hookimpl
def register_heuristics(register):
    register("slow-bowl", SlowBowl)


@hookimpl
def register_searchers(register):
    register("flaky", Flaky)
'''

SLOW_SUITE = suite(
    "slow",
    10,
    1,
    bowl(
        "slow",
        f=None,
        budget=8,
        stop='"budget"',
        searchers='[{ name = "random", batch = 4 }, { name = "rrhc" }]',
        sweep='{ "heuristic.f" = [2, 3, 4] }',
    ).replace('"bowl-cosine"', '"slow-bowl"'),
)


def small_suite(f: int, searchers: str = '["rrhc", "random"]') -> str:
    return suite("small", 3, 2, bowl(f=f, budget=500, searchers=searchers, sweep=NDIM_1_2))


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    (tmp_path / "hb_slow_plugin.py").write_text(SLOW_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "harness.cli", "--plugin", "hb_slow_plugin", "run", *args]


def _slow_run(plugin_dir: Path, stored: int):
    """The slow suite on the process pool in a new session, once ``stored`` trials are in."""
    scen = plugin_dir / "slow.toml"
    scen.write_text(SLOW_SUITE)
    db = plugin_dir / "results.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_dir), *sys.path])}
    args = _cli(str(scen), "--db", str(db), "--jobs", "2", "--record", "none", "--no-report")
    proc = subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    # a guard against a hung run, not a timing: under load (28 on 2 cores, seen) starting the
    # pool and storing 6 trials took over a minute, the old deadline, and the kill found none
    wait_until(lambda: stored_trials(db) >= stored or proc.poll() is not None, 600, "trials", 0.05)
    assert proc.poll() is None, "the suite finished before it could be stopped"
    assert stored_trials(db) >= stored, f"no {stored} trials stored in 600 s: the run hangs"
    return proc, scen, db, args, env


def test_a_killed_suite_resumes_with_every_trial_exactly_once(plugin_dir):
    proc, scen, db, args, env = _slow_run(plugin_dir, 6)
    try:
        os.kill(proc.pid, signal.SIGKILL)  # the driver only, as a crash would
        proc.wait(10)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # then its orphaned workers
    stored = stored_trials(db)
    total = 3 * 2 * 10
    assert 0 < stored < total

    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    m = re.search(r"(\d+) trials; (\d+) already stored .* (\d+) to run", done.stdout)
    assert m and m.groups() == (str(total), str(stored), str(total - stored)), done.stdout

    registry = load_registry(["hb_slow_plugin"])
    suite = load_suite(scen, registry)
    expected = {registry.trial_identity(s) for s in suite.trial_specs()}
    con = sqlite3.connect(db)
    rows = con.execute("SELECT identity, attempts, status FROM trials").fetchall()
    runs = con.execute("SELECT status FROM runs ORDER BY run_id").fetchall()
    con.close()
    assert len(rows) == total and {r[0] for r in rows} == expected  # none lost, none extra
    assert all(r[1] == 1 and r[2] == "ok" for r in rows)  # none run twice
    assert runs == [("killed",), ("done",)]  # the killed run, marked when the store reopened


def test_an_edited_scenario_gets_new_trials_not_the_old_ones(tmp_path, capsys):
    scen = tmp_path / "small.toml"
    db = tmp_path / "r.sqlite"
    base = serial_run(scen, db)
    scen.write_text(small_suite(2))
    assert main(base) == 0
    assert "12 trials; 0 already stored" in capsys.readouterr().out
    assert main(base) == 0
    assert "12 trials; 12 already stored" in capsys.readouterr().out  # plain rerun: all resumed

    scen.write_text(small_suite(3))  # a changed heuristic: nothing carries over
    assert main(base) == 0
    assert "12 trials; 0 already stored" in capsys.readouterr().out
    with ResultsStore.open(db, create=False) as store:
        assert len(store.load()) == 24  # the old version is kept, not overwritten
        latest = store.load_latest()
        assert len(latest) == 12
        assert {t.config["heuristic"]["options"]["f"] for t in latest} == {3}

    scen.write_text(small_suite(2))  # and back: the old trials are found again
    assert main(base) == 0
    assert "12 trials; 12 already stored" in capsys.readouterr().out


def test_failed_trials_are_stored_reported_and_retried(plugin_dir, capsys):
    flag = plugin_dir / "flag"
    flag.write_text("fail")
    scen = plugin_dir / "flaky.toml"
    scen.write_text(small_suite(2, f'["rrhc", {{ name = "flaky", flag = "{flag}" }}]'))
    db = plugin_dir / "r.sqlite"
    base = ["--plugin", "hb_slow_plugin", *serial_run(scen, db)]
    # a plugin that raises does not sink the suite: every trial ran and is stored, and
    # the exit status says some failed
    assert main(base) == 1
    out, err = capsys.readouterr()
    assert "6 failed trial(s) in suite small are stored as failed" in err
    assert "retried when you run it again" in err and "flaky searcher: flag file present" in err
    with ResultsStore.open(db, create=False) as store:
        assert store.count() == {"ok": 6, "failed": 6}

    flag.unlink()
    assert main(base) == 0
    out, err = capsys.readouterr()
    assert "6 already stored" in out and "6 failed before and are retried" in out
    with ResultsStore.open(db, create=False) as store:
        trials = store.load()
        assert store.count() == {"ok": 12}
        assert sorted(t.attempts for t in trials) == [1] * 6 + [2] * 6


def test_jsonl_lists_every_trial_of_the_suite_resumed_ones_included(tmp_path, capsys):
    scen = tmp_path / "small.toml"
    scen.write_text(small_suite(2))
    db = tmp_path / "r.sqlite"
    base = serial_run(scen, db, "--quiet")
    assert main([*base, "--trials", "2"]) == 0
    out = tmp_path / "all.jsonl"
    assert main([*base, "--trials", "3", "--jsonl", str(out)]) == 0
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(records) == 12 and len({r["identity"] for r in records}) == 12
    assert sorted({r["trial"] for r in records}) == [0, 1, 2]
    exported = tmp_path / "export.jsonl"
    assert main(["export", "--db", str(db), "--file", str(exported)]) == 0
    assert [json.loads(x) for x in exported.read_text().splitlines()] == records


def test_ctrl_c_stops_the_run_says_interrupted_once_and_keeps_what_finished(plugin_dir):
    proc, _scen, db, _args, _env = _slow_run(plugin_dir, 4)
    try:
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C sends: the driver and its workers
        out, err = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    lines = [ln for ln in err.decode().splitlines() if "interrupted" in ln]
    assert len(lines) == 1, err.decode()
    stored = stored_trials(db)
    assert f"{stored} trials finished this run and are stored" in lines[0]
    con = sqlite3.connect(db)
    assert con.execute("SELECT status FROM runs").fetchall() == [("interrupted",)]
    con.close()


def test_the_header_counts_what_the_progress_lines_count(tmp_path, capsys):
    shared = (
        small_suite(2).replace('name = "small"', 'name = "twice"')
        + "\n"
        + bowl("again", f=2, budget=500, sweep=NDIM_1_2)
    )  # a second scenario with the very same cells: the trials run once, listed twice
    scen = tmp_path / "twice.toml"
    scen.write_text(shared)
    db = tmp_path / "r.sqlite"
    assert main([*serial_run(scen, db), "--trials", "1"]) == 0
    capsys.readouterr()
    assert main(serial_run(scen, db)) == 0  # 3 trials a cell now: 2 more of each to run
    out = [
        line for line in capsys.readouterr().out.splitlines() if not line.startswith("estimate:")
    ]
    head = re.search(r"(\d+) trials; (\d+) already stored .*, (\d+) to run", out[0])
    progress = [
        m for ln in out if (m := re.match(r"twice: (\d+) trials, (\d+) .*, (\d+) to run", ln))
    ]
    assert head and progress, out[:3]
    assert head.groups() == progress[0].groups() == ("24", "8", "16"), out[:3]
    assert "(8 distinct: scenarios share cells)" in out[0]


def test_a_bad_flag_is_blamed_on_the_flag(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(small_suite(2))
    with pytest.raises(SystemExit) as info:
        main([*serial_run(scen, tmp_path / "r.sqlite"), "--trials", "-2"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --trials: must be an integer >= 1, got -2" in err and "s.toml:" not in err
    with pytest.raises(ScenarioError, match=r"^trials = -2 \(overriding .*s\.toml\): must be"):
        load_suite(scen, load_registry(), trials=-2)  # the Python API says the same
