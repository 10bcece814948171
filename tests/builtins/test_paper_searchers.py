"""Property tests of the paper's three searchers (rrhc, grid-refinement, random), issue #2."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from helpers import ask_tell
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import ControlSpace, load_registry
from harness.engine.trial import run_trial
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.testing import Landscape, space_strategy

REGISTRY = load_registry(["fake_plugins"])
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def make(name, space, seed, **options):
    return REGISTRY.get("searcher", name).factory(space, np.random.default_rng(seed), **options)


def drive(searcher, cost, cycles):
    return ask_tell(searcher, cost, cycles, empty_round=False)


VARIANTS = [
    ("rrhc", {}),
    ("rrhc", {"neighbourhood": "full"}),
    ("rrhc", {"memory": True}),
    ("grid-refinement", {}),
    ("grid-refinement", {"order": "shuffled", "batch": 7}),
    ("random", {}),
    ("random", {"replacement": False, "batch": 5}),
]


@pytest.mark.parametrize(("name", "options"), VARIANTS, ids=str)
@SETTINGS
@given(space=space_strategy(max_ndim=4, max_ndiv=4, max_configs=5000), seed=st.integers(0, 2**20))
def test_candidates_always_inside_the_space(name, options, space, seed):
    rounds = drive(make(name, space, seed, **options), Landscape(space, "random", seed), 300)
    assert rounds
    for batch, _, _ in rounds:
        assert batch.dtype == np.int64 and batch.shape[1] == space.ndim
        assert space.contains(batch).all()


def expected_grid_order(space: ControlSpace) -> list[tuple[int, ...]]:
    """DESIGN.md: levels 1..ndiv, each the grid of 2**i divisions in raster (C) order, every
    point seen at a coarser level skipped; ndiv 0 is the corners alone."""
    out, seen = [], set()
    for level in range(min(1, space.ndiv), space.ndiv + 1):
        step = 2 ** (space.ndiv - level)
        axis = range(0, space.max_index + 1, step)
        for idx in itertools.product(axis, repeat=space.ndim):  # C order: last varies fastest
            if idx not in seen:
                seen.add(idx)
                out.append(idx)
    return out


@SETTINGS
@given(space=space_strategy(max_ndim=3, max_ndiv=4, max_configs=5000), batch=st.integers(1, 64))
def test_grid_refinement_visits_every_configuration_once_in_the_documented_order(space, batch):
    rounds = drive(
        make("grid-refinement", space, 0, batch=batch),
        lambda b: np.zeros(len(b)),
        10 * space.n_config,
    )
    proposed = [tuple(r) for b, _, _ in rounds for r in b.tolist()]
    assert proposed == expected_grid_order(space)
    assert len(proposed) == space.n_config == len(set(proposed))
    levels = [e.data for _, _, evs in rounds for e in evs if e.kind == "level"]
    assert [lv["level"] for lv in levels] == list(range(min(1, space.ndiv), space.ndiv + 1))
    assert all(lv["divisions"] == 2 ** lv["level"] for lv in levels)


def test_grid_refinement_order_by_hand():
    space = ControlSpace(2, 2)  # indices 0..4
    level1 = [(i, j) for i in (0, 2, 4) for j in (0, 2, 4)]
    level2 = [(i, j) for i in range(5) for j in range(5) if i % 2 or j % 2]
    rounds = drive(make("grid-refinement", space, 0), lambda b: np.zeros(len(b)), 100)
    assert [tuple(r) for b, _, _ in rounds for r in b.tolist()] == level1 + level2


@SETTINGS
@given(space=space_strategy(max_ndim=3, max_ndiv=3, max_configs=5000), seed=st.integers(0, 2**20))
def test_shuffled_grid_refinement_still_visits_every_configuration_once(space, seed):
    rounds = drive(
        make("grid-refinement", space, seed, order="shuffled"),
        lambda b: np.zeros(len(b)),
        10 * space.n_config,
    )
    proposed = [tuple(r) for b, _, _ in rounds for r in b.tolist()]
    assert sorted(proposed) == sorted(expected_grid_order(space))


@pytest.mark.parametrize("options", [{}, {"neighbourhood": "full"}, {"memory": True}], ids=str)
@SETTINGS
@given(
    space=space_strategy(max_ndim=4, max_ndiv=4, max_configs=5000),
    seed=st.integers(0, 2**20),
    f=st.sampled_from([1.0, 3.0, 6.0]),
)
def test_rrhc_only_moves_strictly_downhill_between_restarts(options, space, seed, f):
    heuristic = REGISTRY.get("heuristic", "bowl-cosine").factory(
        space, np.random.default_rng(seed), None, f=f
    )

    def cost(b):
        from harness import Rollout

        return heuristic.cost(Rollout(controls=space.values(b)))

    rounds = drive(make("rrhc", space, seed, **options), cost, 400)
    costs_of = {}
    for batch, costs, _ in rounds:
        for row, c in zip(batch.tolist(), costs.tolist(), strict=True):
            costs_of[tuple(row)] = c
    last, restarts, moves = None, 0, 0
    for _, _, events in rounds:
        for e in events:
            if e.kind == "restart":
                last, restarts = costs_of.get(tuple(e.data["at"])), restarts + 1
            elif e.kind == "move":
                moves += 1
                assert e.data["cost"] == costs_of[tuple(e.data["dst"])]
                assert last is not None and e.data["cost"] < last, (
                    "a move that is not strictly downhill"
                )
                assert np.abs(np.subtract(e.data["dst"], e.data["src"])).max() == 1
                last = e.data["cost"]
    assert restarts >= 1


@SETTINGS
@given(
    space=space_strategy(max_ndim=4, max_ndiv=4, max_configs=5000),
    seed=st.integers(0, 2**20),
    batch=st.integers(1, 50),
)
def test_random_without_replacement_never_repeats_and_then_exhausts(space, seed, batch):
    rounds = drive(
        make("random", space, seed, replacement=False, batch=batch),
        lambda b: np.zeros(len(b)),
        10 * space.n_config,
    )
    flat = np.concatenate([space.flat(b) for b, _, _ in rounds])
    assert len(flat) == space.n_config == len(np.unique(flat))


def test_random_without_replacement_never_repeats_on_a_space_too_large_to_permute():
    space = ControlSpace(5, 5)  # 39 million configurations: the rejection path
    rounds = drive(
        make("random", space, 3, replacement=False, batch=512), lambda b: np.zeros(len(b)), 20_000
    )
    flat = np.concatenate([space.flat(b) for b, _, _ in rounds])
    assert len(flat) >= 20_000 and len(np.unique(flat)) == len(flat)


NO_TARGET = (Target(-1.0),)


def _cell(budget, stop="budget", targets=NO_TARGET, f=6.0, ndim=3, ndiv=3):
    return CellSpec(
        "t",
        "paper",
        {},
        {"ndim": ndim, "ndiv": ndiv},
        Component("identity"),
        Component("counting-bowl", {"f": f}),
        None,
        tuple(targets),
        budget,
        stop=stop,
    )


@pytest.mark.parametrize(("name", "options"), VARIANTS, ids=str)
@pytest.mark.parametrize("budget", [1, 13, 500, 1000])
def test_the_loops_cycle_count_equals_the_evaluations_made(name, options, budget):
    import fake_plugins

    fake_plugins.EVALUATED.clear()
    result = run_trial(TrialSpec(_cell(budget), Component(name, options), 2, 11), REGISTRY)
    (log,) = fake_plugins.EVALUATED.values()
    evaluated = sum(len(x) for x in log)
    assert result.cycles == evaluated
    n_config = 9**3
    # grid refinement, random without replacement and rrhc with memory run out of configurations
    exhaustive = (
        name == "grid-refinement"
        or options.get("replacement") is False
        or bool(options.get("memory"))
    )
    assert result.cycles == (min(budget, n_config) if exhaustive else budget)
    assert result.exhausted == (exhaustive and budget > n_config)


@pytest.mark.parametrize(("name", "options"), VARIANTS, ids=str)
def test_the_same_seed_gives_the_same_result(name, options):
    spec = TrialSpec(
        _cell(5000, stop="targets", targets=(Target(0.0), Target(0.05))),
        Component(name, options),
        4,
        99,
    )
    a, b = run_trial(spec, REGISTRY), run_trial(spec, REGISTRY)
    keep = ("targets", "best_cost", "cycles", "distinct", "trace", "instance", "seed")
    assert {k: getattr(a, k) for k in keep} == {k: getattr(b, k) for k in keep}
    other = run_trial(TrialSpec(spec.cell, spec.searcher, 5, 99), REGISTRY)
    assert other.instance != a.instance or other.trace != a.trace


def test_the_best_so_far_trace_never_rises():
    spec = TrialSpec(_cell(1000), Component("rrhc"), 2, 11)
    trace = run_trial(spec, REGISTRY).trace
    costs = [c for _, c in trace]
    assert all(b < a for a, b in zip(costs, costs[1:], strict=False)), trace


@pytest.mark.parametrize(
    "ndim, ndiv, batch", [(3, 4, 7), (2, 3, 1), (5, 3, 100), (1, 5, 4), (3, 3, 10**6), (4, 2, 9)]
)
def test_grid_refinement_raster_blocks_propose_what_raster_codes_do(ndim, ndiv, batch):
    """Raster batches are built from blocks of trailing dimensions; the order and the points
    skipped must be those of unravelling each raster code."""
    from plugins.searchers.grid_refinement import GridRefinement

    space = ControlSpace(ndim, ndiv)
    blocks = GridRefinement(space, np.random.default_rng(0), batch=batch)
    codes = GridRefinement(space, np.random.default_rng(0), batch=batch)
    codes._start_tail = lambda: None  # the code-by-code path

    def everything(searcher):
        out = []
        while len(b := searcher.ask()):
            out.append(b)
        return np.concatenate(out)

    a, b = everything(blocks), everything(codes)
    assert blocks._tail is not None or batch < 2**ndiv + 1
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(space.flat(a))) == len(a) == space.n_config
