"""The ioh heuristic: ioh's continuous problems cocoex lacks (CEC 2022, CEC 2013), and BBOB."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from helpers import scenario, space, suite, write

from harness.api import Session
from harness.protocols import Rollout
from harness.registry.registry import PluginError, build
from harness.space import ControlSpace
from harness.testing import check_heuristic

ioh = pytest.importorskip("ioh")
from plugins.heuristics.ioh_problems import INSTALL_HINT, IohProblem  # noqa: E402

CEC = ControlSpace(2, 4, -100.0, 100.0)


@pytest.mark.parametrize("problem", [1001, 1004, 1009, "CEC2022Levy"])
def test_cec2022_costs_are_ioh_values(problem):
    h = IohProblem(CEC, np.random.default_rng(0), problem=problem, instance=1)
    x = CEC.values(CEC.sample(np.random.default_rng(1), 20))
    f = ioh.get_problem(h.problem_id, 1, 2, ioh.ProblemClass.REAL)
    assert np.array_equal(h.cost(Rollout(controls=x)), [f(row.tolist()) for row in x])
    assert h.optimum() == f.optimum.y
    assert h.instance()["name"].startswith("CEC2022")


def test_maximisation_problems_are_negated():
    space = ControlSpace(2, 4, -6.0, 6.0)
    h = IohProblem(space, np.random.default_rng(0), problem=1104, instance=1)  # Himmelblau, max
    x = space.values(space.sample(np.random.default_rng(1), 10))
    f = ioh.get_problem(1104, 1, 2, ioh.ProblemClass.REAL)
    assert f.meta_data.optimization_type.name == "MAX"
    assert np.array_equal(h.cost(Rollout(controls=x)), [-f(row.tolist()) for row in x])
    assert h.optimum() == -f.optimum.y
    assert np.all(h.cost(Rollout(controls=x)) >= h.optimum())


def test_bbob_through_ioh_equals_cocoex():
    cocoex = pytest.importorskip("cocoex")
    space = ControlSpace(3, 4, -5.0, 5.0)
    h = IohProblem(space, np.random.default_rng(0), problem=15, instance=7)
    x = space.values(space.sample(np.random.default_rng(1), 30))
    coco = cocoex.BareProblem("bbob", 15, 3, 7)
    assert np.allclose(h.cost(Rollout(controls=x)), coco(x), rtol=1e-12, atol=0)
    assert h.optimum() == coco.best_value()


def test_a_precision_target_without_a_known_optimum_fails_its_trial(registry, tmp_path):
    text = scenario(
        "star", space=space(2, 3), simulator='"identity"',
        heuristic='{ name = "ioh", problem = 30 }', targets="[{ precision = 0.1 }]", budget="50",
        searchers='["random"]',
    )  # fmt: skip
    s = Session(write(tmp_path, suite("i", 1, 1, text)), trials=1)
    with pytest.raises(PluginError, match=r"does not know the optimum of this instance"):
        s.run(s.trial(s.cells[0], "random", 0))


def test_bad_problem_and_missing_extra(registry, monkeypatch):
    with pytest.raises(ValueError, match="problem must be an id of ioh.ProblemClass.REAL"):
        IohProblem(CEC, np.random.default_rng(0), problem=999)
    with pytest.raises(ValueError, match="is not one of ioh's REAL problems"):
        IohProblem(CEC, np.random.default_rng(0), problem="Nope")
    monkeypatch.setitem(sys.modules, "ioh", None)
    with pytest.raises(PluginError) as err:
        build(registry.get("heuristic", "ioh"), CEC, np.random.default_rng(0), None, problem=1001)
    assert INSTALL_HINT in str(err.value)


def test_contract():
    check_heuristic(IohProblem, {"problem": 1004}, name="ioh", space=CEC)
