"""Plan on one model, drive another: ``closed_loop.plant`` (harness/engine/drive.py)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from helpers import TESTS, drive, suite, write

from harness.engine.drive import ClosedLoopError, parse_closed_loop, run_drive
from harness.scenario import ScenarioError, load_suite
from harness.space import ControlSpace
from harness.store.database import ResultsStore
from plugins.heuristics.path_clearance import PathClearance
from plugins.simulators.diff_drive import DiffDrive

DATA = TESTS / "data"


def _suite(tmp_path: Path, registry, plant: str = "", name: str = "s.toml"):
    """The suite tests/data/closed_loop_before_plants.json was recorded from, with the code of
    the commit before plants existed (2eb5b74); ``plant`` (TOML text) joins its closed loop."""
    text = suite(
        "golden", 2, 5,
        drive(cycles_per_step=40, max_steps=12, length=3.5, plant=plant or None,
              searchers='[{ name = "rrhc", warm_start = true }, "random"]'),
    )  # fmt: skip
    return load_suite(write(tmp_path, text, name), registry)


def _record(spec, r) -> dict:
    """What tests/data/closed_loop_before_plants.json holds of a drive (no wall times)."""
    d = {k: v for k, v in r.drive.items() if k not in ("wall_s_per_step", "table_s")}
    d["step_records"] = [
        {k: v for k, v in s.items() if k not in ("wall_s", "table_s")} for s in d["step_records"]
    ]
    return {
        "drive": d,
        "best_cost": r.best_cost,
        "cycles": r.cycles,
        "distinct": r.distinct,
        "targets": {k: [t.value, t.cycles] for k, t in r.targets.items()},
    }


def _drives(suite, registry) -> dict[str, dict]:
    return {
        f"{s.searcher.label}/{s.trial}": _record(s, run_drive(s, registry))
        for s in suite.trial_specs()
    }


def test_without_a_plant_drives_are_recorded_exactly_as_before_plants_existed(tmp_path, registry):
    before = json.loads((DATA / "closed_loop_before_plants.json").read_text())
    now = json.loads(json.dumps(_drives(_suite(tmp_path, registry), registry)))
    assert now == before  # every number, every key: no plant, drift or new field
    cell = next(iter(_suite(tmp_path, registry).trial_specs())).cell
    assert cell.closed_loop == {"cycles_per_step": 40, "execute_segments": 1, "max_steps": 12}


def test_the_planning_model_as_its_own_plant_drives_the_same_with_zero_drift(tmp_path, registry):
    plain = _drives(_suite(tmp_path, registry), registry)
    self_plant = _drives(_suite(tmp_path, registry, '"diff-drive"', "p.toml"), registry)
    for key, rec in self_plant.items():
        d = rec["drive"]
        assert d["plant"] == "diff-drive" and d["drift_max"] == 0.0, key
        assert all(s["drift"] == 0.0 for s in d["step_records"])
        for s in d["step_records"]:
            del s["drift"], s["plan_end"]
        del d["plant"], d["drift_mean"], d["drift_max"]
        d["closed_loop"].pop("plant")
        assert rec == plain[key], key


def test_a_mujoco_plant_drifts_from_the_plan_and_regret_stays_the_planning_models(
    tmp_path, registry
):
    pytest.importorskip("mujoco")
    suite = _suite(tmp_path, registry, '"mujoco-drive"')
    spec = next(s for s in suite.trial_specs() if s.searcher.name == "random")
    r = run_drive(spec, registry)
    d = r.drive
    steps = d["step_records"]
    assert d["plant"] == "mujoco-drive" and len(steps) >= 3
    space = ControlSpace(**spec.cell.space)
    from harness.engine.drive import _world

    world = _world(spec, registry, spec.rngs()[0])
    heuristic = PathClearance(space, None, world)
    for a, b in zip(steps, steps[1:], strict=False):
        assert b["pose"] == a["end_pose"]  # the next step plans from where the plant got
    for s in steps:
        sim = DiffDrive(space, world)
        sim.start = tuple(s["pose"])
        table = heuristic.tabulate(space, sim)  # the planning model's landscape at the pose
        assert s["optimum"] == table.min()
        assert s["best_cost"] == table[space.flat(np.array(s["plan"]))]
        planned = sim.advance(np.array(s["control"]), 1).positions[0, -1]
        assert s["plan_end"] == pytest.approx(planned.tolist(), abs=1e-12)
        assert s["drift"] == pytest.approx(
            float(np.hypot(*(np.array(s["end_pose"][:2]) - planned)))
        )
    drifts = [s["drift"] for s in steps]
    # the two models part by millimetres a 0.3 m segment (tests/builtins/test_mujoco_drive.py bounds it)
    assert d["drift_mean"] == pytest.approx(np.mean(drifts))
    assert 1e-4 < d["drift_mean"] < 0.03
    assert d["drift_max"] == max(drifts)


def test_plant_drives_survive_the_store_and_old_stores_still_open(tmp_path, registry):
    pytest.importorskip("mujoco")
    suite = _suite(tmp_path, registry, '"mujoco-drive"')
    spec = next(iter(suite.trial_specs()))
    r = run_drive(spec, registry)
    ident = registry.trial_identity(spec)
    db = tmp_path / "r.sqlite"
    with ResultsStore.open(db) as store:
        store.put([(ident, spec, r)])
    with ResultsStore.open(db, create=False) as store:
        (t,) = store.load()
    got = t.result.drive
    assert got["plant"] == "mujoco-drive"
    assert got["drift_mean"] == r.drive["drift_mean"] and got["drift_max"] == r.drive["drift_max"]
    assert [s["drift"] for s in got["step_records"]] == [
        s["drift"] for s in r.drive["step_records"]
    ]
    assert [s["plan_end"] for s in got["step_records"]] == [
        s["plan_end"] for s in r.drive["step_records"]
    ]
    # a store from before plants: no plant tables; it opens, its drives load without drift
    con = sqlite3.connect(db)
    con.execute("DROP TABLE drive_plants")
    con.execute("DROP TABLE drive_plant_steps")
    con.commit()
    con.close()
    with ResultsStore.open(db, create=False) as store:
        (t,) = store.load()
    assert "plant" not in t.result.drive and t.result.drive["steps"] == r.drive["steps"]
    with ResultsStore.open(db) as store:  # opened for writing: it gains the tables
        assert len(store.load()) == 1
    con = sqlite3.connect(db)
    names = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    con.close()
    assert {"drive_plants", "drive_plant_steps"} <= names


def test_the_plant_is_in_the_identity_and_its_code_too(tmp_path, registry):
    plain = next(iter(_suite(tmp_path, registry).trial_specs()))
    other = next(iter(_suite(tmp_path, registry, '"diff-drive"', "p.toml").trial_specs()))
    assert registry.trial_identity(plain) != registry.trial_identity(other)
    assert "plant" not in registry.trial_code(plain)
    assert registry.trial_code(other)["plant"] == registry.fingerprint("simulator", "diff-drive")


@pytest.mark.parametrize(
    "plant, fragment",
    [
        ('"nope"', "closed_loop.plant: unknown simulator 'nope'"),
        ("3", "closed_loop.plant: must be a simulator name or a table with its name"),
        ('{ name = "diff-drive", spacing = -1.0 }', "closed_loop.plant: simulator 'diff-drive'"),
        (
            '{ name = "diff-drive", wobble = 1 }',
            "closed_loop.plant: simulator 'diff-drive' has no option 'wobble'",
        ),
    ],
)
def test_a_bad_plant_is_refused_with_the_file_and_the_key(tmp_path, registry, plant, fragment):
    with pytest.raises(ScenarioError) as err:
        _suite(tmp_path, registry, plant)
    text = str(err.value)
    assert "s.toml:" in text and fragment in text, text
    assert "\n" not in text.strip()


def test_parse_closed_loop_round_trips_the_plant():
    loop = parse_closed_loop({"cycles_per_step": 5, "plant": {"name": "x", "a": 1}}, 4)
    assert loop.plant == {"name": "x", "a": 1} and loop.plant_options == {"a": 1}
    assert parse_closed_loop(loop.describe(), 4) == loop
    with pytest.raises(ClosedLoopError):
        parse_closed_loop({"cycles_per_step": 5, "plant": {"a": 1}}, 4)
