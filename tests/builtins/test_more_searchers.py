"""Behaviour of the hill climbers beyond the paper's three, and of the nevergrad adapter."""

from __future__ import annotations

import math

import helpers
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import ControlSpace, PluginError, load_registry
from harness.engine.trial import run_trial
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.testing import check_searcher, space_strategy

REGISTRY = load_registry()
CLIMBERS = [
    "first-improvement",
    "stochastic-hc",
    "annealing",
    "tabu",
    "hooke-jeeves",
    "coordinate-descent",
    "cross-entropy",
]


def factory(name):
    return REGISTRY.get("searcher", name).factory


def bowl(centre):
    centre = np.asarray(centre)
    return lambda b: np.sum((b - centre) ** 2, axis=-1).astype(float)


def drive(searcher, cost, cycles):
    return helpers.ask_tell(searcher, cost, cycles, empty_round=True)


def events_of(rounds, kind=None):
    return [e for _, _, evs in rounds for e in evs if kind is None or e.kind == kind]


@pytest.mark.parametrize("name", CLIMBERS)
def test_every_climber_is_registered_documented_and_emits_the_standard_events(name):
    reg = REGISTRY.get("searcher", name)
    assert reg.distribution == "hillbench" and reg.description
    assert "Options:" in reg.factory.__doc__
    space = ControlSpace(3, 4)
    rounds = drive(reg.factory(space, np.random.default_rng(1)), bowl([3, 9, 14]), 3000)
    kinds = {e.kind for e in events_of(rounds)}
    assert {"restart", "move"} <= kinds
    if name != "cross-entropy":  # a population method has no neighbour sweeps
        assert "sweep" in kinds
    assert len(events_of(rounds, "restart")) >= 2, "restarts where it would otherwise stall"


@pytest.mark.parametrize("name", CLIMBERS)
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(space=space_strategy(max_ndim=3, max_ndiv=3, max_configs=800), seed=st.integers(0, 2**16))
def test_climbers_keep_the_contract_on_random_spaces(name, space, seed):
    check_searcher(
        factory(name),
        spaces=[space],
        landscapes=("random",),
        cycles=80,
        seed=seed,
        through_loop=False,
    )


@pytest.mark.parametrize("name", CLIMBERS)
def test_climbers_find_the_minimum_of_a_bowl(name):
    """A single bowl has no local minimum but the global one: every climber must get there."""
    cell = CellSpec(
        "t",
        "bowl",
        {},
        {"ndim": 3, "ndiv": 5},
        Component("identity"),
        Component("bowl-cosine", {"f": 0.5}),
        None,
        (Target(0.0),),
        50_000,
    )
    for k in range(3):
        result = run_trial(TrialSpec(cell, Component(name), k, 7), REGISTRY)
        assert result.targets["0"].cycles is not None, (name, k, result.best_cost)


def test_first_improvement_takes_the_first_improving_neighbour_in_its_random_order():
    space = ControlSpace(3, 4)
    cost = bowl([8, 8, 8])
    for batch_size in (1, 3):
        s = factory("first-improvement")(space, np.random.default_rng(2), batch=batch_size)
        rounds = drive(s, cost, 400)
        current_cost, starting, moves = math.inf, False, 0
        for batch, costs, events in rounds:
            assert len(batch) <= batch_size
            if starting:  # this batch is the restart point alone
                current_cost, starting = costs[0], False
            for e in events:
                if e.kind == "restart":
                    starting = True
                elif e.kind == "move":
                    first = int(np.flatnonzero(costs < current_cost)[0])
                    assert e.data["dst"] == batch[first].tolist()
                    current_cost, moves = costs[first], moves + 1
        assert moves > 5
        orders = {tuple(map(tuple, b)) for b, _, _ in rounds if len(b) == batch_size}
        assert len(orders) > 1


def test_first_improvement_counts_every_neighbour_it_asks():
    space = ControlSpace(2, 3)
    s = factory("first-improvement")(space, np.random.default_rng(0))
    rounds = drive(s, lambda b: np.zeros(len(b)), 200)  # a plateau: never an improvement
    sizes = [len(b) for b, _, _ in rounds]
    assert set(sizes) == {1}
    restarts = [i for i, (_, _, evs) in enumerate(rounds) if any(e.kind == "restart" for e in evs)]
    # each start is followed by every one of its neighbours, one per ask, then a restart.
    # The first restart is emitted by the first ask (round 0 is the start); later ones by
    # the tell of the run's last neighbour, so their start is the round after.
    for a, b in zip(restarts, restarts[1:], strict=False):
        start_round = a if a == 0 else a + 1
        start = np.array(next(e.data["at"] for e in rounds[a][2] if e.kind == "restart"))
        assert rounds[start_round][0].tolist() == [start.tolist()]
        assert b - start_round == len(space.axis_neighbours(start))


def fixed_start(searcher, at):
    """Make every restart of a SteppedSearcher start at ``at`` (for behaviour tests)."""
    at = np.array(at)

    def start():
        searcher.emit("restart", at=at.tolist())
        return at.copy()

    searcher.random_start = start
    return searcher


def test_stochastic_hc_moves_to_a_random_improving_neighbour():
    space = ControlSpace(2, 4)
    cost = bowl([8, 8])  # from (2, 2): (3, 2) and (2, 3) both improve, (1, 2), (2, 1) do not
    picks = set()
    for seed in range(30):
        s = fixed_start(factory("stochastic-hc")(space, np.random.default_rng(seed)), [2, 2])
        rounds = drive(s, cost, 5)
        move = events_of(rounds, "move")[0]
        assert cost(np.array([move.data["dst"]]))[0] < cost(np.array([[2, 2]]))[0]
        picks.add(tuple(move.data["dst"]))
    assert picks == {(3, 2), (2, 3)}


def test_stochastic_hc_proportional_choice_prefers_the_steeper_step():
    space = ControlSpace(1, 4)

    def cost(b):  # from index 8: index 7 is slightly better, index 9 far better
        return np.select([b[:, 0] == 7, b[:, 0] == 9], [9.0, 0.0], 10.0)

    counts = {7: 0, 9: 0}
    for seed in range(200):
        s = factory("stochastic-hc")(space, np.random.default_rng(seed), choice="proportional")
        fixed_start(s, [8])
        rounds = drive(s, cost, 3)
        counts[events_of(rounds, "move")[0].data["dst"][0]] += 1
    assert counts[9] > 5 * counts[7] > 0


def test_annealing_restarts_when_the_schedule_freezes():
    space = ControlSpace(2, 3)
    cooling, t_final = 0.9, 1e-2
    s = factory("annealing")(
        space, np.random.default_rng(0), t0=1.0, cooling=cooling, t_final=t_final
    )
    rounds = drive(s, bowl([4, 4]), 300)
    steps = math.floor(math.log(t_final) / math.log(cooling)) + 1
    restarts = [i for i, (_, _, evs) in enumerate(rounds) if any(e.kind == "restart" for e in evs)]
    assert len(restarts) >= 3
    # a run is its start point and then exactly `steps` proposals. The first restart is
    # emitted by the first ask, later ones by the tell that ends the previous run.
    gaps = np.diff(restarts).tolist()
    assert gaps[0] == steps and set(gaps[1:]) == {steps + 1}


def test_annealing_is_greedy_when_cold_and_climbs_when_hot():
    space = ControlSpace(2, 4)
    cost = bowl([8, 8])

    def uphill(t0):
        s = factory("annealing")(space, np.random.default_rng(3), t0=t0, cooling=0.999)
        rounds = drive(s, cost, 500)
        return sum(
            1
            for e in events_of(rounds, "move")
            if e.data["cost"] > cost(np.array([e.data["src"]]))[0]
        )

    assert uphill(1e-9) == 0
    assert uphill(1e3) > 50


def test_annealing_auto_temperature_comes_from_the_landscape_scale():
    space = ControlSpace(2, 4)
    temps = []
    for scale in (1.0, 1000.0):
        s = factory("annealing")(space, np.random.default_rng(4))
        rounds = drive(s, lambda b, k=scale: k * bowl([8, 8])(b), 100)
        temps.append(events_of(rounds, "temperature")[0].data["t0"])
    assert temps[1] == pytest.approx(1000 * temps[0])


def test_tabu_never_evaluates_a_tabu_point_and_walks_uphill():
    space = ControlSpace(2, 4)
    cost = bowl([8, 8])
    s = factory("tabu")(space, np.random.default_rng(0), tenure=4, patience=6)
    rounds = drive(s, cost, 2000)
    visited: list[tuple] = []
    uphill = 0
    for batch, _, events in rounds:
        asked = {tuple(r) for r in batch.tolist()}
        assert not asked & set(visited[-4:]), "asked a tabu point"
        for e in events:
            if e.kind == "restart":
                visited = []
            elif e.kind == "move":
                visited.append(tuple(e.data["src"]))
                if e.data["cost"] > cost(np.array([e.data["src"]]))[0]:
                    uphill += 1
    assert uphill > 0, "tabu search moves to the best non-tabu neighbour even uphill"


def test_tabu_restarts_after_patience_moves_without_a_new_best():
    space = ControlSpace(2, 4)
    s = factory("tabu")(space, np.random.default_rng(1), patience=3, tenure=50)
    rounds = drive(s, lambda b: np.zeros(len(b)), 400)  # flat: no move is ever a new best
    restarts = [i for i, (_, _, evs) in enumerate(rounds) if any(e.kind == "restart" for e in evs)]
    assert len(restarts) > 5
    for a, b in zip(restarts, restarts[1:], strict=False):
        moves = [e for _, _, evs in rounds[a:b] for e in evs if e.kind == "move"]
        assert len(moves) <= 3


def test_hooke_jeeves_probes_at_its_step_then_halves_it():
    space = ControlSpace(2, 5)  # auto step: 2**3 = 8
    s = factory("hooke-jeeves")(space, np.random.default_rng(0))
    rounds = drive(s, bowl([16, 16]), 400)
    start = np.array(events_of(rounds, "restart")[0].data["at"])
    first_probe = rounds[1][0][0]
    assert np.abs(first_probe - start).sum() in (8, min(8, 32 - start[0]), start[0])
    steps = [e.data["step"] for e in events_of(rounds, "step")]
    assert steps[:3] == sorted(steps[:3], reverse=True) and all(s_ in (4, 2, 1) for s_ in steps[:3])


def test_hooke_jeeves_reaches_a_bowl_minimum_before_its_first_restart():
    space = ControlSpace(3, 6)
    for seed in range(5):
        s = factory("hooke-jeeves")(space, np.random.default_rng(seed), probe="both")
        rounds = drive(s, bowl([10, 40, 63]), 5000)
        second = [
            i for i, (_, _, evs) in enumerate(rounds) if any(e.kind == "restart" for e in evs)
        ][1]
        best = min(float(c.min()) for _, c, _ in rounds[:second] if len(c))
        assert best == 0.0


def test_coordinate_descent_solves_a_separable_bowl_in_one_pass():
    space = ControlSpace(4, 5)
    s = factory("coordinate-descent")(space, np.random.default_rng(0))
    rounds = drive(s, bowl([1, 30, 7, 16]), 2000)
    cycles = np.cumsum([len(b) for b, _, _ in rounds])
    first_zero = next(i for i, (_, c, _) in enumerate(rounds) if len(c) and c.min() == 0)
    assert cycles[first_zero] <= 1 + 4 * 2**5  # the start, then one exact line search per axis
    assert [len(b) for b, _, _ in rounds[1:5]] == [2**5] * 4


def test_coordinate_descent_step_line_walks_one_index_at_a_time():
    space = ControlSpace(2, 4)
    s = factory("coordinate-descent")(space, np.random.default_rng(0), line="step", order="cyclic")
    rounds = drive(s, bowl([3, 12]), 500)
    for e in events_of(rounds, "move"):
        assert np.abs(np.subtract(e.data["dst"], e.data["src"])).sum() == 1
    assert min(float(c.min()) for _, c, _ in rounds if len(c)) == 0.0


def test_cross_entropy_asks_whole_generations_and_restarts_when_collapsed():
    space = ControlSpace(3, 5)
    s = factory("cross-entropy")(space, np.random.default_rng(0), population=20)
    rounds = drive(s, bowl([5, 25, 16]), 20 * 150)
    assert {len(b) for b, _, _ in rounds} == {20}
    gens = events_of(rounds, "generation")
    assert len(events_of(rounds, "restart")) >= 2
    collapsed = [g for g in gens if max(g.data["std"]) < 0.3]
    assert collapsed, "the law collapses before a restart"
    assert min(float(c.min()) for _, c, _ in rounds) == 0.0


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [
        ("annealing", {"cooling": 1.5}, "cooling must be < 1"),
        ("annealing", {"t0": -1}, "t0 must be a number > 0"),
        ("tabu", {"tenure": 0}, "tenure must be an integer >= 1"),
        ("hooke-jeeves", {"probe": "random"}, "probe must be 'sequential' or 'both'"),
        ("coordinate-descent", {"line": "golden"}, "line must be 'full' or 'step'"),
        ("cross-entropy", {"elite": 2.0}, "elite must be at most 1.0"),
        (
            "first-improvement",
            {"neighbourhood": "diagonal"},
            "neighbourhood must be 'axis' or 'full'",
        ),
        ("stochastic-hc", {"choice": "best"}, "choice must be 'uniform' or 'proportional'"),
    ],
)
def test_bad_option_values_are_named(name, options, message):
    from harness.registry.registry import build

    with pytest.raises(
        PluginError, match=f"searcher '{name}' .* failed to build: ValueError: {message}"
    ):
        build(
            REGISTRY.get("searcher", name), ControlSpace(2, 2), np.random.default_rng(0), **options
        )


# ------------------------------------------------------------------------ nevergrad


def test_nevergrad_family_is_listed_and_errors_without_guessing():
    reg = REGISTRY.get("searcher", "nevergrad:*")
    assert reg.is_family and "nevergrad:<Optimizer>" in reg.description


def test_nevergrad_optimisers_run_with_every_evaluation_counted():
    pytest.importorskip("nevergrad")
    cell = CellSpec(
        "t",
        "ng",
        {},
        {"ndim": 3, "ndiv": 3},
        Component("identity"),
        Component("counting-bowl"),
        None,
        (Target(-1.0),),
        150,
        stop="budget",
    )
    registry = load_registry(["fake_plugins"])
    import fake_plugins

    for name, opts in [
        ("nevergrad:NGOpt", {}),
        ("nevergrad:DiscreteOnePlusOne", {"parametrization": "transition", "batch": 4}),
        ("nevergrad:TwoPointsDE", {"parametrization": "choice", "budget": 40}),
    ]:
        fake_plugins.EVALUATED.clear()
        spec = TrialSpec(cell, Component(name, opts), 0, 3)
        result = run_trial(spec, registry)
        (log,) = fake_plugins.EVALUATED.values()
        assert result.cycles == 150 == sum(len(x) for x in log), name
        again = run_trial(spec, registry)
        assert again.trace == result.trace and again.best_cost == result.best_cost


def test_nevergrad_unknown_optimiser_lists_available_ones(tmp_path):
    pytest.importorskip("nevergrad")
    with pytest.raises(PluginError) as info:
        REGISTRY.get("searcher", "nevergrad:NGOptt")
    msg = str(info.value)
    assert msg.startswith(
        "unknown searcher 'nevergrad:NGOptt': family 'nevergrad:*' has no member 'NGOptt'; available: nevergrad:NGOpt"
    )
    assert "more)" in msg
    ng = '["nevergrad:NGOpt", { name = "nevergrad:CMA", batch = 2 }]'
    scen = helpers.bowl("x", ndiv=2, low=None, high=None, f=None, budget=10, searchers=ng)
    path = helpers.write(tmp_path, scen, "ng.toml")
    from harness.scenario import load_suite

    assert len(load_suite(path, REGISTRY).cells[0][1]) == 2
