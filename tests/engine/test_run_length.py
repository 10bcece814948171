"""Exact run lengths (harness/engine/run_length.py) held to simulation wherever both fit.

Grid refinement's run is a fixed order, so its exact run length must equal the simulated one
trial by trial; random search's is drawn from the first-hit law, so the two must agree in
distribution.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from helpers import bowl, bowl_cell, serial_run, suite, write
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from harness import ControlSpace, PluginError, load_registry
from harness.cli import main
from harness.engine.run_length import uses_exact
from harness.engine.trial import run_trial
from harness.scenario import ScenarioError, load_suite
from harness.specs import CellSpec, Component, TrialSpec
from harness.store.database import ResultsStore
from harness.testing import check_searcher
from plugins.heuristics.bowl_cosine import BowlCosine
from plugins.searchers.grid_refinement import GridRefinement
from plugins.searchers.random_search import RandomSearch

REGISTRY = load_registry()
GRIDS = [
    Component("grid-refinement"),
    Component("grid-refinement", {"order": "shuffled", "batch": 7}),
]


def cell(ndim, ndiv, f, targets, budget=10**7, run_length="simulate", **more) -> CellSpec:
    return bowl_cell(
        ndim, ndiv, f=f, targets=targets, budget=budget, suite="s", scenario="c",
        cell={"ndim": ndim, "ndiv": ndiv, "f": f}, run_length=run_length, **more,
    )  # fmt: skip


def both(spec: TrialSpec, tables=None):
    """The trial simulated and computed."""
    exact = dataclasses.replace(spec, cell=dataclasses.replace(spec.cell, run_length="exact"))
    return run_trial(spec, REGISTRY, tables=tables), run_trial(exact, REGISTRY, tables=tables)


def below(trace, threshold):
    return [(c, v) for c, v in trace if v <= threshold]


CELLS = [
    (ndim, ndiv, f)
    for ndim, ndiv, f in itertools.product([1, 2, 3], [0, 1, 2, 3, 5], [1.0, 3.0, 6.0])
    if (2**ndiv + 1) ** ndim <= 40_000
]


@pytest.mark.parametrize("searcher", GRIDS, ids=lambda c: c.label)
@pytest.mark.parametrize(("ndim", "ndiv", "f"), CELLS)
def test_grid_refinement_exact_run_lengths_equal_simulation_trial_by_trial(searcher, ndim, ndiv, f):
    targets = ["global", 0.05, 0.5, 2.0]
    for trial in range(6):
        spec = TrialSpec(cell(ndim, ndiv, f, targets), searcher, trial, 7)
        sim, ex = both(spec)
        assert ex.run_length == "exact" and sim.run_length == "simulated"
        where = (searcher.label, ndim, ndiv, f, trial)
        assert {k: t.cycles for k, t in ex.targets.items()} == {
            k: t.cycles for k, t in sim.targets.items()
        }, where
        assert {k: t.K for k, t in ex.targets.items()} == {k: t.K for k, t in sim.targets.items()}
        assert (ex.cycles, ex.best_cost, ex.distinct, ex.exhausted) == (
            sim.cycles,
            sim.best_cost,
            sim.distinct,
            sim.exhausted,
        ), where
        loosest = max(t.value + t.tol for t in sim.targets.values())
        assert ex.trace == below(sim.trace, loosest), where


def test_grid_refinement_exact_on_a_table_equals_simulation():
    """Tabulated costs (evaluation = "table") give the marked set from the table."""
    from harness.engine.tables import Tables
    from harness.engine.trial import build_parts

    tables = Tables(cache_dir=False)
    c = cell(2, 4, 6.0, ["global", 0.3], evaluation="table")
    assert build_parts(TrialSpec(c, GRIDS[0], 0, 3), REGISTRY, tables).table is not None
    for trial in range(10):
        sim, ex = both(TrialSpec(c, GRIDS[0], trial, 3), tables)
        assert ex.run_length == "exact"
        assert [t.cycles for t in ex.targets.values()] == [t.cycles for t in sim.targets.values()]
        assert ex.best_cost == sim.best_cost


def test_grid_refinement_exact_budget_cuts_like_simulation():
    """A budget below the first hit censors both the same way."""
    for budget in (1, 9, 30, 200):
        spec = TrialSpec(cell(2, 4, 6.0, ["global", 0.5], budget=budget), GRIDS[0], 1, 5)
        sim, ex = both(spec)
        assert [t.cycles for t in ex.targets.values()] == [t.cycles for t in sim.targets.values()]
        assert (ex.cycles, ex.distinct) == (sim.cycles, sim.distinct)


RANDOMS = [Component("random"), Component("random", {"replacement": False})]


@pytest.mark.parametrize("searcher", RANDOMS, ids=lambda c: c.label)
@pytest.mark.parametrize(("ndim", "ndiv", "targets"), [(2, 3, [0.0, 0.5]), (1, 6, [0.0, 0.3])])
def test_random_exact_run_lengths_equal_simulation_in_distribution(searcher, ndim, ndiv, targets):
    """2000 trials each way: a two-sample Kolmogorov-Smirnov test on the cycles to every
    target, and the means within each other's 99% intervals (fixed seeds: deterministic)."""
    sims, exacts = [], []
    for trial in range(2000):
        sim, ex = both(TrialSpec(cell(ndim, ndiv, 6.0, targets), searcher, trial, 11))
        sims.append([t.cycles for t in sim.targets.values()] + [sim.distinct])
        exacts.append([t.cycles for t in ex.targets.values()] + [ex.distinct])
    sims, exacts = np.array(sims, dtype=float), np.array(exacts, dtype=float)
    for j in range(len(targets)):
        a, b = sims[:, j], exacts[:, j]
        assert stats.ks_2samp(a, b).pvalue > 1e-3, (j, a.mean(), b.mean())
        half = 2.58 * np.hypot(a.std() / np.sqrt(len(a)), b.std() / np.sqrt(len(b)))
        assert abs(a.mean() - b.mean()) < half, (j, a.mean(), b.mean(), half)
    # the distinct count (an expectation given the cycles, with replacement) has the same mean
    half = 2.58 * np.hypot(sims[:, -1].std(), exacts[:, -1].std()) / np.sqrt(len(sims))
    assert abs(sims[:, -1].mean() - exacts[:, -1].mean()) < max(half, 0.5)


def test_random_with_replacement_mean_is_n_over_k():
    """The geometric law's mean, n_config / K, on a space far too large to simulate."""
    c = cell(5, 9, 6.0, [0.0], budget=10**15)  # 513**5 = 3.6e13 configurations, K = 1
    cycles = [
        run_trial(TrialSpec(dataclasses.replace(c, run_length="exact"), RANDOMS[0], k, 1), REGISTRY)
        .targets["0"]
        .cycles
        for k in range(400)
    ]
    n = ControlSpace(**c.space).n_config
    assert abs(np.mean(cycles) / n - 1) < 3 / np.sqrt(400), np.mean(cycles) / n


def test_grid_refinement_exact_on_the_papers_largest_cell_is_about_half_the_space():
    """ndim 6, ndiv 6: 7.5e10 configurations; raster refinement meets d (K = 1) where its
    level puts it: over many centres, around half the space."""
    c = dataclasses.replace(cell(6, 6, 6.0, [0.0, 0.05], budget=10**12), run_length="exact")
    n = ControlSpace(**c.space).n_config
    means = [run_trial(TrialSpec(c, GRIDS[0], k, 2), REGISTRY) for k in range(60)]
    assert all(r.run_length == "exact" and r.targets["0"].cycles is not None for r in means)
    ratio = np.mean([r.targets["0"].cycles for r in means]) / n
    assert 0.3 < ratio < 0.8, ratio


@settings(max_examples=60, deadline=None)
@given(
    ndim=st.integers(1, 3),
    ndiv=st.integers(0, 4),
    f=st.sampled_from([1.0, 2.0, 6.0, 12.0]),
    threshold=st.floats(0.0, 3.0),
    seed=st.integers(0, 2**32),
)
def test_bowl_cosine_lists_every_configuration_at_most_a_threshold(ndim, ndiv, f, threshold, seed):
    """Every configuration meeting the threshold, none twice, and any extra only within
    rounding of it (the harness drops those by its own costs)."""
    space = ControlSpace(ndim=ndim, ndiv=ndiv, low=0.0, high=1.0)
    h = BowlCosine(space, np.random.default_rng(seed), f=f)
    rows = h.configurations_at_most(threshold, 10**6)
    every = np.array(list(itertools.product(range(space.n_per_dim), repeat=ndim)))
    from harness.protocols import Rollout

    costs = h.cost(Rollout(controls=space.values(every)))
    want = {tuple(r) for r in every[costs <= threshold].tolist()}
    got = [tuple(r) for r in rows.tolist()]
    assert len(set(got)) == len(got)
    assert want <= set(got)
    extra = np.array([r for r in got if r not in want]).reshape(-1, ndim)
    assert (h.cost(Rollout(controls=space.values(extra))) <= threshold + 1e-6).all()
    assert len(want) == h.count_at_most(threshold)


def test_bowl_cosine_refuses_to_list_past_the_limit():
    space = ControlSpace(ndim=3, ndiv=4, low=0.0, high=1.0)
    h = BowlCosine(space, np.random.default_rng(0), f=1.0)
    assert h.configurations_at_most(100.0, 1000) is None  # all 4913
    assert len(h.configurations_at_most(100.0, 5000)) == 4913


def test_who_gets_exact_run_lengths():
    big = dataclasses.replace(cell(3, 4, 6.0, [0.0]), run_length="auto", exact_above=1000)
    space = ControlSpace(**big.space)
    grid = GRIDS[0]
    spec = TrialSpec(big, grid, 0, 1)
    from harness.engine.trial import build_parts

    parts = build_parts(spec, REGISTRY)
    assert uses_exact(big, parts.searcher, space.n_config)  # 4913 > 1000
    assert not uses_exact(big, parts.searcher, 1000)
    assert not uses_exact(dataclasses.replace(big, run_length="simulate"), parts.searcher, 10**9)
    rr = build_parts(TrialSpec(big, Component("rrhc"), 0, 1), REGISTRY).searcher
    assert not uses_exact(big, rr, 10**9)  # rrhc has no closed form: always simulated


SCEN = suite(
    "rl",
    3,
    1,
    bowl(
        ndim=3,
        ndiv=3,
        targets="[0.0, 0.05]",
        budget="{ cycles = 1_000_000_000, per_config = 20 }",
        searchers='["rrhc", "grid-refinement", "random"]',
        run_length="{ exact_above = 100 }",
    ),
)


def test_a_stored_run_says_how_each_result_was_obtained(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    assert main(serial_run(write(tmp_path, SCEN), db, "--quiet")) == 0
    with ResultsStore.open(db, create=False) as store:
        got = {(t.result.searcher, t.result.run_length) for t in store.load()}
    assert got == {("rrhc", "simulated"), ("grid-refinement", "exact"), ("random", "exact")}
    assert main(["export", "--db", str(db), "--format", "jsonl", "--file", "-"]) == 0
    out = capsys.readouterr().out
    assert out.count('"run_length":"exact"') + out.count('"run_length": "exact"') == 6


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ('"fast"', 'run_length: got \'fast\'; use "simulate", "exact" or { exact_above = N }'),
        ("{ above = 3 }", "run_length: a table takes exactly one key, exact_above"),
        ("{ exact_above = -1 }", "run_length: exact_above must be an integer >= 0, got -1"),
    ],
)
def test_a_wrong_run_length_is_one_line_naming_the_file_and_line(tmp_path, value, message):
    path = write(tmp_path, suite("x", 1, 1, bowl(run_length=value)))
    with pytest.raises(ScenarioError) as err:
        load_suite(path, REGISTRY)
    line = next(n for n, t in enumerate(path.read_text().splitlines(), 1) if "run_length" in t)
    assert str(err.value).startswith(f"{path}:{line}: {message}"), str(err.value)
    assert "\n" not in str(err.value)


def test_an_exact_run_length_needs_stop_at_the_targets(tmp_path):
    path = write(tmp_path, suite("x", 1, 1, bowl(run_length='"exact"', stop='"budget"')))
    with pytest.raises(ScenarioError, match='needs stop = "targets"'):
        load_suite(path, REGISTRY)


class _LateGrid(GridRefinement):
    """A third party's closed form, off by one cycle."""

    def exact_visits(self, marked, stop_rows, budget):
        run = super().exact_visits(marked, stop_rows, budget)
        return dataclasses.replace(run, cycles=run.cycles + 1, end=run.end + 1)


class _HastyRandom(RandomSearch):
    """A third party's first-hit law with the wrong rate: p = 2K / n."""

    def exact_visits(self, marked, stop_rows, budget):
        run = super().exact_visits(marked, stop_rows, budget)
        return dataclasses.replace(run, cycles=(run.cycles + 1) // 2, end=(run.end + 1) // 2)


def test_the_contract_kit_holds_an_exact_run_length_to_simulation():
    space = {"ndim": 2, "ndiv": 2, "low": 0.0, "high": 1.0}
    check_searcher(GridRefinement, spaces=[space])
    check_searcher(RandomSearch, spaces=[space])
    with pytest.raises(AssertionError, match="exact visits"):
        check_searcher(_LateGrid, spaces=[space])
    with pytest.raises(AssertionError, match="differ in distribution"):
        check_searcher(_HastyRandom, spaces=[space])


def test_random_exact_on_a_huge_space_censors_cleanly_or_says_it_cannot():
    """A mean gap of 1.1e15 cycles against a budget of 1e12: censored, no int64 overflow;
    past 2**52 configurations per target the int64 law is refused in one line."""
    c = cell(5, 10, 6.0, [0.0], budget=10**12, run_length="exact")  # 1025**5 = 1.1e15
    for k in range(3):
        r = run_trial(TrialSpec(c, RANDOMS[0], k, 1), REGISTRY)
        assert r.run_length == "exact" and r.targets["0"].cycles is None
        assert r.cycles == 10**12 and r.error is None
    huge = cell(6, 10, 6.0, [0.0], budget=10**12, run_length="exact")  # 1.2e18
    with pytest.raises(PluginError, match=r"n_config / K = 1.16e\+18 is over 2\*\*52"):
        run_trial(TrialSpec(huge, RANDOMS[0], 0, 1), REGISTRY)


def test_no_exact_run_length_for_a_budget_run_even_through_the_api():
    c = cell(2, 3, 6.0, [0.0, 0.5], budget=500, run_length="exact", stop="budget")
    r = run_trial(TrialSpec(c, GRIDS[0], 0, 1), REGISTRY)
    assert r.run_length == "simulated" and r.cycles == 81 and r.exhausted


def test_a_trials_identity_says_whether_it_is_computed():
    """rrhc's identity ignores run_length (always simulated); grid refinement's changes only
    where its run length is computed."""
    base = cell(2, 3, 6.0, [0.0])  # 81 configurations
    ident = {}
    for mode, above in (
        ("simulate", 0),
        ("auto", 1000),
        ("auto", 2000),
        ("auto", 10),
        ("exact", 0),
    ):
        c = dataclasses.replace(base, run_length=mode, exact_above=above)
        for s in (Component("rrhc"), GRIDS[0]):
            ident[(mode, above, s.name)] = REGISTRY.trial_identity(TrialSpec(c, s, 0, 1))
    rrhc = {v for k, v in ident.items() if k[2] == "rrhc"}
    assert len(rrhc) == 1
    grid = {k[:2]: v for k, v in ident.items() if k[2] == "grid-refinement"}
    assert grid[("simulate", 0)] == grid[("auto", 1000)] == grid[("auto", 2000)]
    assert grid[("auto", 10)] == grid[("exact", 0)] != grid[("simulate", 0)]


def test_a_target_nothing_meets_runs_an_exact_trial_to_its_budget():
    c = cell(2, 3, 6.0, [-1.0, 0.5], budget=5000, run_length="exact")
    for searcher, end in ((GRIDS[0], 81), (RANDOMS[0], 5000)):
        sim, ex = both(TrialSpec(c, searcher, 0, 1))
        assert ex.run_length == "exact" and ex.targets["-1"].cycles is None
        assert ex.cycles == sim.cycles == end
        assert ex.targets["0.5"].cycles is not None


def test_a_grid_searcher_serves_one_run():
    space = ControlSpace(ndim=2, ndiv=2)
    g = GridRefinement(space, np.random.default_rng(0))
    g.exact_visits(space.unflat(np.arange(3)), 1, 100)
    with pytest.raises(RuntimeError):
        g.ask()
    with pytest.raises(RuntimeError):
        g.exact_visits(space.unflat(np.arange(3)), 1, 100)
