from __future__ import annotations

import fake_plugins
import numpy as np
import pytest
from helpers import bowl_cell

from harness import Component, ControlSpace, PluginError, Rollout, load_registry
from harness.engine.trial import build_parts, run_trial
from harness.specs import TrialSpec
from harness.suite.executors import run_one


@pytest.fixture(scope="module")
def reg():
    return load_registry(["fake_plugins"])


def cell(
    ndim=2, ndiv=4, targets=(0.0,), budget=100_000, stop="targets", heuristic="counting-bowl", f=6.0
):
    return bowl_cell(
        ndim, ndiv, f=f if "bowl" in heuristic else None, heuristic=heuristic, bounds=False,
        targets=targets, budget=budget, stop=stop,
    )  # fmt: skip


def evaluated_rows() -> np.ndarray:
    (log,) = fake_plugins.EVALUATED.values()
    return np.concatenate(log)


@pytest.mark.parametrize("searcher", ["rrhc", "random", "grid-refinement"])
def test_cycles_equal_evaluations_when_running_to_budget(reg, searcher):
    fake_plugins.EVALUATED.clear()
    result = run_trial(
        TrialSpec(
            cell(ndim=3, budget=777, stop="budget", targets=(-1.0,)), Component(searcher), 0, 5
        ),
        reg,
    )
    rows = evaluated_rows()
    assert result.cycles == 777 == len(rows)
    assert result.targets["-1"].cycles is None  # censored, not dropped
    space = ControlSpace(3, 4)
    idx = np.rint((rows - 0.0) / (1 / 16)).astype(np.int64)
    assert result.distinct == len(np.unique(space.flat(idx)))


@pytest.mark.parametrize("searcher", ["rrhc", "random", "grid-refinement"])
def test_target_cycle_is_first_evaluation_meeting_it(reg, searcher):
    fake_plugins.EVALUATED.clear()
    spec = TrialSpec(cell(targets=(0.0, 0.5)), Component(searcher), 3, 11)
    result = run_trial(spec, reg)
    rows = evaluated_rows()
    space = ControlSpace(2, 4)
    # recompute the costs the searcher saw, in order, with the same instance
    h = build_parts(spec, reg).heuristic
    costs = h.cost(Rollout(controls=rows))
    first0 = int(np.argmax(costs <= 1e-9)) + 1
    first05 = int(np.argmax(costs <= 0.5 + 1e-9)) + 1
    assert result.targets["0"].cycles == first0
    assert result.targets["0.5"].cycles == first05 <= first0
    assert result.cycles == first0  # the trial stops at the last target, mid-batch included
    assert result.best_cost == 0.0
    assert result.targets["0"].K == 1
    assert space.n_config == result.n_config


def test_success_inside_a_batch_counts_up_to_that_configuration(reg):
    # d is drawn from the heuristic's stream; find it, then script a batch that hits it 4th
    spec0 = TrialSpec(cell(), Component("rrhc"), 0, 1)
    d = build_parts(spec0, reg).heuristic.d_index.tolist()
    other = [(d[0] + 1) % 17, d[1]]
    script = [[other] * 3 + [d] + [other] * 6, [other] * 10]
    spec = TrialSpec(spec0.cell, Component("scripted", {"script": script}), 0, 1)
    result = run_trial(spec, reg)
    assert result.targets["0"].cycles == 4
    assert result.cycles == 4
    assert result.trace[-1] == (4, 0.0)


def test_budget_truncates_the_last_batch(reg):
    script = [[[1, 1]] * 10, [[2, 2]] * 10]
    spec = TrialSpec(
        cell(budget=15, targets=(-1.0,)), Component("scripted", {"script": script}), 0, 1
    )
    result = run_trial(spec, reg)
    assert result.cycles == 15 and result.distinct == 2 and not result.exhausted


def test_exhausted_grid_proposes_every_configuration_once(reg):
    spec = TrialSpec(cell(ndim=2, ndiv=3, targets=(-1.0,)), Component("grid-refinement"), 0, 1)
    result = run_trial(spec, reg)
    assert result.exhausted
    assert result.cycles == result.distinct == 81


def test_trace_is_the_best_so_far(reg):
    spec = TrialSpec(
        cell(ndim=3, budget=5000, stop="budget", targets=(-1.0,)), Component("random"), 0, 2
    )
    result = run_trial(spec, reg)
    cycles = [c for c, _ in result.trace]
    costs = [v for _, v in result.trace]
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles)
    assert all(b < a for a, b in zip(costs, costs[1:], strict=False))
    assert costs[-1] == result.best_cost


def test_same_seed_same_result_and_paired_instances(reg):
    a = run_trial(TrialSpec(cell(ndim=3), Component("rrhc"), 4, 99), reg).to_json()
    b = run_trial(TrialSpec(cell(ndim=3), Component("rrhc"), 4, 99), reg).to_json()
    c = run_trial(TrialSpec(cell(ndim=3), Component("random"), 4, 99), reg).to_json()
    d = run_trial(TrialSpec(cell(ndim=3), Component("rrhc"), 5, 99), reg).to_json()
    for r in (a, b, c, d):
        r.pop("wall_s")
    assert a == b
    assert a["instance"] == c["instance"]  # every searcher of a trial meets the same landscape
    assert a["seed"] == c["seed"]
    assert a["instance"] != d["instance"] or a["trace"] != d["trace"]


def test_rrhc_with_memory_never_repeats(reg):
    spec = TrialSpec(
        cell(ndim=2, ndiv=3, budget=60, stop="budget", targets=(-1.0,)),
        Component("rrhc", {"memory": True}),
        0,
        3,
    )
    result = run_trial(spec, reg)
    assert result.distinct == result.cycles == 60


def test_wrong_cost_count_is_named(reg):
    spec = TrialSpec(cell(heuristic="wrong-shape"), Component("random", {"batch": 8}), 0, 1)
    with pytest.raises(
        PluginError, match="heuristic 'wrong-shape' returned 7 costs for a batch of 8"
    ):
        run_trial(spec, reg)


def test_a_plugin_that_raises_gives_a_failed_result(reg):
    spec = TrialSpec(cell(), Component("explodes"), 0, 1)
    with pytest.raises(
        PluginError, match="searcher 'explodes' tell\\(\\) raised RuntimeError: boom"
    ):
        run_trial(spec, reg)
    result = run_one(spec, reg)
    assert result.error and "boom" in result.error
    assert result.targets["0"].cycles is None


def test_global_target_uses_analytic_minimum(reg):
    spec = TrialSpec(cell(targets=("global",)), Component("rrhc"), 0, 1)
    result = run_trial(spec, reg)
    assert result.targets["global"].value == 0.0
    assert result.targets["global"].K == 1
    assert result.best_cost == 0.0


def test_world_seed_ignores_the_control_resolution():
    a = TrialSpec(cell(ndiv=3), Component("rrhc"), 2, 7)
    b = TrialSpec(cell(ndiv=5), Component("random"), 2, 7)
    c = TrialSpec(cell(ndiv=3), Component("rrhc"), 3, 7)
    assert a.world_seed == b.world_seed != c.world_seed
    assert a.seed != b.seed  # the heuristic instance lives on the grid, so it may not be shared
    wa, ha, sa = (g.integers(2**62) for g in a.rngs())
    assert len({wa, ha, sa}) == 3  # three independent streams


@pytest.mark.parametrize(
    "options, message",
    [
        ({"batch": [[17, 0]]}, r"asked \[17, 0\], outside the space \(indices 0..16"),
        ({"batch": [[0, -1]]}, r"asked \[0, -1\], outside the space"),
        ({"batch": [[0.5, 1.0]], "dtype": "float64"}, "an array of dtype float64"),
        ({"batch": [[1, 1]], "as_list": True}, "asked a list; expected an integer ndarray"),
        ({"batch": [1, 1]}, r"shape \(2,\)"),
    ],
)
def test_batches_outside_the_protocol_are_refused_by_name(reg, options, message):
    spec = TrialSpec(cell(), Component("misbehaves", options), 0, 1)
    with pytest.raises(
        PluginError, match="searcher 'misbehaves' " + message if "asked" in message[:6] else message
    ):
        run_trial(spec, reg)


def test_minus_infinity_costs_are_refused(reg):
    spec = TrialSpec(cell(heuristic="minus-infinity"), Component("random"), 0, 1)
    with pytest.raises(PluginError, match="'minus-infinity' returned -inf among its costs"):
        run_trial(spec, reg)


def test_budget_of_one_and_no_tell_after_the_last_batch(reg):
    script = [[[1, 1], [2, 2]], [[3, 3]]]
    spec = TrialSpec(
        cell(budget=1, targets=(-1.0,)), Component("scripted", {"script": script}), 0, 1
    )
    parts = build_parts(spec, reg)
    result = run_trial(spec, reg)
    assert result.cycles == 1 and result.distinct == 1 and len(result.trace) == 1
    # the harness stopped at the budget: the searcher is never told about a batch after it
    searcher = parts.searcher
    assert searcher.told == []


def test_a_searcher_exhausted_at_once(reg):
    spec = TrialSpec(cell(), Component("scripted", {"script": []}), 0, 1)
    result = run_trial(spec, reg)
    assert result.exhausted and result.cycles == 0 and result.distinct == 0
    assert result.targets["0"].cycles is None
    assert result.to_json()["best_cost"] is None  # strict JSON: no Infinity


@pytest.mark.parametrize("bytemap_limit", [0, 10**6])  # sorted codes, then one byte each
def test_distinct_count_survives_many_merges(reg, monkeypatch, bytemap_limit):
    import harness.engine.distinct as distinct

    monkeypatch.setattr(distinct, "MERGE_AT", 50)
    monkeypatch.setattr(distinct, "BYTEMAP_FLUSH", 50)
    monkeypatch.setattr(distinct, "BYTEMAP_LIMIT", bytemap_limit)
    fake_plugins.EVALUATED.clear()
    spec = TrialSpec(
        cell(ndim=2, ndiv=4, budget=3000, stop="budget", targets=(-1.0,)),
        Component("random", {"batch": 7}),
        0,
        4,
    )
    result = run_trial(spec, reg)
    rows = np.rint(evaluated_rows() * 16).astype(np.int64)
    assert result.distinct == len({tuple(r) for r in rows.tolist()}) <= 289


def test_trace_entries_are_the_evaluations_at_those_cycles(reg):
    fake_plugins.EVALUATED.clear()
    spec = TrialSpec(
        cell(ndim=3, budget=4000, stop="budget", targets=(-1.0,)), Component("rrhc"), 0, 8
    )
    result = run_trial(spec, reg)
    rows = evaluated_rows()
    costs = build_parts(spec, reg).heuristic.cost(Rollout(controls=rows))
    running = np.minimum.accumulate(costs)
    expected = [
        (k + 1, float(running[k]))
        for k in range(len(costs))
        if k == 0 or running[k] < running[k - 1]
    ]
    assert result.trace == expected


class Watch:
    """A listener that keeps every batch, its costs and the events, in order."""

    def __init__(self):
        self.log = []

    def start(self, context):
        pass

    def batch(self, cycle, batch, costs, rollout):
        self.log.append(("batch", batch.copy(), costs.copy()))

    def events(self, cycle, events):
        self.log.extend(("event", e.kind, e.data) for e in events)

    def target(self, label, cycle, cost):
        pass

    def end(self, result):
        pass


@pytest.mark.parametrize("neighbourhood", ["axis", "full"])
def test_rrhc_takes_the_steepest_step_and_restarts_only_at_minima(reg, neighbourhood):
    """Rebuilt from the batches asked and their costs, not from rrhc's own account."""
    spec = TrialSpec(
        cell(ndim=2, ndiv=5, budget=3000, stop="budget", targets=(-1.0,)),
        Component("rrhc", {"neighbourhood": neighbourhood}),
        0,
        6,
    )
    watch = Watch()
    run_trial(spec, reg, listener=watch)
    space = ControlSpace(2, 5)
    neighbours = space.axis_neighbours if neighbourhood == "axis" else space.full_neighbours
    at_minimum, restarts, moves = True, 0, 0
    current = current_cost = None
    restart_next = False
    batches = [x for x in watch.log if x[0] == "batch"]
    last = batches[-1]
    for entry in watch.log:
        if entry[0] == "event":
            restart_next = restart_next or entry[1] == "restart"
            continue
        if entry is last:
            break  # the last batch may be cut short by the budget
        _, b, c = entry
        if restart_next:
            assert at_minimum, "restarted although a neighbour was strictly lower"
            np.testing.assert_array_equal(b[1:], neighbours(b[0]))
            current, current_cost, b, c = b[0], c[0], b[1:], c[1:]
            restarts += 1
            restart_next = False
        else:
            assert not at_minimum, "kept climbing from a local minimum"
            np.testing.assert_array_equal(b, neighbours(current))
        k = int(np.argmin(c))
        at_minimum = not c[k] < current_cost
        if not at_minimum:  # steepest: the lowest neighbour, the first of equals
            current, current_cost = b[k], c[k]
            moves += 1
    kinds = [x[1] for x in watch.log if x[0] == "event"]
    assert restarts > 3 and moves > 3
    assert kinds.count("restart") >= restarts and kinds.count("move") >= moves


def test_rrhc_memory_walks_long_known_paths_without_recursion(reg):
    # ndim 1, ndiv 11, f 1: long descents through known points recursed once per step before
    spec = TrialSpec(
        cell(ndim=1, ndiv=11, budget=20_000, stop="budget", targets=(-1.0,), f=1.0),
        Component("rrhc", {"memory": True}),
        0,
        2,
    )
    result = run_trial(spec, reg)
    assert result.distinct == result.cycles


@pytest.mark.parametrize(
    "name, options, message",
    [
        ("rrhc", {"memory": "false"}, "memory must be true or false, got 'false'"),
        ("random", {"replacement": "no"}, "replacement must be true or false"),
        ("random", {"batch": 2.7}, "batch must be an integer >= 1, got 2.7"),
        ("grid-refinement", {"batch": 0}, "batch must be an integer >= 1, got 0"),
        ("rrhc", {"neighbourhood": "diag"}, "neighbourhood must be 'axis' or 'full'"),
    ],
)
def test_bad_option_values_are_named(reg, name, options, message):
    with pytest.raises(PluginError, match=f"searcher '{name}'.*{message}"):
        build_parts(TrialSpec(cell(), Component(name, options), 0, 1), reg)
