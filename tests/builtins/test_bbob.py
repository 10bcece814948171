"""The bbob heuristic (COCO's functions through cocoex) and targets ``{ precision = p }``."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from helpers import scenario, space, suite, write

from harness.api import Session
from harness.protocols import Rollout
from harness.registry.registry import PluginError, build
from harness.scenario import ScenarioError, load_suite
from harness.space import ControlSpace
from harness.specs import Target
from harness.testing import check_heuristic

cocoex = pytest.importorskip("cocoex")
from plugins.heuristics.bbob import INSTALL_HINT, Bbob, group_of  # noqa: E402

SPACE = ControlSpace(3, 4, -5.0, 5.0)


def _scenario(heuristic: str = '{ name = "bbob", function = 8 }', targets: str = "", **kw) -> str:
    return scenario(
        "b", space=space(2, 4, -5.0, 5.0), simulator='"identity"', heuristic=heuristic,
        targets=targets or '[{ precision = 10 }, { precision = 1 }, "global"]', budget="200",
        searchers='["rrhc", "random"]', **kw,
    )  # fmt: skip


@pytest.mark.parametrize("function", [1, 2, 8, 15, 21, 24])
def test_costs_are_cocoex_values_row_by_row(function):
    h = Bbob(SPACE, np.random.default_rng(3), function=function)
    batch = SPACE.sample(np.random.default_rng(4), 50)
    x = SPACE.values(batch)
    problem = cocoex.BareProblem("bbob", function, 3, h.coco_instance)
    expected = np.array([problem(row) for row in x])
    got = h.cost(Rollout(controls=x))
    assert got.dtype == np.float64 and got.shape == (50,)
    assert np.array_equal(got, expected)  # the vectorised call is the row loop, to the bit
    assert h.optimum() == problem.best_value()
    assert np.all(got >= h.optimum())


def test_the_suite_and_observer_problem_agree_with_the_bare_one():
    """cocoex's Suite problem (what COCO's experiments call) gives the same values."""
    h = Bbob(SPACE, np.random.default_rng(0), function=3, instance=5)
    x = SPACE.values(SPACE.sample(np.random.default_rng(1), 8))
    s = cocoex.Suite("bbob", "", "dimensions:3 function_indices:3 instance_indices:5")
    problem = s[0]
    assert np.array_equal(h.cost(Rollout(controls=x)), [problem(row) for row in x])
    assert h.instance() == {
        "suite": "bbob",
        "function": 3,
        "coco_instance": 5,
        "f_opt": h.optimum(),
    }


def test_the_instance_is_drawn_from_the_heuristic_stream_and_shared_by_a_trial(registry, tmp_path):
    path = write(tmp_path, suite("b", 4, 11, _scenario()))
    s = Session(path, trials=4)
    cell = s.cells[0]
    per_trial = []
    for index in range(4):
        seen = {
            s.build(s.trial(cell, name, index)).heuristic.coco_instance
            for name in ("rrhc", "random")
        }
        assert len(seen) == 1  # every searcher of a trial meets one COCO instance
        per_trial.append(seen.pop())
    assert len(set(per_trial)) == 4  # and the trials differ
    again = Session(path, trials=4)
    assert per_trial == [
        again.build(again.trial(again.cells[0], "rrhc", i)).heuristic.coco_instance
        for i in range(4)
    ]


def test_precision_targets_resolve_above_f_opt_and_global_uses_the_table(registry, tmp_path):
    s = Session(write(tmp_path, suite("b", 2, 11, _scenario())), trials=2)
    result = s.run(s.trial(s.cells[0], "random", 0))
    f_opt = result.instance["f_opt"]
    assert result.targets["f_opt+10"].value == f_opt + 10
    assert result.targets["f_opt+1"].value == f_opt + 1
    parts = s.build(s.trial(s.cells[0], "random", 0))
    assert parts.table is not None  # n_config 289: "global" is the table's minimum
    every = parts.space.unflat(np.arange(parts.space.n_config))
    costs = parts.heuristic.cost(Rollout(controls=parts.space.values(every)))
    assert result.targets["global"].value == costs.min()
    for label, t in result.targets.items():
        assert int(np.count_nonzero(costs <= t.value + t.tol)) == t.K, label
        if t.cycles is not None:  # reached at the first cycle whose best cost meets it
            first = next(c for c, v in result.trace if v <= t.value + t.tol)
            assert t.cycles == first


def test_target_spelling_and_labels():
    t = Target.above_optimum(1e-2)
    assert t.label == "f_opt+0.01" and t.precision == 0.01
    assert Target(0.05).precision is None and Target("global").precision is None


@pytest.mark.parametrize(
    ("heuristic", "targets", "message"),
    [
        (
            '{ name = "bowl-cosine", f = 6 }',
            "[{ precision = 1 }]",
            r"s.toml:\d+: targets: \{ precision = p \} is measured from the heuristic's "
            r"optimum\(\), which heuristic 'bowl-cosine' does not have",
        ),
        (
            None,
            "[{ precision = 0 }]",
            r"s.toml:\d+: targets: precision must be a number > 0, got 0",
        ),
        (None, '[{ precision = "x" }]', r"precision must be a number > 0, got 'x'"),
        (None, "[{ precison = 1 }]", r"is not a number, \"global\" or \{ precision = p \}"),
        ('{ name = "bbob", function = 25 }', None, r"function must be a BBOB function id 1..24"),
        ('{ name = "bbob", function = 3, instance = 0 }', None, r"COCO instance id >= 1"),
    ],
)
def test_bad_input_is_one_line_naming_file_and_key(registry, tmp_path, heuristic, targets, message):
    text = _scenario(heuristic or '{ name = "bbob", function = 8 }', targets or "")
    if heuristic and "bowl" in heuristic:
        text = text.replace("low = -5.0, high = 5.0", "low = 0.0, high = 1.0")
    path = write(tmp_path, suite("b", 2, 1, text), "s.toml")
    with pytest.raises(ScenarioError, match=message) as err:
        load_suite(path, registry)
    assert "\n" not in str(err.value)


def test_ndim_1_is_refused():
    with pytest.raises(ValueError, match="from ndim = 2 on"):
        Bbob(ControlSpace(1, 3, -5.0, 5.0), np.random.default_rng(0), function=1)


def test_without_the_extra_the_error_names_it(registry, monkeypatch):
    monkeypatch.setitem(sys.modules, "cocoex", None)  # import cocoex now raises ImportError
    with pytest.raises(PluginError) as err:
        build(registry.get("heuristic", "bbob"), SPACE, np.random.default_rng(0), None, function=1)
    assert INSTALL_HINT in str(err.value)
    assert "pip install 'hillbench[bbob]'" in INSTALL_HINT


@pytest.mark.parametrize("function", [1, 10, 16, 23])
def test_contract(function):
    check_heuristic(Bbob, {"function": function}, name="bbob", space=SPACE)


def test_groups():
    assert [group_of(f) for f in (1, 5, 6, 9, 10, 14, 15, 19, 20, 24)] == [
        "separable",
        "separable",
        "moderate",
        "moderate",
        "ill-conditioned",
        "ill-conditioned",
        "multimodal",
        "multimodal",
        "weakly structured",
        "weakly structured",
    ]
