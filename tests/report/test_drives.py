"""The closed-loop tables: one engine (harness/report/stats.py) and one set of texts
(harness/report/text.py) for the terminal and the report."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import drive, serial_run, suite, write

from harness.cli import main
from harness.report.stats import wilson_ci
from harness.report.text import fmt, format_table
from harness.results import TrialResult
from harness.store.database import ResultsStore

DRIVES = suite(
    "cl",
    3,
    5,
    drive(
        "swept",
        max_steps=12,
        searchers='["rrhc", "random"]',
        sweep='{ "closed_loop.cycles_per_step" = [2, 60] }',
    ),
    drive("plain", cycles_per_step=5, max_steps=12),
)


def _drive(reached: bool, progress: float, regrets: list[float], end: float = 3.0) -> dict:
    steps = [{"regret": r, "found": r == 0.0} for r in regrets]
    return {
        "closed_loop": {"cycles_per_step": 10, "execute_segments": 1, "max_steps": 50},
        "reached": reached,
        "progress": progress,
        "end": end,
        "steps": len(steps),
        "wall_s_per_step": 0.002,
        "step_records": steps,
    }


def _result(drive: dict | None, trial: int, error: str | None = None) -> TrialResult:
    return TrialResult(
        suite="s", scenario="d", cell={}, searcher="random", searcher_options={}, trial=trial,
        seed=trial, n_config=81, budget=10, instance={}, targets={}, best_cost=0.0, cycles=10,
        distinct=10, wall_s=0.1, exhausted=False, trace=[], error=error, drive=drive,
    )  # fmt: skip


def test_drive_statistics_come_from_the_one_engine():
    from harness.report.stats import drive_stats

    results = [
        _result(_drive(True, 3.2, [0.0, 0.5]), 0),  # past the finish: progress counts as 1
        _result(_drive(False, 1.5, [1.0, 2.0, 0.0]), 1),
        _result(_drive(False, 0.75, [4.0]), 2),
        _result(None, 3, error="ValueError: boom"),
    ]
    (g,) = drive_stats(results)
    assert (g.n, g.reached, g.failed) == (3, 1, 1)
    assert g.success_ci == wilson_ci(1, 3)
    assert g.progress == pytest.approx((1.0 + 0.5 + 0.25) / 3)
    assert g.progress_m == pytest.approx((3.2 + 1.5 + 0.75) / 3)
    assert g.regret_quantile(0.5) == 0.75 == float(np.median([0.0, 0.5, 1.0, 2.0, 0.0, 4.0]))
    assert g.found_rate == pytest.approx(2 / 6)
    assert g.cell_label == "default"  # the label of an unswept cell everywhere, not "-"
    printed = format_table(results)
    row = next(ln for ln in printed.splitlines() if ln.startswith("d "))
    assert re.search(r"\bdefault\b", row) and "1/3 (+1 failed)" in row
    assert "0.5833 (1.817 m)" in row  # fmt's four digits, as the report prints them


@pytest.fixture(scope="module")
def drives_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("drives")
    path = write(tmp, DRIVES, "cl.toml")
    db = tmp / "r.sqlite"
    assert main(serial_run(path, db, "--quiet")) == 0
    return tmp, db


def test_the_terminal_and_the_report_print_the_same_digits(drives_run):
    from harness.report.document import build_report

    tmp, db = drives_run
    with ResultsStore.open(db, create=False) as store:
        trials = store.load_latest()
        paths = build_report(store, tmp / "rep")
    printed = format_table(trials).splitlines()
    head = re.split(r"\s{2,}", printed[0])
    md_rows = [
        [c.strip() for c in ln.strip("|").split("|")]
        for ln in paths.md.read_text().splitlines()
        if ln.startswith(("| swept |", "| plain |"))
    ]
    assert len(md_rows) == 5  # 2 searchers x 2 budgets, and the plain cell
    seen = 0
    for line in printed[2:]:
        cells = dict(zip(head, re.split(r"\s{2,}", line), strict=False))
        if cells.get("scenario") not in ("swept", "plain"):
            continue
        (md,) = [
            r for r in md_rows
            if r[0] == cells["scenario"] and r[3] == cells["searcher"]
            and r[4] == cells["cycles/step"]
        ]  # fmt: skip
        # the same text for the same statistic: k/n, then the report adds its interval
        assert md[5].startswith(cells["reached the end"] + " ("), (md[5], cells)
        assert md[6] == cells["mean progress"]
        seen += 1
    assert seen == 5
    assert "| plain | wide | coarse (ndiv=3) | random | 5 |" in paths.md.read_text()


@pytest.mark.parametrize(
    ("outcomes", "says"),
    [
        ([(True, None), (False, None), (None, "boom")], ("1/2 (50%) [", "(+1 failed)")),
        ([(None, "boom"), (None, "boom")], ("0/0 (+2 failed)",)),
    ],
    ids=["one-failed", "all-failed"],
)
def test_a_failed_drive_is_counted_in_the_report_s_drive_table(tmp_path, outcomes, says):
    """A drive whose plugin raised has no drive to show: its cell's row says so, and it is not
    mixed into the open-loop statistics, even when every drive of the cell failed."""
    from helpers import result

    from harness.report.document import build_report
    from harness.results import TargetResult
    from harness.specs import CellSpec, Component, Target, TrialSpec
    from harness.store.database import PlanEntry

    cell = CellSpec(
        suite="cl", scenario="d", cell={},
        space={"ndim": 4, "ndiv": 3, "low": -2.1, "high": 2.1},
        simulator=Component("diff-drive"), heuristic=Component("path-clearance"),
        world=Component("perlin-corridor", {"preset": "wide"}), targets=(Target("end"),),
        budget=10, closed_loop={"cycles_per_step": 10, "execute_segments": 1, "max_steps": 50},
    )  # fmt: skip
    items, entries = [], []
    made = {True: lambda: _drive(True, 3.0, [0.0]), False: lambda: _drive(False, 1.5, [1.0])}
    for k, (reached, error) in enumerate(outcomes):
        drive = None if reached is None else made[reached]()
        spec = TrialSpec(cell, Component("random"), k, 0)
        for s in (drive or {}).get("step_records", []):
            s.update(
                pose=[0, 0, 0], plan=[0] * 4, control=[0.0] * 4, cycles=10, distinct=10,
                best_cost=1.0, optimum=1.0, cycles_to_optimum=None, end_pose=[0, 0, 0],
                progress=1.0, clearance=0.1, collided=False, wall_s=0.001, table_s=0.0,
                step=0,
            )  # fmt: skip
        if drive is not None:
            drive.update(stop="end" if drive["reached"] else "steps", collisions=0,
                         min_clearance=0.1, cycles=10, table_s=0.0, mean_regret=0.0,
                         found_rate=1.0)  # fmt: skip
        r = result(
            spec, drive=drive, error=error,
            targets={"end": TargetResult("end", 0.0, 0.0, 10 if drive and drive["reached"] else None, None)},
        )  # fmt: skip
        ident = spec.identity({"x": "1"})
        items.append((ident, spec, r))
        entries.append(PlanEntry("cl", "d", {}, ident))
    db = tmp_path / "r.sqlite"
    with ResultsStore.open(db) as store:
        store.put(items)
        store.plan(store.begin_run(["test"], "serial", 1, {}, None, "0"), entries)
        paths = build_report(store, tmp_path / "rep")
    md = paths.md.read_text()
    row = next(ln for ln in md.splitlines() if ln.startswith("| d | wide |"))
    assert row.startswith("| d | wide | coarse (ndiv=3) | random | 10 | "), row
    assert all(text in row for text in says), row
    assert "| end |" not in md  # not in the open-loop table
    with ResultsStore.open(db, create=False) as store:
        printed = format_table(store.load_latest()).splitlines()
    assert "target" not in printed[0], printed  # the terminal has no open-loop table either
    assert any(says[-1] in line for line in printed), printed


def test_one_trade_off_curve_per_searcher_and_setting(drives_run, tmp_path):
    from harness.report.drives import tradeoff_curves
    from harness.report.stats import drive_stats

    _, db = drives_run
    with ResultsStore.open(db, create=False) as store:
        trials = store.load_latest()
    curves = tradeoff_curves(drive_stats(trials))
    # random of "swept" (2 and 60 cycles a step) and of "plain" (5): one setting, one curve
    assert sorted(curves) == ["random", "rrhc"]
    n, points = curves["random"]
    assert [g.cycles_per_step for g in points] == [2, 5, 60] and n == "3"
    assert {g.scenario for g in points} == {"swept", "plain"}

    # the same searcher under another heuristic is a curve of its own, named by its scenario
    other = DRIVES.replace(
        drive("plain", cycles_per_step=5, max_steps=12),
        drive(
            "costly",
            cycles_per_step=5,
            max_steps=12,
            heuristic='{ name = "path-clearance", collision_cost = 1000.0 }',
        ),
    )
    assert "collision_cost" in other
    db2 = tmp_path / "r.sqlite"
    assert main(serial_run(write(tmp_path, other, "cl.toml"), db2, "--quiet")) == 0
    with ResultsStore.open(db2, create=False) as store:
        curves = tradeoff_curves(drive_stats(store.load_latest()))
    assert sorted(curves) == ["random (costly)", "random (swept)", "rrhc"]
    assert [g.cycles_per_step for g in curves["random (swept)"][1]] == [2, 60]


def test_budgets_a_decade_apart_are_a_gap_in_the_curve():
    from harness.report.drives import _stretches

    x = np.array([10, 30, 100, 300, 1000, 1185921], dtype=float)  # closed-loop.toml's
    assert _stretches(x) == [slice(0, 5), slice(5, 6)]
    assert _stretches(np.array([10.0, 100.0, 1000.0])) == [slice(0, 3)]  # 10x: still one
    assert _stretches(np.array([5.0])) == [slice(0, 1)]


def test_plan_plant_drift_is_in_the_drive_table_and_its_figure(drives_run, tmp_path):
    """Drives on a plant (closed_loop.plant) show their drift, mean over every step and the
    largest, in mm; drives without one show "-", and a report without plants has no column."""
    pytest.importorskip("mujoco")
    from harness.report.document import build_report
    from harness.report.drives import DRIFT_HEAD

    tmp, _ = drives_run
    assert DRIFT_HEAD not in build_report_md(drives_run)
    text = suite(
        "pl", 2, 5,
        drive("on-mj", cycles_per_step=20, max_steps=6, plant='"mujoco-drive"',
              searchers='["random", "rrhc"]'),
        drive("alone", cycles_per_step=20, max_steps=6),
    )  # fmt: skip
    db = tmp_path / "r.sqlite"
    assert main(serial_run(write(tmp_path, text, "pl.toml"), db, "--quiet")) == 0
    with ResultsStore.open(db, create=False) as store:
        trials = store.load_latest()
        paths = build_report(store, tmp_path / "rep")
    md = paths.md.read_text()
    head = next(ln for ln in md.splitlines() if ln.startswith("| scenario | corridor |"))
    assert head.rstrip(" |").endswith(DRIFT_HEAD)
    rows = [ln for ln in md.splitlines() if ln.startswith(("| on-mj |", "| alone |"))]
    assert len(rows) == 3
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        scenario, searcher, drift = cells[0], cells[3], cells[-1]
        if scenario == "alone":
            assert drift == "-"
            continue
        steps = [
            s["drift"]
            for t in trials
            if t.result.scenario == "on-mj" and t.result.searcher == searcher
            for s in t.result.drive["step_records"]
        ]
        assert len(steps) >= 4 and all(d > 0 for d in steps)
        assert drift == f"{fmt(1e3 * np.mean(steps))} (max {fmt(1e3 * max(steps))})", (row, steps)
        peak = max(t.result.drive["drift_max"] for t in trials if t.result.searcher == searcher
                   and t.result.scenario == "on-mj")  # fmt: skip
        assert 1e3 * peak == pytest.approx(float(drift.split("max ")[1].rstrip(")")), rel=1e-3)
    drift_png = [p for p in paths.md.parent.rglob("closed-loop-drift*.png")]
    assert len(drift_png) == 1 and drift_png[0].name in md
    # the terminal's drive table (what `hillbench run` prints) has the column too, and the
    # same texts; a table of drives without a plant has none
    lines = format_table([t.result for t in trials]).splitlines()
    assert lines[0].split()[-1] == "mm/step" and "drift:" in lines[-1] + lines[-2]
    for line in lines[2:]:
        if line.startswith("on-mj"):
            assert re.search(r"\d \(max \d[\d.]*\)$", line), line
        elif line.startswith("alone"):
            assert line.endswith(" -"), line
    plain = format_table([t.result for t in trials if t.result.scenario == "alone"])
    assert "drift" not in plain


def build_report_md(drives_run) -> str:
    from harness.report.document import build_report

    tmp, db = drives_run
    with ResultsStore.open(db, create=False) as store:
        return build_report(store, tmp / "rep-nodrift").md.read_text()
