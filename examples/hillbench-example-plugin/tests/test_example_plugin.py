"""The example plugin keeps hillbench's contract, is discovered, and runs in a scenario."""

from __future__ import annotations

from pathlib import Path

from hillbench_example.plugin import ExampleSphere, ExampleWalk

from harness import load_registry
from harness.scenario import load_suite
from harness.suite.run import run_suite
from harness.testing import check_heuristic, check_searcher

SCENARIO = Path(__file__).resolve().parents[1] / "scenario.toml"


def test_searcher_keeps_the_contract():
    check_searcher(ExampleWalk)
    check_searcher(ExampleWalk, {"patience": 1})


def test_heuristic_keeps_the_contract():
    check_heuristic(ExampleSphere)
    check_heuristic(ExampleSphere, {"scale": 2.5}, space={"ndim": 2, "ndiv": 3})


def test_discovered_through_the_entry_point():
    registry = load_registry()
    for kind, name in (("searcher", "example-walk"), ("heuristic", "example-sphere")):
        reg = registry.get(kind, name)
        assert reg.plugin == "example"
        assert reg.distribution == "hillbench-example-plugin"
        assert reg.factory in (ExampleWalk, ExampleSphere)


def test_runs_in_a_scenario(tmp_path):
    registry = load_registry()
    suite = load_suite(SCENARIO, registry, trials=2)
    # as `hillbench run` does: the process pool, exact tables, the store
    done = run_suite(suite, registry, tmp_path / "results.sqlite", executor="process", jobs=2)
    results = done.results
    assert done.ran == len(results) == len(suite.trial_specs()) and not done.failed
    walks = [r for r in results if r.searcher == "example-walk"]
    assert len(walks) == 2 and all(r.error is None for r in walks)
    # the sphere's minimum is a grid point, so a descent reaches it well within the budget
    assert all(r.targets["global"].cycles is not None for r in walks)
