from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import bowl, suite

from harness import Rollout
from harness.api import Session
from harness.suite.run import run_suite

QUICK = Path(__file__).parents[1] / "scenarios" / "quick.toml"


TABLED = suite(
    "api",
    2,
    11,
    bowl(
        "tabled",
        f=3,
        targets='["global", 0.05]',
        budget=300,
        evaluation='"table"',
        sweep='{ "space.ndim" = [2, 3] }',
    ),
    bowl("direct", ndim=3, ndiv=4, f=4, budget=2000, searchers='["rrhc", "grid-refinement"]'),
)


def _measured(r):
    """Everything a trial measured except its wall time."""
    targets = {k: (t.value, t.cycles, t.K) for k, t in r.targets.items()}
    return (r.cycles, r.distinct, r.best_cost, r.trace, targets, r.instance, r.error)


def test_notebook_api_matches_the_runner(tmp_path):
    """Session.run gives the very numbers the suite runner stores for the same trial, with an
    exact table and a "global" target (the table path) and without (direct evaluation)."""
    path = tmp_path / "api.toml"
    path.write_text(TABLED)
    s = Session(path)
    done = run_suite(s.suite, s.registry, tmp_path / "results.sqlite", executor="serial")
    stored = {(r.scenario, r.cell.get("space.ndim"), r.searcher, r.trial): r for r in done.results}
    assert len(stored) == len(s.suite.trial_specs()) and not done.failed
    for spec in s.suite.trial_specs():
        key = (spec.cell.scenario, spec.cell.cell.get("space.ndim"), spec.searcher.name)
        assert _measured(s.run(spec)) == _measured(stored[(*key, spec.trial)]), key


def test_notebook_api_builds_and_evaluates():
    s = Session(QUICK, trials=2)
    cell = s.cell("bowl-cosine", **{"space.ndim": 2})
    trial = s.trial(cell, "rrhc", index=1)
    parts = s.build(trial)
    batch = parts.space.sample(np.random.default_rng(0), 8)
    costs, _ = s.evaluate(parts, batch)
    np.testing.assert_array_equal(
        costs, parts.heuristic.cost(Rollout(controls=parts.space.values(batch)))
    )
    assert s.run(trial).instance == {"d_index": parts.heuristic.d_index.tolist()}
    assert s.world(cell, 1) is None  # Eq. 1 has no world


def test_cell_lookup_explains_misses():
    s = Session(QUICK, trials=1)
    with pytest.raises(KeyError, match="0 cells match"):
        s.cell("bowl-cosine", **{"space.ndim": 99})


def test_a_run_that_fails_before_its_first_trial_is_not_left_running(tmp_path):
    """A closed pipe or Ctrl-C while the header prints (on_start) ends the run in the store."""
    import sqlite3

    path = tmp_path / "api.toml"
    path.write_text(TABLED)
    s = Session(path)
    db = tmp_path / "results.sqlite"

    def broken_pipe(plan, ex):
        raise BrokenPipeError

    with pytest.raises(BrokenPipeError):
        run_suite(s.suite, s.registry, db, executor="serial", on_start=broken_pipe)
    con = sqlite3.connect(db)
    assert con.execute("SELECT status FROM runs").fetchall() == [("error",)]
    con.close()
