"""The report: every figure written and decodable, both documents, the paper's table, links."""

from __future__ import annotations

import base64
import io
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from helpers import THREE, bowl, result, serial_run, suite

from harness.cli import main
from harness.commands import run as run_command
from harness.results import TargetResult
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.store import PlanEntry, ResultsStore

DIMS = bowl(
    "dims", targets="[0.0, 0.05]", budget=800, searchers=THREE, sweep='{ "space.ndim" = [1, 2] }'
)
SUITE = suite(
    "rep",
    3,
    4,
    DIMS,
    bowl("divs", ndim=1, budget=800, sweep='{ "space.ndiv" = [2, 3, 4] }'),
    bowl("freq", f=None, budget=800, sweep='{ "heuristic.f" = [1, 3] }'),
    bowl(
        "anytime",
        f=3,
        targets='["global"]',
        budget=300,
        stop='"budget"',
        sweep='{ "space.ndiv" = [2, 3] }',
    ),
)


def _robot_trials(store: ResultsStore) -> None:
    """Stand-ins for the robot suite (wide corridor, coarse control): the paper table's input."""
    cell = CellSpec(
        suite="paper-rw",
        scenario="wide-coarse",
        cell={},
        space={"ndim": 4, "ndiv": 3, "low": -2.1, "high": 2.1},
        simulator=Component("diff-drive"),
        heuristic=Component("path-clearance"),
        world=Component("perlin-corridor", {"preset": "wide"}),
        targets=(Target("global"),),
        budget=5000,
        stop="budget",
    )
    rng = np.random.default_rng(0)
    entries = []
    items = []
    for name, scale in (("rrhc", 470), ("grid-refinement", 3200), ("random", 2700)):
        for k in range(6):
            spec = TrialSpec(cell, Component(name), k, 0)
            hit = int(rng.integers(scale // 2, scale * 3 // 2))
            trace = [(1, 5.0), (hit // 2, 0.5), (hit, 0.04)]
            r = result(
                spec,
                targets={"global": TargetResult("global", 0.04, 1e-9, hit, 2)},
                best_cost=0.04,
                distinct=4000,
                trace=trace,
            )
            ident = spec.identity({"x": "1"})
            items.append((ident, spec, r))
            entries.append(PlanEntry("paper-rw", "wide-coarse", {}, ident))
    store.put(items)
    run_id = store.begin_run(["test"], "serial", 1, {}, None, "0")
    store.plan(run_id, entries)


@pytest.fixture
def filled(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scen = tmp_path / "rep.toml"
    scen.write_text(SUITE)
    db = tmp_path / "results.sqlite"
    assert main(serial_run(scen, db, "--quiet")) == 0
    with ResultsStore.open(db) as store:
        _robot_trials(store)
    # a recording where the recorder puts it: recordings/<suite>/<scenario>/<cell>/<searcher>/
    rec = tmp_path / "recordings" / "rep" / "dims" / "space.ndim=2" / "rrhc" / "trial-0.rrd"
    rec.parent.mkdir(parents=True)
    rec.write_bytes(b"RRF2 stand-in")
    return tmp_path, db


def _decode_png(data: bytes) -> np.ndarray:
    import matplotlib.image as mpimg

    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return mpimg.imread(io.BytesIO(data), format="png")


def test_report_writes_every_figure_and_both_documents(filled, capsys):
    tmp, db = filled
    out = tmp / "rep-out"
    assert main(["report", "--db", str(db), "--out", str(out)]) == 0
    assert "report.html" in capsys.readouterr().out
    pngs = sorted((out / "figures").glob("*.png"))
    names = [p.stem for p in pngs]
    for prefix in (
        "fig3-ndim-rep-dims",
        "fig4-ndiv-rep-divs",
        "fig5-f-rep-freq",
        "ecdf-rep-dims",
        "anytime-anytime-rep",
        "fig7-anytime-paper-rw",
    ):
        assert any(n.startswith(prefix) for n in names), (prefix, names)
    for png in pngs:
        img = _decode_png(png.read_bytes())
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert float(img[..., :3].std()) > 0.01  # not a blank canvas
        svg = png.with_suffix(".svg")
        root = ET.parse(svg).getroot()
        assert root.tag.endswith("svg") and len(list(root.iter())) > 50

    md = (out / "report.md").read_text()
    for p in pngs:
        assert f"figures/{p.name}" in md
    # the paper's quoted numbers beside the measured ones
    assert re.search(r"\| wide \| coarse \| rrhc \| 468 \|", md)
    assert "| wide | coarse | grid-refinement | 3219 |" in md and "0.041" in md
    # the recording is linked from its cell's row, relative to the report
    assert "[trial-0](../recordings/rep/dims/space.ndim=2/rrhc/trial-0.rrd)" in md
    assert "ERT" in md and "[95% CI]" in md

    html = (out / "report.html").read_text()
    blobs = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", html)
    assert len(blobs) == len(pngs)
    for blob in blobs:
        _decode_png(base64.b64decode(blob))
    assert (
        "<table>" in html and 'href="../recordings/rep/dims/space.ndim=2/rrhc/trial-0.rrd"' in html
    )


def test_report_of_an_empty_or_unknown_suite_says_so(filled, capsys):
    tmp, db = filled
    assert main(["report", "--db", str(db), "--suite", "nope", "--out", str(tmp / "x")]) == 2
    err = capsys.readouterr().err
    assert "no trials to report for suite(s) nope" in err and "rep" in err


def test_export_formats_have_the_same_fields(filled):
    tmp, db = filled
    import csv
    import json

    import pyarrow.parquet as pq

    assert main(["export", "--db", str(db), "--file", str(tmp / "t.jsonl")]) == 0
    assert main(["export", "--db", str(db), "--file", str(tmp / "t.csv")]) == 0
    assert (
        main(["export", "--db", str(db), "--format", "parquet", "--file", str(tmp / "t.pq")]) == 0
    )
    rows = [json.loads(x) for x in (tmp / "t.jsonl").read_text().splitlines()]
    with (tmp / "t.csv").open() as fh:
        table = list(csv.DictReader(fh))
    pq_table = pq.read_table(tmp / "t.pq")
    assert len(rows) == len(table) == pq_table.num_rows > 0
    assert list(rows[0]) == list(table[0]) == pq_table.column_names
    assert json.loads(table[0]["targets"]) == rows[0]["targets"]
    assert pq_table.column("cycles").to_pylist() == [r["cycles"] for r in rows]


def test_main_job_writes_results_report_and_recordings(tmp_path, monkeypatch, capsys):
    tiny = tmp_path / "quick.toml"
    tiny.write_text(suite("rep", 2, 4, DIMS))
    monkeypatch.setattr(run_command, "DEFAULT_SCENARIO", Path(tiny))
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--executor", "serial"]) == 0  # no file: the quick suite, default outputs
    out = capsys.readouterr().out
    assert "results:    hillbench-results/results.sqlite" in out
    assert "report:     hillbench-results/report.html" in out
    assert "recordings: recordings/" in out
    rrds = sorted((tmp_path / "recordings").glob("**/*.rrd"))
    assert len(rrds) == 2 * 3  # --record first: trial 0 of each of 2 cells x 3 searchers
    assert (tmp_path / "hillbench-results" / "report.md").read_text().count("trial-0.rrd") == 12


def test_export_out_is_a_directory_as_for_run_and_report(filled, capsys):
    tmp, db = filled
    assert main(["export", "--db", str(db), "--out", str(tmp / "x"), "--format", "jsonl"]) == 0
    rows = (tmp / "x" / "trials.jsonl").read_text().splitlines()
    assert main(["export", "--db", str(db)]) == 0  # default: beside the database
    assert len((db.parent / "trials.csv").read_text().splitlines()) == len(rows) + 1  # + header
    capsys.readouterr()
    assert main(["export", "--db", str(db), "--out", str(tmp / "t.csv")]) == 2  # a file name
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out is a directory" in err and "--file" in err
