from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from harness.scenario import ScenarioError, load_suite
from harness.specs import Component

GOOD = """\
[suite]
name = "paper-systematic"
trials = 3
seed = 2013

[[scenario]]
name = "dimensionality"
space = { ndim = 3, ndiv = 6, low = 0.0, high = 1.0 }
simulator = "identity"
heuristic = { name = "bowl-cosine", f = 6 }
targets = [0.0, 0.05]
budget = 20_000_000
searchers = ["rrhc", "grid-refinement", { name = "random", replacement = true }]
sweep = { "space.ndim" = [1, 2, 3, 4, 5, 6] }
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_the_issue_example_expands_into_cells(tmp_path, registry):
    suite = load_suite(write(tmp_path, GOOD), registry)
    assert suite.name == "paper-systematic" and suite.seed == 2013
    assert [c.space["ndim"] for c, _, _ in suite.cells] == [1, 2, 3, 4, 5, 6]
    cell, searchers, trials = suite.cells[0]
    assert cell.cell == {"space.ndim": 1} and trials == 3
    assert searchers[2] == Component("random", {"replacement": True})
    assert len(suite.trial_specs()) == 6 * 3 * 3


def test_sweep_product_and_short_component_form(tmp_path, registry):
    text = GOOD.replace(
        'heuristic = { name = "bowl-cosine", f = 6 }', 'heuristic = "bowl-cosine"'
    ).replace(
        'sweep = { "space.ndim" = [1, 2, 3, 4, 5, 6] }',
        'sweep = { "space.ndim" = [2, 3], "heuristic.f" = [1, 12] }',
    )
    suite = load_suite(write(tmp_path, text), registry)
    combos = [(c.space["ndim"], c.heuristic.options["f"]) for c, _, _ in suite.cells]
    assert combos == [(2, 1), (2, 12), (3, 1), (3, 12)]
    assert suite.cells[0][0].heuristic.name == "bowl-cosine"


def test_budget_per_config_caps(tmp_path, registry):
    text = GOOD.replace("budget = 20_000_000", "budget = { cycles = 1000, per_config = 2 }")
    suite = load_suite(write(tmp_path, text), registry)
    assert [c.budget for c, _, _ in suite.cells][:3] == [130, 1000, 1000]  # 2 * 65, then capped


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            '"rrhc", "grid',
            '"rrch", "grid',
            r"s.toml:13: searchers: unknown searcher 'rrch'; available: .*grid-refinement.*random.*rrhc",
        ),
        (
            "replacement = true",
            "replace = true",
            r"s.toml:13: searchers: searcher 'random' has no option 'replace'; accepted: replacement, batch",
        ),
        (
            "f = 6 }",
            "f = 6, g = 1 }",
            r"s.toml:10: heuristic: heuristic 'bowl-cosine' has no option 'g'; accepted: f, d",
        ),
        (
            'simulator = "identity"',
            'simulator = "identiti"',
            r"s.toml:9: simulator: unknown simulator 'identiti'; available: ",
        ),
        ("budget = 20_000_000", "budget = -5", r"s.toml:12: budget: must be an integer >= 1"),
        (
            "targets = [0.0, 0.05]",
            'targets = ["best"]',
            r"s.toml:11: targets: 'best' is not a number, \"global\" or \{ precision = p \}",
        ),
        (
            "ndiv = 6,",
            "ndiv = 6, ndvi = 2,",
            r"s.toml:\d+: space.ndvi: unknown space key; accepted: high, low, ndim, ndiv",
        ),
        (
            '"space.ndim" = [1, 2, 3, 4, 5, 6]',
            '"space.ndim" = []',
            r"s.toml:14: space.ndim: a sweep value must be a non-empty list",
        ),
        ("seed = 2013", "seed = -1", r"s.toml:4: seed: must be an integer >= 0"),
        (
            'name = "dimensionality"',
            'name = "dimensionality"\nbugdet = 3',
            r"s.toml:\d+: bugdet: unknown scenario key; accepted: name, ",
        ),
        (
            '"space.ndim" = [1, 2, 3, 4, 5, 6]',
            '"space.ndim" = [0]',
            r"s.toml:14: space: ndim must be an integer >= 1, got 0 \(in the cell space.ndim=0\)",
        ),
    ],
)
def test_mistakes_name_file_line_key_and_fix(tmp_path, registry, old, new, message):
    with pytest.raises(ScenarioError, match=message):
        load_suite(_good_but(tmp_path, old, new), registry)


def _good_but(tmp_path, old: str, new: str):
    """GOOD with ``old`` (which it holds) replaced by ``new``, written to s.toml."""
    assert old in GOOD
    return write(tmp_path, GOOD.replace(old, new))


def test_invalid_toml_and_missing_file(tmp_path, registry):
    with pytest.raises(ScenarioError, match="s.toml: not valid TOML"):
        load_suite(write(tmp_path, "[suite\n"), registry)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_suite(tmp_path / "nope.toml", registry)


def test_second_scenario_errors_point_into_it(tmp_path, registry):
    second = (
        GOOD.split("[[scenario]]")[1].replace('"dimensionality"', '"b"').replace("rrhc", "nope")
    )
    path = write(tmp_path, GOOD + "\n[[scenario]]" + second)
    with pytest.raises(ScenarioError, match=r"s.toml:23: searchers: unknown searcher 'nope'"):
        load_suite(path, registry)


SHIPPED = sorted((Path(__file__).parents[1] / "scenarios").glob("*.toml"))


def test_the_scenarios_are_there():
    assert {f.name for f in SHIPPED} >= {"quick.toml", "paper-systematic.toml"}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_scenarios_validate(path, registry):
    """Every shipped file loads with the built-in plugins, and no error is excused: a
    misspelt searcher fails here (a part whose optional dependency is missing still loads)."""
    suite = load_suite(path, registry)
    assert suite.cells and suite.trial_specs()


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            '"space.ndim" = [1',
            '"spcae.ndim" = [1',
            r"s.toml:14: spcae.ndim: unknown sweep key; 'spcae' is not a scenario key",
        ),
        (
            '"space.ndim" = [1',
            '"space.ndimm" = [1',
            r"s.toml:14: space.ndimm: unknown sweep key; sweep space.<key> with",
        ),
        (
            '"space.ndim" = [1, 2, 3, 4, 5, 6]',
            '"searchers" = [["rrhc"]]',
            r"s.toml:14: searchers: unknown sweep key; 'searchers' cannot be swept",
        ),
        (
            '{ name = "random", replacement = true }',
            '{ name = "random", replacement = "no" }',
            r"s.toml:13: searchers: searcher 'random' .*replacement must be true or false, got 'no' \(in the cell space.ndim=1\)",
        ),
        (
            "f = 6 }",
            'f = 6, d = "cont" }',
            r"s.toml:10: heuristic: heuristic 'bowl-cosine' .*d must be 'grid' or 'continuous'",
        ),
        ("seed = 2013", "seed = true", r"s.toml:4: seed: must be an integer >= 0, got True"),
        ("targets = [0.0, 0.05]", "targets = [nan]", r"s.toml:11: targets: nan is not a number"),
        ("[suite]", "suite = 3\n[other]", r"s.toml:\d+: unknown top-level key 'other'"),
        ("targets = [0.0, 0.05]", "targets = [1234567, 1234568]", None),
        ("budget = 20_000_000", "budget = { cycles = 5, per_config = 1e-300 }", None),
        (
            "ndim = 3, ndiv = 6, low = 0.0",
            "ndim = 3, ndiv = 6, low = [0.0, 0.5]",
            r"s.toml:14: space: low has 2 values but ndim is 1: give one number or one per dimension \(in the cell space.ndim=1\)",
        ),
    ],
)
def test_more_mistakes(tmp_path, registry, old, new, message):
    path = _good_but(tmp_path, old, new)
    if message is None:  # accepted: distinct labels, exact budget arithmetic on huge spaces
        suite = load_suite(path, registry)
        cell = suite.cells[-1][0]
        assert len({t.label for t in cell.targets}) == len(cell.targets)
        assert cell.budget >= 1
        return
    with pytest.raises(ScenarioError, match=message):
        load_suite(path, registry)


def test_suite_and_scenario_of_the_wrong_type(tmp_path, registry):
    with pytest.raises(ScenarioError, match="s.toml:1: suite: must be a table"):
        load_suite(
            write(tmp_path, "suite = 3\n[[scenario]]\n" + GOOD.split("[[scenario]]")[1]), registry
        )
    with pytest.raises(ScenarioError, match=r"no \[\[scenario\]\] tables"):
        load_suite(write(tmp_path, "scenario = [1, 2]\n"), registry)


def test_huge_space_budget_is_exact(tmp_path, registry):
    text = GOOD.replace(
        "budget = 20_000_000", "budget = { cycles = 1000, per_config = 0.5 }"
    ).replace('"space.ndim" = [1, 2, 3, 4, 5, 6]', '"space.ndim" = [200]')
    suite = load_suite(
        write(tmp_path, text.replace('"rrhc", "grid-refinement", ', '"rrhc", ')), registry
    )
    assert suite.cells[0][0].budget == 1000
