"""rrhc and tabu computed ahead (``lookahead``) give the very trial their stepwise ask/tell gives.

The harness offers the costs as data (a :class:`harness.engine.evaluation.CostOracle`) only on table
and separable evaluation and only when nothing records; rrhc then returns many sweeps' rows
per ask (plugins/searchers/_rrhc_kernel.py). A trial with a listener attached steps as
before, so every comparison here is "unrecorded (fast) == recorded (stepwise)", over every
option, seeds, budgets that cut climbs, both stop rules, both evaluations, and drives.
"""

from __future__ import annotations

import itertools

import helpers
import numba
import numpy as np
import pytest
from helpers import drive, suite
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import ControlSpace, load_registry
from harness.engine.drive import run_drive
from harness.engine.evaluation import CostOracle, Evaluation
from harness.engine.loop import TrialListener
from harness.engine.tables import Tables
from harness.engine.trial import run_trial
from harness.scenario import load_suite
from harness.specs import Component, TrialSpec
from harness.testing import check_lookahead
from plugins.searchers import _ahead, _prefetch, _visited
from plugins.searchers import _hooke_jeeves_kernel as hj_kernel
from plugins.searchers import _rrhc_kernel as kernel
from plugins.searchers._prefetch import prefetch, prefetch2
from plugins.searchers.hooke_jeeves import HookeJeeves
from plugins.searchers.rrhc import RandomRestartHillClimbing
from plugins.searchers.tabu import TabuSearch

REGISTRY = load_registry()
# the fixture counts lookaheads across examples; each example compares only its own
SETTINGS = settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
OPTIONS = [
    {"neighbourhood": n, "memory": m, "warm_start": w}
    for n, m, w in itertools.product(("axis", "full"), (False, True), (False, True))
]


class Quiet(TrialListener):
    """A recorder that keeps nothing: attaching it makes the trial step as it always did."""

    def __init__(self) -> None:
        self.batches = 0

    def batch(self, cycle, batch, costs, rollout) -> None:
        self.batches += 1


class QuietDrive(Quiet):
    """The same for a closed-loop drive (a drive listener has these hooks too)."""

    def drive_start(self, context) -> None: ...

    def step(self, step, pose, cycle) -> None: ...

    def executed(self, step, result, path) -> None: ...


@pytest.fixture
def lookaheads(monkeypatch):
    """How many trials rrhc computed ahead: a comparison that never took the fast path
    would compare the stepwise code with itself."""
    calls = []
    for cls in (RandomRestartHillClimbing, TabuSearch, HookeJeeves):

        def spy(self, oracle, budget, original=cls.lookahead):
            calls.append(oracle.mode)
            return original(self, oracle, budget)

        monkeypatch.setattr(cls, "lookahead", spy)
    return calls


#: the bowl trials the computed-ahead climbers are checked on
BOWL_TRIALS = given(
    ndim=st.integers(1, 4),
    ndiv=st.integers(0, 4),
    f=st.sampled_from([1, 3, 6]),
    budget=st.integers(1, 3000),
    stop=st.sampled_from(["targets", "budget"]),
    seed=st.integers(0, 2**16),
)


def bowl_cell(ndim, ndiv, *, f=3, targets=("global",), budget=400, stop="targets", table=False):
    return helpers.bowl_cell(
        ndim, ndiv, f=f, targets=targets, budget=budget, suite="fast", scenario="fast",
        stop=stop, evaluation="table" if table else "auto",
    )  # fmt: skip


def robot_cell(budget, stop="targets"):
    """The robot in a corridor at coarse control (6561 configurations): tabulated."""
    return helpers.robot_cell(
        world={"preset": "wide", "length": 3.0, "resolution": 0.001},
        targets=("global", 0.5), budget=budget, suite="fast", stop=stop,
    )  # fmt: skip


def both(spec: TrialSpec, tables=None) -> tuple[dict, dict]:
    """The trial unrecorded (computed ahead) and recorded (stepwise), without wall times."""
    out = []
    for listener in (None, Quiet()):
        result = run_trial(spec, REGISTRY, listener, tables).to_json()
        assert result["error"] is None, result["error"]
        result.pop("wall_s")
        out.append(result)
    return out[0], out[1]


@pytest.mark.parametrize(
    "options", OPTIONS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items())
)
@pytest.mark.parametrize("table", [False, True], ids=["separable", "table"])
@SETTINGS
@BOWL_TRIALS
def test_computed_ahead_is_the_stepwise_trial(
    lookaheads, options, table, ndim, ndiv, f, budget, stop, seed
):
    cell = (ndim, ndiv, f, budget, stop, table)
    fast = fast_is_stepwise(lookaheads, Component("rrhc", options), cell, seed)
    assert fast["cycles"] >= 1 and fast["trace"]


def fast_is_stepwise(lookaheads, searcher: Component, cell: tuple, seed: int) -> dict:
    """The bowl ``cell`` (ndim, ndiv, f, budget, stop, table) computed ahead and stepwise by
    ``searcher``: the fast path ran and gave the stepwise trial; that trial."""
    ndim, ndiv, f, budget, stop, table = cell
    if searcher.options.get("neighbourhood") == "full" and ndim > 3:
        ndim = 3
    cell = bowl_cell(
        ndim, ndiv, f=f, targets=("global", 0.5), budget=budget, stop=stop, table=table
    )
    spec = TrialSpec(cell, searcher, seed % 7, seed)
    before = len(lookaheads)
    fast, stepwise = both(spec, Tables(cache_dir=False) if table else None)
    assert lookaheads[before:] == ["table" if table else "separable"]  # the fast path ran
    assert fast == stepwise
    return fast


#: the searchers whose kernels prefetch table costs (rrhc: its axis sweeps), by option
PREFETCHING = [("rrhc", o) for o in OPTIONS[:4]] + [
    ("hooke-jeeves", {}),
    ("hooke-jeeves", {"probe": "both", "step": 3}),
]


@pytest.mark.parametrize(("name", "options"), PREFETCHING, ids=str)
@SETTINGS
@BOWL_TRIALS
def test_prefetching_every_table_read_is_the_stepwise_trial(
    lookaheads, monkeypatch, name, options, ndim, ndiv, f, budget, stop, seed
):
    # the tables here are small, so (without memory) the kernels would not prefetch: make them
    monkeypatch.setattr(_prefetch, "FAR_TABLE_BYTES", -1)
    hinted = []
    cls = {"rrhc": kernel.Ahead, "hooke-jeeves": hj_kernel.Ahead}[name]
    original = cls.ask

    def spy(self):
        hinted.append(self.hint)
        return original(self)

    monkeypatch.setattr(cls, "ask", spy)
    fast_is_stepwise(
        lookaheads, Component(name, options), (ndim, ndiv, f, budget, stop, True), seed
    )
    assert hinted and all(hinted)


def test_a_prefetch_changes_no_value():
    @numba.njit
    def touch(flat, rows):
        for i in range(flat.shape[0]):
            prefetch(flat, i)
        for i in range(rows.shape[0]):
            prefetch2(rows, i, rows.shape[1] - 1)
        return flat.sum() + rows.sum()

    flat, rows = np.arange(100.0), np.arange(50, dtype=np.int64).reshape(10, 5)
    before = flat.copy(), rows.copy()
    assert touch(flat, rows) == before[0].sum() + before[1].sum()
    assert np.array_equal(flat, before[0]) and np.array_equal(rows, before[1])


@pytest.mark.parametrize("memory", [False, True])
@pytest.mark.parametrize("ndim", [5, 6])
def test_long_censored_climbs_at_ndim_5_and_6_are_the_stepwise_trial(lookaheads, ndim, memory):
    # the bench's landscape (Eq. 1, f 6, ndiv 6): many chunks, restarts drawn block by block
    cell = bowl_cell(ndim, 6, f=6, targets=(-1.0,), budget=60_000, stop="budget")
    fast, stepwise = both(TrialSpec(cell, Component("rrhc", {"memory": memory}), 0, 3))
    assert lookaheads == ["separable"]
    assert fast == stepwise and fast["cycles"] == 60_000


@pytest.mark.parametrize("options", [{}, {"memory": True}, {"neighbourhood": "full"}], ids=str)
@pytest.mark.parametrize("budget", [1, 37, 5000])
def test_the_robot_table_is_the_stepwise_trial(lookaheads, options, budget):
    spec = TrialSpec(robot_cell(budget), Component("rrhc", options), 1, 8)
    fast, stepwise = both(spec, Tables(cache_dir=False))
    assert lookaheads == ["table"]
    assert fast == stepwise


@pytest.mark.parametrize("options", OPTIONS[:4], ids=str)  # axis: each option, warm or not
def test_memory_runs_the_space_out_exactly(lookaheads, options):
    # a space of 27: memory's restarts fall back to drawing from what is left, then exhaust
    cell = bowl_cell(3, 1, f=1, targets=(-1.0,), budget=400, stop="budget")
    fast, stepwise = both(TrialSpec(cell, Component("rrhc", options), 0, 5))
    assert lookaheads == ["separable"]
    assert fast == stepwise
    assert fast["exhausted"] == options["memory"]
    if options["memory"]:
        assert fast["distinct"] == fast["cycles"] == 27


TABU_OPTIONS = [
    {},
    {"neighbourhood": "full"},
    {"tenure": 1, "patience": 1},
    {"tenure": 2, "patience": 9},
    {"tenure": 40, "patience": 3},
]


@pytest.mark.parametrize("options", TABU_OPTIONS, ids=str)
@pytest.mark.parametrize("table", [False, True], ids=["separable", "table"])
@SETTINGS
@BOWL_TRIALS
def test_tabu_computed_ahead_is_the_stepwise_trial(
    lookaheads, options, table, ndim, ndiv, f, budget, stop, seed
):
    fast_is_stepwise(
        lookaheads, Component("tabu", options), (ndim, ndiv, f, budget, stop, table), seed
    )


HJ_OPTIONS = [
    {},
    {"probe": "both"},
    {"step": 1},
    {"step": 1, "probe": "both"},
    {"step": 3},
    {"step": 5, "probe": "both"},
]


@pytest.mark.parametrize("options", HJ_OPTIONS, ids=str)
@pytest.mark.parametrize("table", [False, True], ids=["separable", "table"])
@SETTINGS
@BOWL_TRIALS
def test_hooke_jeeves_computed_ahead_is_the_stepwise_trial(
    lookaheads, options, table, ndim, ndiv, f, budget, stop, seed
):
    fast_is_stepwise(
        lookaheads, Component("hooke-jeeves", options), (ndim, ndiv, f, budget, stop, table), seed
    )


#: the stepped climbers computed ahead besides rrhc, with the options their long runs take
LONG_RUNS = [
    Component("tabu"),
    Component("hooke-jeeves", {"probe": "sequential"}),
    Component("hooke-jeeves", {"probe": "both"}),
]


@pytest.mark.parametrize("searcher", LONG_RUNS, ids=lambda c: c.label)
@pytest.mark.parametrize("ndim", [5, 6])
def test_long_walks_at_ndim_5_and_6_are_the_stepwise_trial(lookaheads, ndim, searcher):
    # many chunks, each cut between two asks anywhere in the search, restarts block by block
    cell = bowl_cell(ndim, 6, f=6, targets=(-1.0,), budget=60_000, stop="budget")
    fast, stepwise = both(TrialSpec(cell, searcher, 0, 3))
    assert lookaheads == ["separable"]
    assert fast == stepwise and fast["cycles"] == 60_000


@pytest.mark.parametrize("name", ["tabu", "hooke-jeeves"])
def test_the_robot_table_is_the_stepwise_climb(lookaheads, name):
    spec = TrialSpec(robot_cell(5000), Component(name), 1, 8)
    fast, stepwise = both(spec, Tables(cache_dir=False))
    assert lookaheads == ["table"]
    assert fast == stepwise


@pytest.mark.parametrize(
    "cls, name, options",
    [(TabuSearch, "tabu", o) for o in TABU_OPTIONS]
    + [(HookeJeeves, "hooke-jeeves", o) for o in HJ_OPTIONS],
    ids=str,
)
def test_the_contract_kit_checks_lookahead(cls, name, options):
    check_lookahead(cls, options, name=name)


DRIVE = suite(
    "fast", 1, 3,
    drive(cycles_per_step=60, max_steps=3, length=3.5, searchers=(
        '[{ name = "rrhc", warm_start = true }, "rrhc", { name = "rrhc", memory = true }, "tabu"]'
    )),
)  # fmt: skip


def _no_times(value):
    if isinstance(value, dict):
        return {
            k: _no_times(v)
            for k, v in value.items()
            if k not in ("wall_s", "table_s", "wall_s_per_step")
        }
    if isinstance(value, list):
        return [_no_times(v) for v in value]
    return value


def test_a_drive_computed_ahead_is_the_stepwise_drive(tmp_path, lookaheads):
    # every step tabulated at the pose, the searcher rebuilt and (warm) warm-started each step
    path = tmp_path / "drive.toml"
    path.write_text(DRIVE)
    specs = load_suite(path, REGISTRY).trial_specs()
    assert len(specs) == 4
    for spec in specs:
        before = len(lookaheads)
        fast = run_drive(spec, REGISTRY).to_json()
        steps = len(fast["drive"]["step_records"])
        assert steps == 3 and lookaheads[before:] == ["table"] * steps
        stepwise = run_drive(spec, REGISTRY, QuietDrive()).to_json()
        assert len(lookaheads) == before + steps  # recorded: no lookahead
        assert fast["error"] is None
        assert _no_times(fast) == _no_times(stepwise)


def test_a_recorded_trial_steps_and_keeps_every_candidate(lookaheads):
    cell = bowl_cell(3, 4, f=3, targets=(-1.0,), budget=500, stop="budget")
    spec = TrialSpec(cell, Component("rrhc"), 0, 1)
    quiet = Quiet()
    run_trial(spec, REGISTRY, quiet)
    assert lookaheads == [] and quiet.batches > 40  # one batch per sweep, as always


def test_the_oracle_costs_rows_as_the_trial_loop_does():
    rng = np.random.default_rng(4)
    space = ControlSpace(9, 3)  # over numpy's 8-way pairwise blocks: the order shows
    heuristic = REGISTRY.get("heuristic", "bowl-cosine").factory(space, rng, None, f=6)
    simulator = REGISTRY.get("simulator", "identity").factory(space, None)
    batch = space.sample(rng, 5000)
    separable = Evaluation(space, heuristic, simulator, ("h", "s"))
    small = ControlSpace(3, 3)
    table = Evaluation(small, heuristic, simulator, ("h", "s"), rng.random(small.n_config))
    for ev, rows in ((separable, batch), (table, small.sample(rng, 500))):
        _, costs, _ = ev.checked(rows)
        oracle = ev.oracle()
        assert oracle.mode == ev.mode
        assert np.array_equal(oracle.costs(rows), costs)
    direct = Evaluation(space, object(), simulator, ("h", "s"))
    assert direct.mode == "direct" and direct.oracle() is None


@pytest.mark.parametrize("bitgen", [np.random.PCG64, np.random.MT19937, np.random.Philox])
@pytest.mark.parametrize(("ndim", "ndiv"), [(1, 0), (3, 3), (5, 6), (6, 20)])
def test_restart_points_drawn_in_blocks_are_the_single_draws(bitgen, ndim, ndiv):
    space = ControlSpace(ndim, ndiv)
    one, block = np.random.Generator(bitgen(7)), np.random.Generator(bitgen(7))
    singles = np.concatenate([space.sample(one, 1) for _ in range(33)])
    assert np.array_equal(_ahead.draw_starts(block, space, 33), singles)
    assert one.integers(2**62) == block.integers(2**62)  # and the generator is where it was


def test_costs_told_that_differ_from_the_oracle_fail_the_trial():
    space = ControlSpace(2, 3)
    terms = np.random.default_rng(0).random((2, space.n_per_dim))
    oracle = CostOracle("separable", space.n_per_dim, terms, np.empty(0))
    searcher = RandomRestartHillClimbing(space, np.random.default_rng(1))
    searcher.lookahead(oracle, 100)
    batch = searcher.ask()
    searcher.tell(batch, oracle.costs(batch))  # the oracle's own costs: accepted
    batch = searcher.ask()
    with pytest.raises(ValueError, match="differ from the costs lookahead computed"):
        searcher.tell(batch, oracle.costs(batch) + 1e-12)


def test_memory_last_resort_draws_replay_the_generator_exactly(monkeypatch):
    # tiny spaces run out within a few climbs: after 64 draws of seen points rrhc draws
    # from what is left; the rows proposed (not just the trial's summary) must match
    falls = []
    original = kernel.Ahead._fall_back

    def spy(self):
        falls.append(int(self.ist[kernel.SPOS]))
        return original(self)

    monkeypatch.setattr(kernel.Ahead, "_fall_back", spy)
    # 81 and 125 configurations: with one or two left, 64 draws of seen ones are likely
    spaces = [{"ndim": 2, "ndiv": 3}, {"ndim": 4, "ndiv": 1}, {"ndim": 3, "ndiv": 2}]
    for seed in range(4):
        check_lookahead(
            RandomRestartHillClimbing, {"memory": True}, name="rrhc", spaces=spaces, seed=seed
        )
    assert len(falls) > 30 and len(set(falls)) > 10  # at many positions inside a block


@pytest.mark.parametrize("options", OPTIONS, ids=str)
def test_the_contract_kit_checks_lookahead_against_stepping(options):
    check_lookahead(RandomRestartHillClimbing, options, name="rrhc")


def test_the_contract_kit_catches_a_lookahead_that_proposes_other_rows(monkeypatch):
    monkeypatch.setattr(_ahead, "FIRST_STARTS", 1)
    real = _ahead.draw_starts
    # a subtle break: the second restart point of every block is drawn twice
    monkeypatch.setattr(
        _ahead, "draw_starts", lambda rng, space, m: np.repeat(real(rng, space, m), 2, axis=0)
    )
    with pytest.raises(AssertionError, match="lookahead"):
        check_lookahead(RandomRestartHillClimbing, {}, name="rrhc")


# ------------------------------------------------------------------ memory's seen set


@pytest.fixture(params=["direct", "hashed"])
def storage(request, monkeypatch):
    """Both storages of the seen set on every space: hashed from a table of 2 pairs (so it
    grows many times), or direct (the default for all but the largest spaces here)."""
    if request.param == "hashed":
        monkeypatch.setattr(_visited, "DIRECT_WORDS", 0)
        monkeypatch.setattr(_visited, "FIRST_CAP", 2)
    return request.param


@numba.njit
def _mark_all(bits, hashed, layout, rows, seen_before):  # the kernel's calls, row by row
    new_cells = 0
    for i in range(rows.shape[0]):
        cell, bit = _visited.cell_bit(rows, i, layout)
        s = _visited.word_slot(bits, cell, hashed)
        seen_before[i] = _visited.is_seen(bits, s, bit)
        new_cells += _visited.mark(bits, s, cell, bit, hashed)
    return new_cells


@numba.njit
def _seen_all(bits, hashed, layout, rows, out):
    for i in range(rows.shape[0]):
        cell, bit = _visited.cell_bit(rows, i, layout)
        out[i] = _visited.is_seen(bits, _visited.word_slot(bits, cell, hashed), bit)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ndim=st.integers(1, 9),
    ndiv=st.integers(0, 6),
    n=st.integers(1, 400),
    seed=st.integers(0, 2**16),
    hashed=st.booleans(),
)
def test_the_seen_set_holds_exactly_what_was_marked(ndim, ndiv, n, seed, hashed):
    space = ControlSpace(ndim, ndiv)
    layout = _visited.cell_layout(space)
    # every configuration has its own (cell, bit), and a cell at most 2**CELL_BITS of them
    shift = layout[_visited.SHIFT]
    assert shift.min() >= 0 and shift.sum() <= _visited.CELL_BITS
    assert np.all(layout[_visited.NCELL] << shift >= space.n_per_dim)
    visited = _visited.Visited(space)
    if hashed:
        visited.direct = False
        visited.bits = np.zeros((2, visited.bits.shape[1]), dtype=np.int64)
    rng = np.random.default_rng(seed)
    rows = space.sample(rng, n)
    rows = np.concatenate([rows, rows[rng.integers(n, size=n // 3)]])  # some twice
    codes = space.flat(rows)
    cells = 0
    before = np.zeros(len(rows), dtype=np.bool_)
    for lo in range(0, len(rows), 7):  # in batches, growing the hash table between them
        if visited.full(cells, 7):
            visited.grow(cells, 7)
        cells += _mark_all(
            visited.bits, not visited.direct, layout, rows[lo : lo + 7], before[lo : lo + 7]
        )
    first = np.zeros(len(rows), dtype=np.bool_)
    first[np.unique(codes, return_index=True)[1]] = True
    assert np.array_equal(before, ~first)  # seen exactly when marked before
    distinct = np.unique(codes)
    assert np.array_equal(np.sort(visited.codes(len(distinct))), distinct)
    others = space.sample(rng, 300)
    found = np.zeros(len(others), dtype=np.bool_)
    _seen_all(visited.bits, not visited.direct, layout, others, found)
    assert np.array_equal(found, np.isin(space.flat(others), distinct))
    if hashed:
        assert cells == int(np.count_nonzero(visited.bits[:, 0]))


@pytest.mark.parametrize("options", OPTIONS[2:4] + OPTIONS[6:], ids=str)  # memory on
@pytest.mark.parametrize("table", [False, True], ids=["separable", "table"])
@SETTINGS
@BOWL_TRIALS
def test_memory_hashed_is_the_stepwise_trial(
    lookaheads, storage, options, table, ndim, ndiv, f, budget, stop, seed
):
    fast_is_stepwise(
        lookaheads, Component("rrhc", options), (ndim, ndiv, f, budget, stop, table), seed
    )


@pytest.mark.parametrize(("ndim", "ndiv"), [(7, 1), (8, 1), (6, 2), (1, 8)])
def test_memory_on_cells_of_every_shape_is_the_stepwise_trial(lookaheads, storage, ndim, ndiv):
    # dimensions left out of the cells (ndim > 6), a whole word per cell (ndim 6), a cell
    # along one dimension only (ndim 1), with a budget that nearly runs the space out
    cell = bowl_cell(ndim, ndiv, f=6, targets=(-1.0,), budget=4000, stop="budget")
    fast, stepwise = both(TrialSpec(cell, Component("rrhc", {"memory": True}), 0, 11))
    assert lookaheads == ["separable"]
    assert fast == stepwise and fast["distinct"] == fast["cycles"]


def test_memory_hashed_runs_the_space_out_exactly(lookaheads, storage, monkeypatch):
    falls = []
    original = kernel.Ahead._fall_back

    def spy(self):
        falls.append(1)
        return original(self)

    monkeypatch.setattr(kernel.Ahead, "_fall_back", spy)
    for seed in range(3):
        cell = bowl_cell(3, 2, f=1, targets=(-1.0,), budget=400, stop="budget")
        fast, stepwise = both(TrialSpec(cell, Component("rrhc", {"memory": True}), 0, seed))
        assert fast == stepwise and fast["exhausted"] and fast["distinct"] == 125
    assert lookaheads == ["separable"] * 3 and falls
