"""The plugin contract kit: the checks every registered plugin passes, importable by anyone.

A plugin author runs the same checks as hillbench's own contract test, from pytest::

    from harness.testing import check_searcher, check_heuristic

    def test_my_searcher_keeps_the_contract():
        check_searcher(MySearcher, {"step": 2})

    def test_my_heuristic_keeps_the_contract():
        check_heuristic(MyHeuristic)

Each ``check_*`` function raises :class:`AssertionError` with a message that names the
plugin, its options, the space and what went wrong, and returns ``None`` when the plugin
keeps the contract. :func:`run_contract` runs the right checks for a
:class:`~harness.registry.Registration` and returns the failures as strings; it is what
``hillbench plugins --check`` prints.

What is checked (see ``docs/plugins.md`` for the protocols themselves):

- searcher: every ``ask()`` returns an int64 ``ndarray`` of shape ``(n, ndim)`` inside the
  space; ``tell`` accepts every batch it asked (on landscapes with random costs, a single
  bowl and a flat plateau); events are
  ``Event``-like with a ``str`` kind and JSON-able data, and the standard kinds carry
  their fields (``move`` costs agree with the costs told); the same seed gives the same
  batches and events even when numpy's and Python's global generators differ; an empty
  batch has shape ``(0, ndim)`` and stays empty, and a searcher that exhausts has proposed
  every configuration (``exhaustive=True``: exactly once each); through the real trial
  loop the cycles used equal the budget (or the configurations proposed, when exhausted)
  and equal the evaluations made; a searcher offering ``lookahead`` proposes the same rows
  with it as stepping (:func:`check_lookahead`).
- heuristic: ``cost`` returns a finite float64 array of shape ``(n,)`` for batches of
  several sizes; row ``k`` of a batch costs what it costs alone; the same seed gives the
  same instance and costs; ``global_minimum``, ``count_at_most`` and ``instance``, when
  present, agree with a full enumeration of a small space and are JSON-able; a heuristic
  that declares ``separable_terms()`` returns a ``(ndim, 2**ndiv + 1)`` array whose sums,
  added left to right as the harness adds them, equal ``cost`` to the bit.
- simulator: ``rollout`` returns a ``Rollout`` with ``controls`` ``(n, ndim)`` and, when
  present, ``positions`` ``(n, p, 2)``, ``headings`` ``(n, p)``, ``travel`` ``(p,)`` or
  ``(n, p)``, all finite; rows are independent; it is deterministic.
- world: the same seed gives the same ``describe()``, which is JSON-able.

A plugin class can carry a ``contract`` dict to tell :func:`run_contract` how to check it:
``cases`` (searchers: a list of ``{"options": {...}, "exhaustive": bool}``), ``spaces`` (a
list of ``ControlSpace`` keyword dicts), ``cycles`` (searchers: cycles per drive),
``members`` (families: the members to check), ``world`` and ``simulator`` (heuristics and
simulators: the names, or ``{"name": ..., **options}``, of the parts to pair with).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
import random
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from harness.engine.alarm import alarm
from harness.engine.evaluation import CostOracle, Evaluation
from harness.errors import raised_at
from harness.protocols import Rollout
from harness.registry.registry import (
    FAMILY_SUFFIX,
    KINDS,
    MEMBER_KEYWORD,
    PluginError,
    Registration,
    Registry,
    family_members,
)
from harness.space import ControlSpace

#: The spaces searchers are driven on by default: tiny, so exhaustion is reachable, and
#: covering ndiv 0 (two values per dimension), one dimension and several.
SMALL_SPACES: tuple[dict[str, Any], ...] = (
    {"ndim": 1, "ndiv": 2},
    {"ndim": 2, "ndiv": 0},
    {"ndim": 2, "ndiv": 2},
    {"ndim": 3, "ndiv": 1},
    {"ndim": 2, "ndiv": 3, "low": -2.1, "high": 2.1},
)
LANDSCAPES = ("random", "bowl", "plateau")
DEFAULT_CYCLES = 300
HARNESS_BUDGETS = (1, 7, 60)
TIMEOUT_S = 20.0


class ContractSkipped(Exception):
    """The plugin cannot be checked here (an optional dependency is missing)."""


# --------------------------------------------------------------------------- helpers


def _label(kind: str, name: str, options: dict | None) -> str:
    opts = f" {json.dumps(options, sort_keys=True, default=str)}" if options else ""
    return f"{kind} {name!r}{opts}"


def _space_label(space: ControlSpace) -> str:
    return f"space ndim={space.ndim} ndiv={space.ndiv} ({space.n_config} configurations)"


def _fail(where: str, message: str) -> AssertionError:
    return AssertionError(f"{where}: {message}")


def _jsonable(value: Any, what: str, where: str) -> None:
    try:
        json.dumps(value, allow_nan=True)
    except (TypeError, ValueError) as err:
        raise _fail(
            where,
            f"{what} is not JSON-able ({err}); use plain int/float/str/list/dict "
            f"(e.g. array.tolist(), float(x))",
        ) from None


def _deadline(seconds: float, where: str, call: str):
    """Fail a call that does not return in time (on the main thread of POSIX systems)."""
    message = f"{call} did not return within {seconds:g} s (an endless loop?)"
    return alarm(seconds, lambda: _fail(where, message))


def _call(where: str, what: str, fn: Callable, *args, **kwargs):
    """Call plugin code; anything it raises becomes a failure naming the call."""
    try:
        with _deadline(TIMEOUT_S, where, what):
            return fn(*args, **kwargs)
    except AssertionError:
        raise
    except Exception as err:
        raise _fail(
            where, f"{what} raised {type(err).__name__}: {err} (at {raised_at(err)})"
        ) from err


# --------------------------------------------------------------------------- landscapes


class Landscape:
    """A deterministic cost over grid indices, used to drive searchers without a simulator."""

    def __init__(self, space: ControlSpace, kind: str, seed: int = 0) -> None:
        if kind not in LANDSCAPES:
            raise ValueError(f"landscape must be one of {LANDSCAPES}, got {kind!r}")
        self.space, self.kind = space, kind
        rng = np.random.default_rng([seed, LANDSCAPES.index(kind), space.ndim, space.ndiv])
        self.centre = space.sample(rng, 1)[0]
        self.table = rng.random(space.n_config) if kind == "random" else None

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.asarray(batch, dtype=np.int64)
        if self.kind == "random":
            return self.table[self.space.flat(batch)]
        if self.kind == "bowl":
            return np.sum((batch - self.centre) ** 2, axis=-1).astype(np.float64)
        return np.zeros(len(batch))


class ContractLandscape:
    """Contract landscape: the kit's deterministic cost, read back from the controls.

    Options: landscape ("random", "bowl" or "plateau"). It counts the rows it scores, so
    the kit can compare evaluations with the cycles the trial loop reports.
    """

    def __init__(self, space, rng, world=None, *, landscape: str = "random") -> None:
        self.space = space
        self.landscape = Landscape(space, landscape, int(rng.integers(2**31)))
        self.evaluated = 0
        step = space.values(np.ones(space.ndim)) - space.values(np.zeros(space.ndim))
        self._lo, self._step = space.values(np.zeros(space.ndim)), step

    def cost(self, rollout: Rollout) -> np.ndarray:
        idx = np.rint((np.asarray(rollout.controls) - self._lo) / self._step).astype(np.int64)
        self.evaluated += len(idx)
        return self.landscape(idx)


class ContractIdentity:
    """Contract identity simulator: the rollout is the control itself."""

    def __init__(self, space, world=None) -> None:
        self.space = space

    def rollout(self, controls: np.ndarray) -> Rollout:
        return Rollout(controls=np.asarray(controls))


# --------------------------------------------------------------------------- searchers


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
            with _deadline(TIMEOUT_S * 3, where, "the trial"):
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
        with _deadline(TIMEOUT_S, where, "the simulated search"):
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


# --------------------------------------------------------------------------- heuristics


def _identity_rollout(space: ControlSpace, batch: np.ndarray) -> Rollout:
    return Rollout(controls=space.values(batch))


def _costs(h: Any, rollout: Rollout, n: int, where: str) -> np.ndarray:
    out = _call(where, f"cost() of {n} rollouts", h.cost, rollout)
    arr = np.asarray(out)
    if arr.shape != (n,):
        raise _fail(where, f"cost() returned shape {arr.shape} for a batch of {n}; expected ({n},)")
    if arr.dtype != np.float64:
        raise _fail(where, f"cost() returned dtype {arr.dtype}; expected float64")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise _fail(
            where, f"cost() returned {float(arr[bad])!r} for row {bad}; costs must be finite"
        )
    return arr


def check_heuristic(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    space: ControlSpace | dict | None = None,
    world: Any = None,
    simulator: Any = None,
    seed: int = 0,
    enumerate_limit: int = 4096,
) -> None:
    """Check a heuristic factory ``factory(space, rng, world, **options)``.

    ``simulator`` is a built simulator object whose rollouts the heuristic scores (default:
    the identity, controls only); ``world`` the world instance both receive.
    """
    options = dict(options or {})
    space = _as_space(space)
    label = _label("heuristic", name or getattr(factory, "__name__", repr(factory)), options)
    where = f"{label} on {_space_label(space)}"

    def rollout(batch: np.ndarray) -> Rollout:
        if simulator is None:
            return _identity_rollout(space, batch)
        return _call(
            where, "the paired simulator's rollout()", simulator.rollout, space.values(batch)
        )

    # three more instances from the same seed: an unseeded heuristic that draws from K
    # possible instances then slips through one time in K**3, not one in K
    h1, *same_seed = (
        _call(where, "the factory", factory, space, np.random.default_rng(seed), world, **options)
        for _ in range(4)
    )
    if not callable(getattr(h1, "cost", None)):
        raise _fail(where, "the heuristic has no cost(rollout) method")
    probe = space.sample(np.random.default_rng([seed, 99]), 16)
    for n in (1, 3, 16):
        batch = probe[:n]
        ro = rollout(batch)
        c1 = _costs(h1, ro, n, where)
        again = _costs(h1, rollout(batch), n, where)
        if not np.array_equal(c1, again):
            raise _fail(where, "cost() of the same rollouts differs between two calls")
        if any(not np.array_equal(c1, _costs(h, rollout(batch), n, where)) for h in same_seed):
            raise _fail(
                where,
                "not deterministic: two instances built with the same seed give different "
                "costs; draw the instance from the rng the factory receives",
            )
        if n > 1:
            for k in range(n):
                alone = _costs(h1, rollout(batch[k : k + 1]), 1, where)[0]
                if not math.isclose(alone, c1[k], rel_tol=1e-9, abs_tol=1e-12):
                    raise _fail(
                        where,
                        f"row {k} of a batch of {n} costs {c1[k]!r}, alone it costs {alone!r}; "
                        f"each rollout must be scored independently",
                    )
    if callable(getattr(h1, "instance", None)):
        _jsonable(_call(where, "instance()", h1.instance), "instance()", where)
    if callable(getattr(h1, "separable_terms", None)):
        _check_separable(h1, space, rollout, probe, enumerate_limit, where)
    has_min = callable(getattr(h1, "global_minimum", None))
    has_count = callable(getattr(h1, "count_at_most", None))
    if (has_min or has_count) and space.n_config <= enumerate_limit:
        every = space.unflat(np.arange(space.n_config))
        costs = np.concatenate(
            [
                _costs(h1, rollout(every[i : i + 512]), len(every[i : i + 512]), where)
                for i in range(0, len(every), 512)
            ]
        )
        low = float(costs.min())
        if has_min:
            gm = _call(where, "global_minimum()", h1.global_minimum)
            if gm is not None and not math.isclose(float(gm), low, rel_tol=1e-9, abs_tol=1e-9):
                raise _fail(where, f"global_minimum() = {gm!r}, but the grid's minimum is {low!r}")
        if has_count:
            for t in (low, low + 1e-9, float(np.quantile(costs, 0.1)), float(np.median(costs))):
                k = _call(where, f"count_at_most({t!r})", h1.count_at_most, t)
                true = int(np.count_nonzero(costs <= t))
                if k is not None and int(k) != true:
                    raise _fail(
                        where,
                        f"count_at_most({t!r}) = {k!r}, but {true} configurations cost "
                        f"at most that",
                    )
    _check_scene_of(h1, where, space.ndim)


def _check_separable(h, space, rollout, probe, enumerate_limit: int, where: str) -> None:
    """The harness's gather-and-add over ``separable_terms()`` equals ``cost`` to the bit
    (checked through :class:`harness.engine.evaluation.Evaluation` itself, not a copy of it)."""
    try:
        evaluation = Evaluation(space, h, None, ("heuristic", "simulator"))
    except PluginError as err:
        raise _fail(where, str(err)) from None
    batches = [probe]
    if space.n_config <= enumerate_limit:
        batches.append(space.unflat(np.arange(space.n_config)))
    for batch in batches:
        got, _ = evaluation(batch)
        cost = _costs(h, rollout(batch), len(batch), where)
        differs = got.view(np.uint64) != cost.view(np.uint64)
        if differs.any():
            k = int(np.flatnonzero(differs)[0])
            raise _fail(
                where,
                f"separable_terms() summed left to right gives {got[k]!r} for "
                f"{batch[k].tolist()}, cost() gives {cost[k]!r}; the costs must agree to "
                f"the bit: add the terms in cost() in dimension order, as the harness does",
            )


def _as_space(space: ControlSpace | dict | None) -> ControlSpace:
    if space is None:
        return ControlSpace(3, 2)
    return space if isinstance(space, ControlSpace) else ControlSpace(**space)


# --------------------------------------------------------------------------- simulators


def _rollout_arrays(ro: Any, n: int, ndim: int, where: str) -> dict[str, np.ndarray]:
    if not isinstance(ro, Rollout):
        raise _fail(where, f"rollout() returned {type(ro).__name__}; expected harness.Rollout")
    out = {}
    controls = np.asarray(ro.controls)
    if controls.shape != (n, ndim):
        raise _fail(where, f"Rollout.controls has shape {controls.shape}; expected ({n}, {ndim})")
    out["controls"] = controls
    if ro.positions is not None:
        pos = np.asarray(ro.positions)
        if pos.ndim != 3 or pos.shape[0] != n or pos.shape[2] != 2:
            raise _fail(
                where, f"Rollout.positions has shape {pos.shape}; expected ({n}, points, 2)"
            )
        out["positions"] = pos
    points = out["positions"].shape[1] if "positions" in out else None
    if ro.headings is not None:
        hd = np.asarray(ro.headings)
        if hd.ndim != 2 or hd.shape[0] != n or (points is not None and hd.shape[1] != points):
            raise _fail(
                where,
                f"Rollout.headings has shape {hd.shape}; expected ({n}, {points or 'points'})",
            )
        out["headings"] = hd
    if ro.travel is not None:
        tr = np.asarray(ro.travel)
        ok = tr.ndim == 1 or (tr.ndim == 2 and tr.shape[0] == n)
        if ok and points is not None:
            ok = tr.shape[-1] == points
        if not ok:
            raise _fail(
                where, f"Rollout.travel has shape {tr.shape}; expected (points,) or ({n}, points)"
            )
        out["travel"] = tr
    for key, arr in out.items():
        if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            raise _fail(where, f"Rollout.{key} holds non-finite values")
    return out


def check_simulator(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    space: ControlSpace | dict | None = None,
    world: Any = None,
) -> None:
    """Check a simulator factory ``factory(space, world, **options)``."""
    options = dict(options or {})
    space = _as_space(space)
    label = _label("simulator", name or getattr(factory, "__name__", repr(factory)), options)
    where = f"{label} on {_space_label(space)}"
    s1 = _call(where, "the factory", factory, space, world, **options)
    s2 = _call(where, "the factory", factory, space, world, **options)
    if not callable(getattr(s1, "rollout", None)):
        raise _fail(where, "the simulator has no rollout(controls) method")
    batch = space.sample(np.random.default_rng(7), 6)
    controls = space.values(batch)
    for n in (1, 6):
        a = _rollout_arrays(
            _call(where, "rollout()", s1.rollout, controls[:n].copy()), n, space.ndim, where
        )
        b = _rollout_arrays(
            _call(where, "rollout()", s2.rollout, controls[:n].copy()), n, space.ndim, where
        )
        for key in a:
            if not np.array_equal(a[key], b[key]):
                raise _fail(
                    where, f"not deterministic: Rollout.{key} differs for the same controls"
                )
    full = _rollout_arrays(
        _call(where, "rollout()", s1.rollout, controls.copy()), 6, space.ndim, where
    )
    for k in range(6):
        one = _rollout_arrays(
            _call(where, "rollout()", s1.rollout, controls[k : k + 1].copy()), 1, space.ndim, where
        )
        for key in ("controls", "positions", "headings"):
            if key in full and not np.allclose(full[key][k], one[key][0], rtol=1e-9, atol=1e-12):
                raise _fail(
                    where,
                    f"Rollout.{key} of row {k} differs between a batch of 6 and alone; rows "
                    f"must be simulated independently",
                )
    _check_scene_of(s1, where)
    if callable(getattr(s1, "advance", None)) and hasattr(s1, "start"):
        _check_advance(factory, options, space, world, where)


def _check_advance(factory: Callable, options: dict, space: ControlSpace, world, where: str):
    """A closed-loop simulator's ``advance(control, segments)``: a one-row Rollout with
    positions, the same for the same control from the same start, consistent with
    ``rollout()`` (all segments end where the rollout ends; one segment ends on its path),
    and the pose reached is the next ``start`` (the next rollout begins there)."""
    control = space.values(space.sample(np.random.default_rng(11), 1))[0]

    def fresh():
        return _call(where, "the factory", factory, space, world, **options)

    def path(sim, segments: int) -> np.ndarray:
        got = _call(where, f"advance(control, {segments})", sim.advance, control.copy(), segments)
        positions = getattr(got, "positions", None)
        pts = None if positions is None else np.asarray(positions, dtype=np.float64)
        if (
            pts is None
            or pts.ndim != 3
            or pts.shape[0] != 1
            or pts.shape[2] != 2
            or not len(pts[0])
        ):
            shape = type(got).__name__ if pts is None else f"positions of shape {pts.shape}"
            raise _fail(
                where,
                f"advance(control, {segments}) returned {shape}; expected a one-row Rollout "
                f"with positions (1, points, 2)",
            )
        if not np.isfinite(pts).all():
            raise _fail(where, f"advance(control, {segments}) returned non-finite positions")
        return pts[0]

    a, b = fresh(), fresh()
    planned = _rollout_arrays(
        _call(where, "rollout()", a.rollout, control[None].copy()), 1, space.ndim, where
    )
    if "positions" not in planned:
        raise _fail(where, "advance() needs rollout() to fill positions (the planned paths)")
    plan = planned["positions"][0]
    whole_a, whole_b = path(a, space.ndim), path(b, space.ndim)
    if not np.array_equal(whole_a, whole_b) or list(a.start) != list(b.start):
        raise _fail(
            where,
            "not deterministic: advance() of the same control from the same "
            "start drove different paths or reached different poses",
        )
    scale = max(1e-9, float(np.ptp(plan, axis=0).max()))
    for label, got, want in (("first", whole_a[0], plan[0]), ("last", whole_a[-1], plan[-1])):
        if not np.allclose(got, want, atol=1e-6 * scale + 1e-9):
            raise _fail(
                where,
                f"advance(control, ndim)'s {label} point {got.tolist()} is not the {label} point "
                f"of rollout(control) from the same start, {want.tolist()}",
            )
    after = _rollout_arrays(
        _call(where, "rollout()", a.rollout, control[None].copy()), 1, space.ndim, where
    )["positions"][0]
    if not np.allclose(after[0], whole_a[-1], atol=1e-6 * scale + 1e-9):
        raise _fail(
            where,
            "after advance(), rollout() does not start where the robot got to: "
            "advance() must make the pose reached the new start",
        )
    one = path(fresh(), 1)
    step = float(np.linalg.norm(np.diff(plan, axis=0), axis=1).max()) if len(plan) > 1 else 0.0
    gap = float(np.linalg.norm(plan - one[-1], axis=1).min())
    if gap > 0.51 * step + 1e-6 * scale:
        raise _fail(
            where,
            f"advance(control, 1) ended {gap:.3g} m off the path rollout(control) "
            f"plans: it must drive the plan's first segment",
        )


def _check_scene_of(obj: Any, where: str, ndim: int | None = None) -> None:
    """A plugin's ``scene()``, when it has one: a :class:`harness.scene.Scene` the recorder
    can draw (items of the harness's types with finite arrays of the documented shapes,
    labels matching, colours of 0-255 ints, a frame with positive extent, a landscape over
    existing dimensions)."""
    method = getattr(obj, "scene", None)
    if not callable(method):
        return
    from harness import scene as sc

    got = _call(where, "scene()", method)
    try:
        sc.check_scene(got, type(obj).__name__)
    except (TypeError, ValueError) as err:
        raise _fail(where, str(err)) from None

    def array(value, name: str, cols: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] not in cols or not np.isfinite(arr).all():
            raise _fail(
                where,
                f"scene() {name} has shape {arr.shape} (or non-finite values); "
                f"expected finite (n, {' or '.join(map(str, cols))})",
            )
        return arr

    for key, item in got.items.items():
        name = f"item {key!r}"
        colour = tuple(item.colour)
        if len(colour) not in (3, 4) or not all(
            isinstance(c, int | np.integer) and 0 <= c <= 255 for c in colour
        ):
            raise _fail(where, f"scene() {name} colour {colour!r} is not RGB(A) 0-255 ints")
        if isinstance(item, sc.Mesh):
            v = array(item.vertices, f"{name} vertices", (3,))
            t = np.asarray(item.triangles)
            if (
                t.ndim != 2
                or t.shape[1] != 3
                or t.dtype.kind not in "iu"
                or (t.size and (t.min() < 0 or t.max() >= len(v)))
            ):
                raise _fail(
                    where,
                    f"scene() {name} triangles must be (m, 3) indices into its {len(v)} vertices",
                )
            n = None
        elif isinstance(item, sc.LineStrips):
            for i, strip in enumerate(item.strips):
                if len(array(strip, f"{name} strip {i}", (2, 3))) < 2:
                    raise _fail(where, f"scene() {name} strip {i} has fewer than 2 points")
            n = len(item.strips)
        elif isinstance(item, sc.Points):
            n = len(array(item.positions, f"{name} positions", (2, 3)))
        else:
            o = array(item.origins, f"{name} origins", (2, 3))
            if array(item.vectors, f"{name} vectors", (2, 3)).shape != o.shape:
                raise _fail(where, f"scene() {name} origins and vectors differ in shape")
            n = len(o)
        labels = getattr(item, "labels", ())
        if n is not None and len(labels) not in (0, n):
            raise _fail(where, f"scene() {name} has {len(labels)} labels for {n} elements")
    if got.frame is not None:
        x0, y0, x1, y1 = (float(v) for v in got.frame)
        if not (math.isfinite(x0 + y0 + x1 + y1) and x1 > x0 and y1 > y0):
            raise _fail(
                where,
                f"scene() frame {got.frame!r} is not (xmin, ymin, xmax, ymax) "
                f"with xmax > xmin and ymax > ymin",
            )
    land = got.landscape
    if land is not None and ndim is not None:
        through = np.asarray(land.through, dtype=np.float64)
        axes = tuple(land.axes)
        if (
            through.shape != (ndim,)
            or not 1 <= len(axes) <= 2
            or any(not 0 <= a < ndim for a in axes)
        ):
            raise _fail(
                where,
                f"scene() landscape: through has shape {through.shape} and axes "
                f"{axes!r}; expected ({ndim},) and one or two of 0..{ndim - 1}",
            )


# --------------------------------------------------------------------------- worlds


def check_world(
    factory: Callable, options: dict | None = None, *, name: str | None = None, seed: int = 0
) -> None:
    """Check a world factory ``factory(rng, **options)``: deterministic per seed, JSON-able."""
    options = dict(options or {})
    label = _label("world", name or getattr(factory, "__name__", repr(factory)), options)
    w1 = _call(label, "the factory", factory, np.random.default_rng(seed), **options)
    w2 = _call(label, "the factory", factory, np.random.default_rng(seed), **options)
    if callable(getattr(w1, "describe", None)):
        d1 = _call(label, "describe()", w1.describe)
        d2 = _call(label, "describe()", w2.describe)
        _jsonable(d1, "describe()", label)
        if json.dumps(d1, sort_keys=True) != json.dumps(d2, sort_keys=True):
            raise _fail(
                label,
                "not deterministic: two worlds built with the same seed describe() differently",
            )
    if callable(getattr(w1, "distance", None)):
        pts = np.zeros((3, 2))
        if hasattr(w1, "start"):
            pts[:] = np.asarray(w1.start, dtype=float)[:2]
        d = np.asarray(_call(label, "distance(points)", w1.distance, pts))
        if d.shape != (3,):
            raise _fail(label, f"distance() of 3 points returned shape {d.shape}; expected (3,)")
        d2 = np.asarray(_call(label, "distance(points)", w2.distance, pts))
        if not np.array_equal(d, d2):
            raise _fail(
                label, "not deterministic: distance() differs between two worlds of one seed"
            )
    _check_scene_of(w1, label)


# --------------------------------------------------------------------------- registrations


def contract_of(factory: Callable) -> dict[str, Any]:
    """The ``contract`` dict a plugin class declares (empty when it declares none)."""
    c = getattr(factory, "contract", None)
    return dict(c) if isinstance(c, dict) else {}


def _members(reg: Registration) -> list[Registration]:
    """The registrations to check: the name itself, or a family's sample members."""
    if not reg.is_family:
        return [reg]
    prefix = reg.name[: -len(FAMILY_SUFFIX)]
    try:
        wanted = contract_of(reg.factory).get("members")
        if wanted is None:
            members = family_members(reg)
            wanted = members[:1] if members else []
        else:
            family_members(reg)  # an optional dependency missing shows here
    except PluginError as err:
        if isinstance(err.__cause__, ImportError):
            raise ContractSkipped(str(err)) from err
        raise
    if not wanted:
        raise PluginError(
            f"{reg.kind} family {reg.name!r} names no member to check; "
            f"give its factory contract = {{'members': [...]}}"
        )
    return [dataclasses.replace(reg, name=f"{prefix}:{m}", member=m) for m in wanted]


def _bound(reg: Registration) -> Callable:
    if reg.member is None:
        return reg.factory
    return functools.partial(reg.factory, **{MEMBER_KEYWORD: reg.member})


def _component(value: Any) -> tuple[str, dict]:
    if isinstance(value, str):
        return value, {}
    value = dict(value)
    return value.pop("name"), value


def _pairings(reg: Registration, registry: Registry | None, contract: dict):
    """(world, simulator) pairs to try a heuristic or simulator with, best guess first."""
    worlds: list[tuple[str, dict] | None] = [None]
    sims: list[tuple[str, dict] | None] = [None]
    if "world" in contract:
        worlds = [_component(contract["world"])]
    elif registry is not None:
        worlds += [(n, {}) for n in registry.names("world")]
    if reg.kind == "heuristic":
        if "simulator" in contract:
            sims = [_component(contract["simulator"])]
        elif registry is not None:
            sims += [(n, {}) for n in registry.names("simulator")]
    for w in worlds:
        for s in sims:
            yield w, s


def _build_world(registry: Registry | None, comp: tuple[str, dict] | None, seed: int):
    if comp is None:
        return None
    name, opts = comp
    return registry.get("world", name).factory(np.random.default_rng(seed), **opts)


def run_contract(reg: Registration, registry: Registry | None = None) -> list[str]:
    """Run every check that applies to one registration; return the failures (empty: pass).

    ``registry`` supplies the worlds and simulators a heuristic or simulator is paired
    with. Raises :class:`ContractSkipped` when the plugin needs an optional dependency
    that is not installed.
    """
    failures: list[str] = []
    try:
        regs = _members(reg)
    except PluginError as err:
        return [str(err)]
    for r in regs:
        factory = _bound(r)
        contract = contract_of(r.factory)
        try:
            if r.kind == "searcher":
                cases = contract.get("cases") or [{"options": {}}]
                for case in cases:
                    try:
                        check_searcher(
                            factory,
                            case.get("options", {}),
                            name=r.name,
                            spaces=contract.get("spaces"),
                            cycles=int(contract.get("cycles", DEFAULT_CYCLES)),
                            exhaustive=case.get("exhaustive"),
                        )
                    except AssertionError as err:
                        failures.append(str(err))
            elif r.kind == "world":
                check_world(factory, contract.get("options", {}), name=r.name)
            else:
                failures.extend(_paired(r, factory, registry, contract))
        except ImportError as err:
            raise ContractSkipped(f"{r.kind} {r.name!r}: {err}") from err
        except AssertionError as err:
            failures.append(str(err))
    return failures


def _paired(
    reg: Registration, factory: Callable, registry: Registry | None, contract: dict
) -> list[str]:
    """Check a heuristic or simulator with the first world/simulator pairing that builds."""
    space = _as_space(contract.get("space"))
    options = contract.get("options", {})
    tried = []
    for world_c, sim_c in _pairings(reg, registry, contract):
        w_name = world_c[0] if world_c else None
        desc = f"world={w_name}, simulator={sim_c[0] if sim_c else 'identity'}"
        try:
            world = _build_world(registry, world_c, 0)
            sim = None
            if sim_c is not None:
                sim = registry.get("simulator", sim_c[0]).factory(space, world, **sim_c[1])
            if reg.kind == "heuristic":
                h = factory(space, np.random.default_rng(0), world, **options)
                ro = (
                    sim.rollout(space.values(space.sample(np.random.default_rng(0), 2)))
                    if sim
                    else _identity_rollout(space, space.sample(np.random.default_rng(0), 2))
                )
                h.cost(ro)
            else:
                s = factory(space, world, **options)
                s.rollout(space.values(space.sample(np.random.default_rng(0), 2)))
        except ImportError:
            raise
        except Exception as err:
            tried.append(f"{desc}: {type(err).__name__}: {err}")
            continue
        try:
            if reg.kind == "heuristic":
                check_heuristic(
                    factory, options, name=reg.name, space=space, world=world, simulator=sim
                )
            else:
                check_simulator(factory, options, name=reg.name, space=space, world=world)
        except AssertionError as err:
            return [f"{err} (paired with {desc})"]
        return []
    return [
        f"{reg.kind} {reg.name!r}: no pairing could build it and score a batch; tried "
        + "; ".join(tried)
    ]


def space_strategy(max_ndim: int = 4, max_ndiv: int = 3, max_configs: int = 4096):
    """A hypothesis strategy of small ``ControlSpace`` objects (needs ``hypothesis``)."""
    from hypothesis import strategies as st

    def ok(args: tuple[int, int]) -> bool:
        return (2 ** args[1] + 1) ** args[0] <= max_configs

    return (
        st.tuples(st.integers(1, max_ndim), st.integers(0, max_ndiv))
        .filter(ok)
        .map(lambda a: ControlSpace(a[0], a[1]))
    )


__all__ = [
    "KINDS",
    "LANDSCAPES",
    "SMALL_SPACES",
    "ContractIdentity",
    "ContractLandscape",
    "ContractSkipped",
    "Landscape",
    "check_heuristic",
    "check_searcher",
    "check_simulator",
    "check_world",
    "contract_of",
    "run_contract",
    "space_strategy",
]
