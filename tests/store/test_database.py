"""The SQLite results store: round trips, resume bookkeeping, and bad files that must survive."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import pytest
from helpers import bowl, drive, result, serial_run, suite, write

from harness.cli import main
from harness.results import TargetResult, TrialResult
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.store.database import SCHEMA_VERSION, PlanEntry, ResultsStore, StoreError
from harness.store.records import record

SUITE = suite("st", 2, 5, bowl())


def _spec(ndim=2, ndiv=3, trial=0, searcher="rrhc") -> TrialSpec:
    cell = CellSpec(
        suite="s",
        scenario="sc",
        cell={"space.ndim": ndim},
        space={"ndim": ndim, "ndiv": ndiv, "low": 0.0, "high": 1.0},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": 2}),
        world=None,
        targets=(Target(0.0), Target("global")),
        budget=1000,
    )
    return TrialSpec(
        cell, Component(searcher, {"memory": True} if searcher == "rrhc" else {}), trial, 7
    )


def _result(spec: TrialSpec, error: str | None = None) -> TrialResult:
    return result(
        spec,
        instance={"d_index": [1, 2]},
        targets={
            "0": TargetResult("0", 0.0, 1e-9, None if error else 17, 1),
            "global": TargetResult("global", 0.0, 1e-9, 17, 10**30),
        },
        best_cost=float("nan") if error else 0.0,
        cycles=17,
        distinct=15,
        wall_s=0.25,
        trace=[(1, 3.5), (9, 0.25), (17, 0.0)],
        error=error,
    )


def test_round_trip_keeps_every_field(tmp_path):
    spec = _spec(ndim=8, ndiv=10)  # n_config = 1025**8 > 2**63: stored exactly as text
    r = _result(spec)
    with ResultsStore.open(tmp_path / "r.sqlite") as store:
        store.put([("id1", spec, r)])
        (t,) = store.load(["id1"])
    assert t.result == r
    assert t.result.n_config == 1025**8
    assert t.result.targets["global"].K == 10**30
    assert t.config["space"]["ndim"] == 8 and t.config["stop"] == "targets"
    assert t.searcher_label == "rrhc[memory=True]" and t.cell_label == "space.ndim=8"
    assert t.ok and t.attempts == 1
    rec = record(t)
    assert rec["identity"] == "id1" and rec["status"] == "ok" and rec["trace"][1] == [9, 0.25]


def test_finished_failed_and_retry_attempts(tmp_path):
    a, b = _spec(trial=0), _spec(trial=1)
    with ResultsStore.open(tmp_path / "r.sqlite") as store:
        store.put([("a", a, _result(a)), ("b", b, _result(b, error="PluginError: boom"))])
        assert store.finished(["a", "b", "c"]) == {"a"}
        assert store.failed(["a", "b", "c"]) == {"b"}
        (fb,) = store.load(["b"])
        assert not fb.ok and math.isnan(fb.result.best_cost) and fb.result.error.endswith("boom")
        store.put([("b", b, _result(b))])  # the retry replaces the failed row
        (rb,) = store.load(["b"])
        assert rb.ok and rb.attempts == 2
        assert store.count() == {"ok": 2}
        rows = store._conn.execute("SELECT COUNT(*) FROM targets WHERE identity = 'b'").fetchone()
        assert rows[0] == 2  # the old row's targets went with it


def test_plan_names_override_stored_names(tmp_path):
    # one identity listed by two scenarios: stored once, shown under each name
    spec = _spec()
    with ResultsStore.open(tmp_path / "r.sqlite") as store:
        store.put([("x", spec, _result(spec))])
        run = store.begin_run(["t"], "serial", 1, {}, None, "0")
        store.plan(
            run,
            [
                PlanEntry("s", "ndim-sweep", {"space.ndim": 2}, "x"),
                PlanEntry("s", "f-sweep", {"heuristic.f": 2}, "x"),
                PlanEntry("s", "f-sweep", {"heuristic.f": 3}, "missing"),
            ],
        )
        trials = store.load_plan(run, "s")
        assert [(t.result.scenario, t.cell_label) for t in trials] == [
            ("ndim-sweep", "space.ndim=2"),
            ("f-sweep", "heuristic.f=2"),
        ]
        run2 = store.begin_run(["t"], "serial", 1, {}, None, "0")
        store.plan(run2, [PlanEntry("s", "only", {}, "x")])
        assert store.latest_runs() == {"s": run2}
        assert [t.result.scenario for t in store.load_latest()] == ["only"]


def test_a_directory_or_a_file_in_the_way_is_a_clear_error(tmp_path):
    (tmp_path / "dir.sqlite").mkdir()
    with pytest.raises(StoreError, match=r"dir\.sqlite: is a directory.*--db"):
        ResultsStore.open(tmp_path / "dir.sqlite")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(StoreError, match=r"afile.*cannot create the directory.*--db PATH"):
        ResultsStore.open(tmp_path / "afile" / "r.sqlite")
    with pytest.raises(StoreError, match=r"no results database here.*hillbench run"):
        ResultsStore.open(tmp_path / "none.sqlite", create=False)


def test_a_file_that_is_not_a_database_is_left_untouched(tmp_path):
    path = tmp_path / "results.sqlite"
    payload = b"my thesis, chapter 3\n" * 50
    path.write_bytes(payload)
    with pytest.raises(
        StoreError, match=r"results\.sqlite: not a SQLite database.*untouched.*--db"
    ):
        ResultsStore.open(path)
    assert path.read_bytes() == payload


def test_another_programs_database_is_left_untouched(tmp_path):
    path = tmp_path / "other.sqlite"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.execute("INSERT INTO customers VALUES ('ada')")
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(StoreError, match=r"not a hillbench results database.*customers"):
        ResultsStore.open(path)
    assert path.read_bytes() == before


def test_a_damaged_results_database_is_reported_and_kept(tmp_path):
    path = tmp_path / "results.sqlite"
    spec = _spec()
    with ResultsStore.open(path) as store:
        store.put([(f"id{i}", spec, _result(spec)) for i in range(200)])
    con = sqlite3.connect(path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    data = bytearray(path.read_bytes())
    page = 4096
    for off in range(2 * page, len(data), page):  # scribble over every page past the first two
        data[off + 8 : off + 40] = b"\xff" * 32
    path.write_bytes(bytes(data))
    damaged = path.read_bytes()
    with pytest.raises(
        StoreError,
        match=r"results\.sqlite: the results database is damaged.*"
        r"untouched.*\.recover.*--db NEW_PATH",
    ):
        ResultsStore.open(path)
    assert path.read_bytes() == damaged


def test_run_refuses_a_bad_db_before_running_anything(tmp_path, capsys):
    scen = tmp_path / "st.toml"
    scen.write_text(SUITE)
    bad = tmp_path / "results.sqlite"
    bad.write_text("not a database")
    code = main(serial_run(scen, bad, "--quiet"))
    err = capsys.readouterr().err
    assert code == 2
    assert f"{bad}: not a SQLite database" in err and "--db NEW_PATH" in err
    assert bad.read_text() == "not a database"
    code = main(["report", "--db", str(tmp_path / "nothing.sqlite"), "--out", str(tmp_path)])
    assert code == 2 and "no results database here" in capsys.readouterr().err


def test_a_run_keeps_the_command_line_it_was_given(tmp_path):
    scen = tmp_path / "st.toml"
    scen.write_text(SUITE)
    db = tmp_path / "r.sqlite"
    args = serial_run(scen, db, "--quiet")
    assert main(args) == 0
    with ResultsStore.open(db) as store:
        (run,) = store.runs()
    assert json.loads(run["argv"]) == ["hillbench", *args]  # not this process's sys.argv
    assert run["status"] == "done" and run["executor"] == "serial"


# ---------------------------------------------------------------- schema versions


def _as_schema_1(db) -> None:
    """Make ``db`` what version 1 wrote before closed loops: the same tables without the two
    drive tables (the first closed-loop code wrote them under version 1: see below), and
    without trials.run_length (version 3)."""
    con = sqlite3.connect(db)
    con.execute("ALTER TABLE trials DROP COLUMN run_length")
    con.execute("DROP TABLE drive_steps")
    con.execute("DROP TABLE drives")
    con.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    con.commit()
    con.close()


def _schema(db) -> tuple[int, set[str]]:
    con = sqlite3.connect(db)
    version = int(con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0])
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    con.close()
    return version, tables


def test_a_new_store_has_the_schema_version_of_its_tables(tmp_path):

    with ResultsStore.open(tmp_path / "r.sqlite"):
        pass
    version, tables = _schema(tmp_path / "r.sqlite")
    # 2: the drives tables came with the closed loop; 3: trials.run_length; 4: claims, runs.pid
    assert version == SCHEMA_VERSION == 4
    assert {"drives", "drive_steps", "claims"} <= tables
    con = sqlite3.connect(tmp_path / "r.sqlite")
    assert "run_length" in {r[1] for r in con.execute("PRAGMA table_info(trials)")}
    assert {"pid", "host", "heartbeat_at"} <= {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    con.close()


def _run_and_read(tmp_path: Path, text: str, filename: str) -> tuple[Path, Path, list[dict]]:
    """The suite ``text`` run serially into a new store: its file, the store and its records."""
    scen, db = write(tmp_path, text, filename), tmp_path / "r.sqlite"
    assert main(serial_run(scen, db, "--quiet")) == 0
    with ResultsStore.open(db, create=False) as store:
        return scen, db, [record(t) for t in store.load()]


def test_a_version_1_store_is_read_as_it_is_and_resumed_after_an_upgrade(tmp_path, capsys):
    scen, db, before = _run_and_read(tmp_path, SUITE, "st.toml")
    _as_schema_1(db)
    # read (report, export): the file is left a version 1 file
    assert main(["report", "--db", str(db), "--out", str(tmp_path / "rep")]) == 0
    with ResultsStore.open(db, create=False) as store:
        assert [record(t) for t in store.load()] == before
    version, tables = _schema(db)
    assert version == 1 and "drives" not in tables
    # written (a rerun): upgraded in place, every trial kept, nothing rerun
    capsys.readouterr()
    assert main(serial_run(scen, db)) == 0
    assert "0 to run" in capsys.readouterr().out
    version, tables = _schema(db)
    assert version == SCHEMA_VERSION and {"drives", "drive_steps"} <= tables
    with ResultsStore.open(db, create=False) as store:
        assert [record(t) for t in store.load()] == before


DRIVE_SUITE = suite("cl1", 2, 3, drive("d", max_steps=4))


def test_a_version_1_store_with_drives_keeps_them_read_and_upgraded(tmp_path, capsys):
    """The first closed-loop code wrote its drive tables under version 1: read as they are,
    and kept, row for row, when a run upgrades the file."""
    scen, db, before = _run_and_read(tmp_path, DRIVE_SUITE, "cl.toml")
    assert len(before) == 2 and all(r["drive"]["steps"] >= 1 for r in before)
    con = sqlite3.connect(db)
    con.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")  # tables stay
    con.execute("ALTER TABLE trials DROP COLUMN run_length")  # version 3's column
    con.commit()
    con.close()
    with ResultsStore.open(db, create=False) as store:  # read-only: as it is
        assert [record(t) for t in store.load()] == before
    assert _schema(db)[0] == 1
    capsys.readouterr()
    assert main(serial_run(scen, db)) == 0  # written: upgraded, nothing rerun, nothing lost
    assert "0 to run" in capsys.readouterr().out
    assert _schema(db)[0] == SCHEMA_VERSION
    with ResultsStore.open(db, create=False) as store:
        assert [record(t) for t in store.load()] == before


def test_a_newer_schema_is_refused_in_one_line_naming_the_file(tmp_path, capsys):
    scen = tmp_path / "st.toml"
    scen.write_text(SUITE)
    db = tmp_path / "r.sqlite"
    with ResultsStore.open(db):
        pass
    con = sqlite3.connect(db)
    from harness.store.database import SCHEMA_VERSION

    con.execute(
        "UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),)
    )
    con.commit()
    con.close()
    before = db.read_bytes()
    for argv in (
        serial_run(scen, db, "--quiet"),
        ["report", "--db", str(db), "--out", str(tmp_path / "rep")],
        ["export", "--db", str(db), "--file", str(tmp_path / "t.csv")],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert (
            f"{db}: results schema version {SCHEMA_VERSION + 1} is newer than this hillbench "
            f"reads ({SCHEMA_VERSION})" in err
        )
        assert "upgrade hillbench" in err and "--db NEW_PATH" in err
    assert db.read_bytes() == before
