"""The searcher checks: driven on small spaces and landscapes, through the real trial loop,
with ``lookahead`` and exact run lengths held to stepping and to simulation."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import random
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from harness.engine.evaluation import CostOracle
from harness.registry.registry import (
    PluginError,
    Registration,
    Registry,
)
from harness.space import ControlSpace
from harness.testing import common
from harness.testing.common import (
    DEFAULT_CYCLES,
    HARNESS_BUDGETS,
    LANDSCAPES,
    SMALL_SPACES,
    ContractIdentity,
    ContractLandscape,
    Landscape,
    _call,
    _deadline,
    _fail,
    _jsonable,
    _label,
    _space_label,
)


@dataclasses.dataclass
class _Drive:
    batches: list[np.ndarray]
    events: list[str]  # canonical JSON of every event, in order
    proposed: np.ndarray  # flat indices of every proposal
    exhausted: bool


def _event_fields(ev: Any, where: str) -> tuple[str, dict]:
    kind = getattr(ev, "kind", None)
    data = getattr(ev, "data", None)
    if not isinstance(kind, str) or not kind:
        raise _fail(where, f"event {ev!r} has no str kind; emit Event(kind: str, data: dict)")
    if not isinstance(data, dict):
        raise _fail(where, f"event {kind!r} has data {data!r}; expected a dict")
    _jsonable(data, f"event {kind!r} data {data!r}", where)
    return kind, data


def _index_field(data: dict, key: str, kind: str, space: ControlSpace, where: str) -> np.ndarray:
    value = data.get(key)
    arr = np.asarray(value) if isinstance(value, list) else None
    ok = (
        arr is not None
        and arr.shape == (space.ndim,)
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise _fail(
            where,
            f"event {kind!r} field {key!r} = {value!r}; expected a list of {space.ndim} ints "
            f"(an index vector, e.g. index.tolist())",
        )
    if not space.contains(arr):
        raise _fail(where, f"event {kind!r} field {key!r} = {value!r} lies outside the space")
    return arr


def _check_events(
    events: list, space: ControlSpace, land: Landscape, where: str, out: list[str]
) -> list[dict]:
    """Check event shapes; return the sweeps, which are checked against the next batch."""
    sweeps = []
    for ev in events:
        kind, data = _event_fields(ev, where)
        out.append(json.dumps([kind, data], sort_keys=True))
        if kind == "restart":
            _index_field(data, "at", kind, space, where)
        elif kind == "move":
            _index_field(data, "src", kind, space, where)
            dst = _index_field(data, "dst", kind, space, where)
            cost = data.get("cost")
            if not isinstance(cost, int | float) or isinstance(cost, bool):
                raise _fail(where, f"event 'move' field 'cost' = {cost!r}; expected a number")
            true = float(land(dst[None])[0])
            if not math.isclose(float(cost), true, rel_tol=1e-9, abs_tol=1e-12):
                raise _fail(
                    where,
                    f"event 'move' to {data['dst']} reports cost {cost!r}, but that "
                    f"configuration costs {true!r}",
                )
        elif kind == "sweep":
            _index_field(data, "src", kind, space, where)
            n, offset = data.get("n"), data.get("offset", 0)
            if not (isinstance(n, int) and isinstance(offset, int) and n >= 0 and offset >= 0):
                raise _fail(
                    where, f"event 'sweep' has n={n!r} offset={offset!r}; expected ints >= 0"
                )
            sweeps.append(data)
        elif kind == "level":
            for key in ("level", "divisions", "points"):
                if not isinstance(data.get(key), int):
                    raise _fail(
                        where, f"event 'level' field {key!r} = {data.get(key)!r}; expected an int"
                    )
    return sweeps


def _check_batch(batch: Any, space: ControlSpace, where: str) -> np.ndarray:
    if not isinstance(batch, np.ndarray):
        raise _fail(where, f"ask() returned {type(batch).__name__}; expected a numpy ndarray")
    if batch.ndim != 2 or batch.shape[1] != space.ndim:
        raise _fail(where, f"ask() returned shape {batch.shape}; expected (n, {space.ndim})")
    if batch.dtype != np.int64:
        raise _fail(where, f"ask() returned dtype {batch.dtype}; expected int64")
    inside = space.contains(batch)
    if not inside.all():
        row = int(np.argmin(inside))
        raise _fail(
            where,
            f"ask() proposed {batch[row].tolist()} (row {row}), outside the space "
            f"(indices run from 0 to {space.max_index})",
        )
    return batch


def _drive(
    label: str,
    factory: Callable,
    options: dict,
    space: ControlSpace,
    land: Landscape,
    seed: int,
    cycles: int,
    global_seed: int,
) -> _Drive:
    where = f"{label} on {_space_label(space)}, landscape {land.kind!r}"
    # a searcher that draws from numpy's or Python's global generator is not reproducible
    np.random.seed(global_seed)
    random.seed(global_seed)
    rng = np.random.default_rng(seed)
    searcher = _call(where, "the factory", factory, space, rng, **options)
    for method in ("ask", "tell", "pop_events"):
        if not callable(getattr(searcher, method, None)):
            raise _fail(where, f"the searcher has no {method}() method (subclass BaseSearcher)")
    batches, events, proposed = [], [], []
    used, exhausted, asks = 0, False, 0
    pending_sweeps: list[dict] = []
    while used < cycles:
        asks += 1
        step = f"{where}, ask #{asks}"
        batch = _check_batch(_call(step, "ask()", searcher.ask), space, step)
        pending_sweeps += _check_events(
            _call(step, "pop_events()", searcher.pop_events), space, land, step, events
        )
        batches.append(batch.copy())
        if len(batch) == 0:
            exhausted = True
            again = _call(step, "ask() after exhaustion", searcher.ask)
            if not (isinstance(again, np.ndarray) and again.shape == (0, space.ndim)):
                raise _fail(
                    step,
                    f"after an empty batch, ask() returned shape "
                    f"{getattr(again, 'shape', type(again).__name__)}; exhaustion is final: "
                    f"keep returning shape (0, {space.ndim})",
                )
            break
        for sw in pending_sweeps:
            if sw.get("offset", 0) + sw["n"] > len(batch):
                raise _fail(
                    step,
                    f"event 'sweep' says rows {sw.get('offset', 0)}.."
                    f"{sw.get('offset', 0) + sw['n']} of the next batch are neighbours, but the "
                    f"batch has {len(batch)} rows",
                )
        pending_sweeps = []
        proposed.append(space.flat(batch))
        used += len(batch)
        costs = land(batch)
        _call(step, f"tell() of the {len(batch)}-row batch it asked", searcher.tell, batch, costs)
        pending_sweeps += _check_events(
            _call(step, "pop_events()", searcher.pop_events), space, land, step, events
        )
    flat = np.concatenate(proposed) if proposed else np.empty(0, dtype=np.int64)
    return _Drive(batches, events, flat, exhausted)


def _compare_drives(a: _Drive, b: _Drive, where: str) -> None:
    for k, (x, y) in enumerate(zip(a.batches, b.batches, strict=False)):
        if x.shape != y.shape or not np.array_equal(x, y):
            raise _fail(
                where,
                f"not deterministic: with the same seed, ask #{k + 1} gave {x.tolist()[:4]}... "
                f"then {y.tolist()[:4]}...; draw every random number from the rng the factory "
                f"receives (never numpy's or Python's global generator)",
            )
    if len(a.batches) != len(b.batches):
        raise _fail(
            where,
            "not deterministic: two runs with the same seed asked different numbers of batches",
        )
    if a.events != b.events:
        pairs = zip(a.events, b.events, strict=False)
        k = next((i for i, (x, y) in enumerate(pairs) if x != y), min(len(a.events), len(b.events)))
        raise _fail(
            where, f"not deterministic: event #{k + 1} differs between two runs with the same seed"
        )


def _check_exhaustion(d: _Drive, space: ControlSpace, exhaustive: bool | None, where: str) -> None:
    counts = (
        np.bincount(d.proposed, minlength=space.n_config)
        if len(d.proposed)
        else np.zeros(space.n_config, dtype=int)
    )
    if exhaustive:
        if not d.exhausted:
            raise _fail(
                where,
                f"declared exhaustive, but it had not returned an empty batch after "
                f"{len(d.proposed)} proposals ({space.n_config} configurations)",
            )
        repeats = np.flatnonzero(counts > 1)
        if len(repeats):
            raise _fail(
                where,
                f"declared exhaustive, but proposed {space.unflat(repeats[0]).tolist()} "
                f"{counts[repeats[0]]} times (each configuration exactly once)",
            )
    if d.exhausted:
        missing = np.flatnonzero(counts == 0)
        if len(missing):
            raise _fail(
                where,
                f"exhausted (empty batch) after {len(d.proposed)} proposals without ever "
                f"proposing {space.unflat(missing[0]).tolist()} ({len(missing)} configurations "
                f"never proposed); a searcher that has more to try should restart instead",
            )


def _harness_registry(label: str, factory: Callable) -> Registry:
    reg = Registry()
    reg.entries["searcher"]["contract-subject"] = Registration(
        "searcher", "contract-subject", factory, label
    )
    reg.entries["heuristic"]["contract-landscape"] = Registration(
        "heuristic", "contract-landscape", ContractLandscape, "harness.testing"
    )
    reg.entries["simulator"]["contract-identity"] = Registration(
        "simulator", "contract-identity", ContractIdentity, "harness.testing"
    )
    return reg


def _check_through_loop(
    label: str, factory: Callable, options: dict, space: ControlSpace, seed: int
) -> None:
    from harness.engine.trial import run_trial
    from harness.specs import CellSpec, Component, Target, TrialSpec

    registry = _harness_registry(label, factory)
    counted: list[ContractLandscape] = []

    class Counting(ContractLandscape):
        def __init__(self, space, rng, world=None, *, landscape: str = "random") -> None:
            super().__init__(space, rng, world, landscape=landscape)
            counted.append(self)

    registry.entries["heuristic"]["contract-landscape"] = Registration(
        "heuristic", "contract-landscape", Counting, "harness.testing"
    )
    for budget in HARNESS_BUDGETS:
        cell = CellSpec(
            suite="contract",
            scenario="contract",
            cell={},
            space=space.describe(),
            simulator=Component("contract-identity"),
            heuristic=Component("contract-landscape", {"landscape": "random"}),
            world=None,
            targets=(Target(-math.inf),),
            budget=budget,
            stop="budget",
        )
        spec = TrialSpec(cell, Component("contract-subject", dict(options)), 0, seed)
        where = f"{label} through the trial loop on {_space_label(space)}, budget {budget}"
        try:
            with _deadline(common.TIMEOUT_S * 3, where, "the trial"):
                result = run_trial(spec, registry)
        except PluginError as err:
            raise _fail(where, str(err)) from err
        evaluated = counted[-1].evaluated
        if result.cycles > budget:
            raise _fail(where, f"the trial used {result.cycles} cycles, over its budget")
        if not result.exhausted and result.cycles != budget:
            raise _fail(where, f"the trial stopped at {result.cycles} cycles without exhausting")
        if evaluated < result.cycles:
            raise _fail(where, f"{result.cycles} cycles counted but only {evaluated} evaluated")


def check_searcher(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    spaces: Sequence[ControlSpace | dict] | None = None,
    landscapes: Sequence[str] = LANDSCAPES,
    cycles: int = DEFAULT_CYCLES,
    exhaustive: bool | None = None,
    seed: int = 0,
    through_loop: bool = True,
) -> None:
    """Check a searcher factory ``factory(space, rng, **options)`` against the protocol.

    ``exhaustive=True`` demands that on every space the searcher proposes each
    configuration exactly once and then returns an empty batch (grid refinement, random
    without replacement); the drive is then long enough to get there. ``None`` (default)
    accepts any searcher but demands that one which does exhaust has proposed every
    configuration. Raises :class:`AssertionError` with a precise message.
    """
    options = dict(options or {})
    label = _label("searcher", name or getattr(factory, "__name__", repr(factory)), options)
    for sp in spaces if spaces is not None else SMALL_SPACES:
        space = sp if isinstance(sp, ControlSpace) else ControlSpace(**sp)
        n = cycles
        if exhaustive:
            n = max(cycles, space.n_config + 1)
        for kind in landscapes:
            land = Landscape(space, kind, seed)
            where = f"{label} on {_space_label(space)}, landscape {kind!r}"
            first = _drive(label, factory, options, space, land, seed, n, global_seed=1)
            second = _drive(label, factory, options, space, land, seed, n, global_seed=2)
            _compare_drives(first, second, where)
            _check_exhaustion(first, space, exhaustive, where)
        if through_loop:
            _check_through_loop(label, factory, options, space, seed)
        _check_exact_visits(label, factory, options, space, seed)
    check_lookahead(factory, options, name=name, spaces=spaces, cycles=cycles, seed=seed)


def _oracles(space: ControlSpace, land: Landscape) -> list[CostOracle]:
    """The kit's landscape as the harness would offer it: a table, and (bowl) separable terms
    that add, dimension 0 first, to the landscape's own integer sums."""
    npd = space.n_per_dim
    every = space.unflat(np.arange(space.n_config, dtype=np.int64))
    out = [CostOracle("table", npd, np.empty((0, 0)), np.ascontiguousarray(land(every)))]
    if land.kind == "bowl":
        terms = (np.arange(npd)[None, :] - land.centre[:, None]) ** 2
        out.append(CostOracle("separable", npd, terms.astype(np.float64), np.empty(0)))
    return out


def _rows(searcher: Any, land: Landscape, budget: int, where: str) -> tuple[np.ndarray, bool]:
    """The rows the trial loop would count, up to ``budget``, and whether it exhausted."""
    rows, used = [], 0
    while used < budget:
        batch = _check_batch(_call(where, "ask()", searcher.ask), searcher.space, where)
        _call(where, "pop_events()", searcher.pop_events)
        if len(batch) == 0:
            return np.concatenate(rows) if rows else batch, True
        rows.append(batch[: budget - used])
        used += len(rows[-1])
        if used < budget:
            _call(where, "tell()", searcher.tell, batch, land(batch))
            _call(where, "pop_events()", searcher.pop_events)
    return np.concatenate(rows), False


def check_lookahead(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    spaces: Sequence[ControlSpace | dict] | None = None,
    cycles: int = DEFAULT_CYCLES,
    seed: int = 0,
) -> None:
    """A searcher offering ``lookahead(oracle, budget)`` proposes exactly the rows, in the same
    order, with it as without it (stepping through ask/tell), up to any budget and through
    exhaustion; with ``warm(plan)`` too when it has one. A searcher without ``lookahead``
    passes at once. :func:`check_searcher` calls this.
    """
    options = dict(options or {})
    label = _label("searcher", name or getattr(factory, "__name__", repr(factory)), options)
    for sp in spaces if spaces is not None else SMALL_SPACES:
        space = sp if isinstance(sp, ControlSpace) else ControlSpace(**sp)
        where = f"{label} on {_space_label(space)}"
        probe = _call(where, "the factory", factory, space, np.random.default_rng(seed), **options)
        if not callable(getattr(probe, "lookahead", None)):
            return
        warms = [None, space.sample(np.random.default_rng([seed, 7]), 1)[0]]
        if not callable(getattr(probe, "warm", None)):
            warms = [None]
        for kind, budget, warm in itertools.product(LANDSCAPES, (7, cycles), warms):
            land = Landscape(space, kind, seed)
            for oracle in _oracles(space, land):
                at = f"{where}, landscape {kind!r} as a {oracle.mode} oracle, budget {budget}" + (
                    "" if warm is None else f", warm({warm.tolist()})"
                )
                got = []
                for ahead in (False, True):
                    rng = np.random.default_rng(seed)
                    searcher = _call(at, "the factory", factory, space, rng, **options)
                    if warm is not None:
                        _call(at, "warm(plan)", searcher.warm, warm.copy())
                    if ahead:
                        _call(at, "lookahead(oracle, budget)", searcher.lookahead, oracle, budget)
                    got.append(_rows(searcher, land, budget, at))
                (stepped, s_out), (looked, l_out) = got
                if stepped.shape != looked.shape or not np.array_equal(stepped, looked):
                    pairs = enumerate(zip(stepped, looked, strict=False))
                    k = next(
                        (i for i, (a, b) in pairs if not (a == b).all()),
                        min(len(stepped), len(looked)),
                    )
                    raise _fail(
                        at,
                        f"with lookahead the searcher proposed other rows than stepping: row "
                        f"{k} is {looked[k].tolist() if k < len(looked) else 'missing'}, "
                        f"stepping proposed {stepped[k].tolist() if k < len(stepped) else 'none'} "
                        f"({len(looked)} and {len(stepped)} rows); lookahead must compute the "
                        f"same proposals as ask/tell",
                    )
                if s_out != l_out:
                    raise _fail(at, f"exhausted {l_out} with lookahead, {s_out} stepping")


# ------------------------------------------------------------------- exact run lengths

EXACT_TRIALS = 300  # trials each way when an exact run length is equal in distribution


def _simulated_visits(searcher, space: ControlSpace, costs, rank, stop_rows: int, budget: int):
    """Drive ``searcher`` on ``costs`` (by flat code) and note its first proposals of the
    marked configurations (``rank``: flat code -> row); ``(cycles, rows, end, distinct)``."""
    cycles, visits, seen, proposed = 0, [], set(), set()
    while cycles < budget:
        batch = np.asarray(searcher.ask()).reshape(-1, space.ndim)
        if not len(batch):
            break
        flats = space.flat(batch).tolist()
        for f in flats:
            cycles += 1
            proposed.add(f)
            row = rank.get(f)
            if row is not None and row not in seen:
                seen.add(row)
                visits.append((cycles, row))
                if row < stop_rows:
                    return visits, cycles, len(proposed)
            if cycles >= budget:
                return visits, cycles, len(proposed)
        searcher.tell(batch, costs[space.flat(batch)])
    return visits, cycles, len(proposed)


def _check_exact_visits(
    label: str, factory: Callable, options: dict, space: ControlSpace, seed: int
) -> None:
    """A searcher offering ``exact_visits`` (harness.ExactRun) against its own simulation:
    equal trial by trial (law "trial") or, over EXACT_TRIALS trials, in distribution."""
    probe = _call(label, "the factory", factory, space, np.random.default_rng(seed), **options)
    if not callable(getattr(probe, "exact_visits", None)) or not space.flat_fits:
        return
    where = f"{label} exact_visits() on {_space_label(space)}"
    costs = np.random.default_rng([seed, 17]).random(space.n_config)
    order = np.argsort(costs, kind="stable")
    budget = 20 * space.n_config
    sims, exacts, law = [], [], "trial"
    for k in range(EXACT_TRIALS):
        marked = order[: 1 + k % max(1, min(8, space.n_config // 4))]  # K from 1 to 8
        stop_rows = 1 + (k // 8) % len(marked)
        rank = {int(f): i for i, f in enumerate(marked.tolist())}
        searcher = factory(space, np.random.default_rng([seed, k]), **options)
        with _deadline(common.TIMEOUT_S, where, "the simulated search"):
            sim = _simulated_visits(searcher, space, costs, rank, stop_rows, budget)
        fresh = factory(space, np.random.default_rng([seed, k]), **options)
        run = _call(
            where, "exact_visits", fresh.exact_visits, space.unflat(marked), stop_rows, budget
        )
        law = run.law
        if law not in ("trial", "distribution"):
            raise _fail(where, f'law must be "trial" or "distribution", got {law!r}')
        cyc, rows = np.asarray(run.cycles).tolist(), np.asarray(run.rows).tolist()
        if len(cyc) != len(rows):
            raise _fail(where, f"{len(cyc)} cycles but {len(rows)} rows")
        exact_visits = list(zip(cyc, rows, strict=True))
        first = {}
        for c, r in exact_visits:
            first.setdefault(r, c)
        exact = (sorted((c, r) for r, c in first.items()), int(run.end), int(run.distinct))
        if law == "trial":
            if exact != (sim[0], sim[1], sim[2]):
                raise _fail(
                    where,
                    f"trial {k} (K = {len(marked)}): exact visits {exact[0][:5]}, end {exact[1]}, "
                    f"distinct {exact[2]}; simulated {sim[0][:5]}, end {sim[1]}, "
                    f"distinct {sim[2]}",
                )
            if k >= 20:  # a fixed order: a few trials say it all
                return
        sims.append(sim[1])
        exacts.append(exact[1])
    a, b = np.array(sims, dtype=float), np.array(exacts, dtype=float)
    from scipy import stats

    half = 4 * math.hypot(a.std(), b.std()) / math.sqrt(len(a))
    p = stats.ks_2samp(a, b).pvalue
    if abs(a.mean() - b.mean()) > max(half, 0.5) or p < 1e-4:
        raise _fail(
            where,
            f"over {len(a)} trials the exact run lengths (mean {b.mean():.4g}) and the "
            f"simulated ones (mean {a.mean():.4g}) differ in distribution (KS p = {p:.2g})",
        )
