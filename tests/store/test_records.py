"""``hillbench export`` of drives, trials and both: a trial that is not a drive has a real null."""

from __future__ import annotations

import csv
import json

import pytest
from helpers import bowl, drive, into_closed_pipe, serial_run, suite, write

from harness.cli import main
from harness.errors import PIPE_CLOSED

DRIVES = suite("cl", 1, 5, drive())


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exports")
    drives = write(tmp, DRIVES, "drives.toml")
    trials = write(tmp, suite("bowls", 2, 1, bowl()), "trials.toml")
    out = {}
    for name, files in {"drives": [drives], "trials": [trials], "both": [trials, drives]}.items():
        db = tmp / f"{name}.sqlite"
        argv = serial_run(files[0], db, "--quiet")
        argv[2:2] = map(str, files[1:])  # the other scenario files, before the options
        assert main(argv) == 0
        out[name] = db
    return tmp, out


def _exports(tmp, db, name):
    import pyarrow.parquet as pq

    paths = {f: tmp / f"{name}.{f}" for f in ("jsonl", "csv", "parquet")}
    for fmt, path in paths.items():
        assert main(["export", "--db", str(db), "--format", fmt, "--file", str(path)]) == 0
    rows = [json.loads(x) for x in paths["jsonl"].read_text().splitlines()]
    with paths["csv"].open() as fh:
        table = list(csv.DictReader(fh))
    pq_rows = pq.read_table(paths["parquet"]).to_pylist()
    return rows, table, pq_rows


@pytest.mark.parametrize("name", ["drives", "trials", "both"])
def test_a_trial_that_is_no_drive_exports_a_null_drive(stores, name):
    tmp, dbs = stores
    rows, table, pq_rows = _exports(tmp, dbs[name], name)
    assert len(rows) == len(table) == len(pq_rows) > 0
    kinds = {r["drive"] is not None for r in rows}
    assert kinds == {"drives": {True}, "trials": {False}, "both": {True, False}}[name]
    for r, c, p in zip(rows, table, pq_rows, strict=True):
        assert r["identity"] == c["identity"] == p["identity"]
        if r["drive"] is None:
            assert c["drive"] == ""  # an empty cell, as every other missing value in CSV
            assert p["drive"] is None  # a null, not the text "null"
        else:
            assert r["drive"]["steps"] == len(r["drive"]["step_records"]) > 0
            assert json.loads(c["drive"]) == r["drive"] == json.loads(p["drive"])
    assert not any(p[k] == "null" for p in pq_rows for k in p)


def test_export_to_a_reader_that_left_ends_quietly(stores):
    """`hillbench export --file - | head`: not "cannot write: Broken pipe", no traceback."""
    _, dbs = stores
    done = into_closed_pipe("export", "--db", str(dbs["both"]), "--format", "jsonl", "--file", "-")
    assert (done.returncode, done.stderr) == (PIPE_CLOSED, "")


def test_csv_text_that_a_spreadsheet_would_run_is_neutralised(tmp_path):
    from harness.store.records import FIELDS, write_records

    rec = dict.fromkeys(FIELDS)
    rec.update(scenario="=HYPERLINK(\"http://x\")", searcher="@sum", error="-boom", trial=3,
               best_cost=-1.5, status="ok")  # fmt: skip
    out = tmp_path / "t.csv"
    write_records(out, [rec], "csv")
    (row,) = csv.DictReader(out.open())
    assert row["scenario"] == '\'=HYPERLINK("http://x")' and row["searcher"] == "'@sum"
    assert row["error"] == "'-boom" and row["status"] == "ok"
    assert row["best_cost"] == "-1.5" and row["trial"] == "3"  # numbers stay numbers
    write_records(tmp_path / "t.jsonl", [rec], "jsonl")  # JSON keeps the text as it is
    assert json.loads((tmp_path / "t.jsonl").read_text())["scenario"] == rec["scenario"]
