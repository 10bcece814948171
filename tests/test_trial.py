from __future__ import annotations

import fake_plugins
import numpy as np
import pytest

from harness import Component, ControlSpace, PluginError, Rollout, load_registry
from harness.specs import CellSpec, Target, TrialSpec
from harness.suite import run_one
from harness.trial import build_parts, run_trial


@pytest.fixture(scope="module")
def reg():
    return load_registry(["fake_plugins"])


def cell(
    ndim=2, ndiv=4, targets=(0.0,), budget=100_000, stop="targets", heuristic="counting-bowl", f=6.0
):
    return CellSpec(
        suite="t",
        scenario="s",
        cell={},
        space={"ndim": ndim, "ndiv": ndiv},
        simulator=Component("identity"),
        heuristic=Component(heuristic, {"f": f} if heuristic != "wrong-shape" else {}),
        world=None,
        targets=tuple(Target(t) for t in targets),
        budget=budget,
        stop=stop,
    )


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
