"""The report: every figure written and decodable, both documents, the paper's table, links."""

from __future__ import annotations

import base64
import io
import re
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, TESTS, THREE, bowl, result, robot, robot_cell, serial_run, space, suite

from harness.cli import main
from harness.commands import run as run_command
from harness.results import TargetResult, TrialResult
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.store.database import PlanEntry, ResultsStore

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
    cell = robot_cell(budget=5000, suite="paper-rw", scenario="wide-coarse", stop="budget")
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


# -- the report reads on its own: hand-made stores --------------------------------------------


def _store(db: Path, suite: str, cases: list[tuple[str, int, dict[str, tuple]]], **cell_kw):
    """A store holding one cell: (searcher, trial, {target: (cycles, K)}) per trial."""
    n_config = cell_kw.pop("n_config", 81)
    budget = cell_kw.pop("budget", 500)
    cell = CellSpec(
        suite=suite,
        scenario="sc",
        cell=cell_kw.pop("cell", {"space.ndim": 2}),
        space={"ndim": 2, "ndiv": 3, "low": 0.0, "high": 1.0},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": 6}),
        world=None,
        targets=tuple(Target(float(t)) for t in cases[0][2]),
        budget=budget,
    )
    items, entries = [], []
    for name, k, targets in cases:
        spec = TrialSpec(cell, Component(name), k, 0)
        r = TrialResult(
            suite=suite,
            scenario="sc",
            cell=dict(cell.cell),
            searcher=name,
            searcher_options={},
            trial=k,
            seed=spec.seed,
            n_config=n_config,
            budget=budget,
            instance={},
            targets={t: TargetResult(t, float(t), 1e-9, c, kk) for t, (c, kk) in targets.items()},
            best_cost=0.0,
            cycles=budget,
            distinct=10,
            wall_s=0.0,
            trace=[(1, 1.0)],
        )
        ident = spec.identity({"x": "1"})
        items.append((ident, spec, r))
        entries.append(PlanEntry(suite, "sc", dict(cell.cell), ident))
    with ResultsStore.open(db) as store:
        store.put(items)
        store.plan(store.begin_run(["test"], "serial", 1, {}, None, "0"), entries)


def _report(tmp_path, cases, build=None, **kw):
    from harness.report.document import build_report

    tmp_path.mkdir(parents=True, exist_ok=True)
    db = tmp_path / "r.sqlite"
    _store(db, "hand", cases, **kw)
    with ResultsStore.open(db) as store:
        paths = build_report(store, tmp_path / "out", recordings=[], **(build or {}))
    return paths, paths.md.read_text()


def test_report_of_a_huge_space(tmp_path):
    cases = [(s, k, {"0": (10 + k, 1)}) for s in ("rrhc", "random") for k in range(3)]
    _, md = _report(tmp_path, cases, n_config=65**400)
    assert "1.463e725" in md  # n_config, exact to four digits
    assert "e-725" in md  # mean / n_config, from logarithms
    assert "OverflowError" not in md


def test_coincident_targets_collapse_to_one_row_with_its_sentence(tmp_path):
    same = [
        (s, k, {"0": (10 + k, 1), "0.05": (10 + k, 1)})
        for s in ("rrhc", "random")
        for k in range(3)
    ]
    _, md = _report(tmp_path, same)
    rows = [line for line in md.splitlines() if line.startswith("| space.ndim=2 |")]
    assert len(rows) == 2 and all("| 0, 0.05 |" in r for r in rows)
    assert "Targets 0 and 0.05 coincide in every cell of sc" in md
    assert "The 0.05 benchmark on dyadic grids" in md  # the explanation goes in the notes
    differ = [
        (s, k, {"0": (10 + k, 1), "0.05": (5 + k, 4)}) for s in ("rrhc", "random") for k in range(3)
    ]
    _, md = _report(tmp_path / "b", differ)
    assert len([x for x in md.splitlines() if x.startswith("| space.ndim=2 |")]) == 4
    assert "coincide in" not in md


def test_a_searcher_with_no_success_stays_in_the_ecdf_legend(tmp_path):
    cases = [("rrhc", k, {"0": (10 + k, 1)}) for k in range(3)]
    cases += [("random", k, {"0": (None, 1)}) for k in range(3)]
    paths, md = _report(tmp_path, cases)
    (svg,) = [p.with_suffix(".svg") for p in paths.images if p.name.startswith("ecdf-")]
    text = svg.read_text()
    assert "random: 0/3 reached" in text and "rrhc: 3/3 reached" in text and "budget" in text
    # censored: a lower bound with the budget, no interval, and an ERT-based speed-up
    assert "| ≥500 (budget 500) |" in md and "x ERT (none reached)" in md


def test_table_and_report_print_the_same_digits(tmp_path):
    from harness.report.text import format_table

    rng = np.random.default_rng(7)
    cases = [
        (s, k, {"0": (int(rng.integers(1, 400)) if s == "rrhc" or k % 3 else None, 1)})
        for s in ("rrhc", "grid-refinement", "random")
        for k in range(9)
    ]
    _, md = _report(tmp_path, cases)
    with ResultsStore.open(tmp_path / "r.sqlite") as store:
        table = format_table(store.load_latest())
    from harness.report.text import ert_text, mean_text, per_config_text, table_rows

    with ResultsStore.open(tmp_path / "r.sqlite") as store:
        rows, _ = table_rows(store.load_latest())
    assert len(rows) == 3
    for r in rows:
        for text in (mean_text(r), per_config_text(r), ert_text(r)):
            assert text in table and text in md, text


def test_a_section_can_be_appended(tmp_path):
    from harness.report.document import SECTIONS

    def closed_loop(ctx, doc):
        doc.h(2, "Closed loop")
        doc.p(f"{len(ctx.rows)} rows seen")

    cases = [("rrhc", k, {"0": (10 + k, 1)}) for k in range(2)]
    _, md = _report(tmp_path, cases, build={"sections": [*SECTIONS, closed_loop]})
    assert md.rstrip().endswith("1 rows seen") and "## Closed loop" in md


def test_the_results_doc_runs_a_suite_from_python_with_its_tables(tmp_path, monkeypatch, capsys):
    doc = (REPO / "docs" / "results.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, flags=re.S)
    (block,) = [textwrap.dedent(b) for b in blocks if "run_suite" in b]
    monkeypatch.chdir(tmp_path)  # from any folder
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))
    # a robot cell with target "global" (it needs the exact table), serially; else verbatim
    (tmp_path / "global.toml").write_text(ROBOT_GLOBAL)
    block = block.replace('scenarios / "quick.toml"', 'Path("global.toml")')
    block = block.replace('executor="process"', 'executor="serial"')
    assert "global.toml" in block and "serial" in block
    scope: dict = {}
    exec(compile(block, "docs/results.md", "exec"), scope)
    results = scope["done"].results
    assert len(results) == 4 and all(r.targets["global"].K for r in results)
    assert all(r.targets["global"].cycles is not None for r in results)
    assert "global" in capsys.readouterr().out
    assert (tmp_path / "hillbench-results" / "report.html").is_file()


ROBOT_GLOBAL = suite(
    "doc", 2, 1,
    robot("wide", space=space(3, 2, -2.1, 2.1), targets='["global"]', budget=2000,
          searchers='["rrhc", "grid-refinement"]'),
)  # fmt: skip


def test_a_cell_label_keeps_the_scenario_order_of_its_keys(tmp_path):
    # the recorder writes recordings/<suite>/<scenario>/<CellSpec.label>/...: the same text
    cases = [("rrhc", k, {"0": (10 + k, 1)}) for k in range(2)]
    _, md = _report(tmp_path, cases, cell={"space.ndim": 2, "heuristic.f": 6})
    assert "| space.ndim=2,heuristic.f=6 |" in md and "heuristic.f=6,space.ndim" not in md


def test_recording_sizes_are_labelled_in_binary_units():
    from harness.commands.recordings import _size

    assert _size(512) == "512 B" and _size(150 * 1024) == "150.0 KiB"
    assert _size(3 * 1024**2) == "3.0 MiB"


def test_the_report_explains_each_suite_and_scenario_and_the_papers_claims(filled):
    from harness.report.document import build_report

    tmp, db = filled
    with ResultsStore.open(db) as store:
        md = build_report(store, tmp / "explained").md.read_text()
    # a headline per suite: what was compared and the main result with its interval
    assert re.search(r"Compared rrhc, grid-refinement and random on \d+ cell\(s\)", md)
    assert "In the largest space (" in md and "Over all cells and targets:" in md
    # what each scenario is
    assert "Landscape `bowl-cosine` (f=2) through simulator `identity`. Control space: ndim" in md
    assert "World `perlin-corridor` (preset=wide)" in md
    # the paper's section 3 claims beside the measured speed-ups, for each kind of sweep
    # dims, divs, freq and anytime (which sweeps ndiv too)
    assert md.count("The paper's claim for this sweep (section 3)") == 4
    assert "comparable (ndim ≤ 2)" in md and "comparable (ndiv ≤ 5)" in md
    assert "rrhc faster, by less as f grows" in md
    assert re.search(r"random / rrhc, target 0: from \S+x to \S+x as f grows; ", md)


def test_all_failed_scenarios_draw_no_empty_ecdf_and_latest_run_only_is_said(tmp_path, capsys):
    """A scenario whose every trial failed has no ECDF panels to draw; a rerun with fewer
    trials shows its latest run and says the rest of the store is not shown."""
    from helpers import bowl, serial_run, suite, write

    from harness.cli import main

    plugins = str(TESTS / "fake_plugins.py")
    text = suite("mixed", 2, 1, bowl("good"), bowl("bad", searchers='["explodes"]'))
    scen, db, out = write(tmp_path, text), tmp_path / "r.sqlite", tmp_path / "out"
    assert main(["--plugin", plugins, *serial_run(scen, db, "--no-estimate")]) == 1
    assert main(["--plugin", plugins, *serial_run(scen, db, "--no-estimate", "--trials", "1")])
    capsys.readouterr()
    assert main(["report", "--db", str(db), "--out", str(out)]) == 0
    names = [p.name for p in (out / "figures").glob("ecdf-*.png")]
    assert any("good" in n for n in names) and not any("bad" in n for n in names), names
    md = (out / "report.md").read_text()
    assert "each suite's latest run (the store holds 6 trials in all" in md
    assert main(["export", "--db", str(db), "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "wrote 3 trials" in err and "latest run only, of 6 trials stored in all" in err, err
