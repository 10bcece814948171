"""The trial loop: the harness owns the cycles, the budget, the targets and the trace.

One round: ``ask`` a batch, check it (an integer array inside the space), cost it
(:mod:`harness.evaluation`), note the targets it reached and the best-so-far trace, count its
distinct configurations (:mod:`harness.distinct`), then ``tell``. The check, the flat codes
and (from a table or separable terms) the costs are one compiled pass; the rest of a round
is vector operations over the batch, or, for batches of at most :data:`SMALL_BATCH` rows, the
same steps on Python lists, which give the same numbers (tested) without numpy's fixed cost
per call.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.distinct import DistinctCounter
from harness.evaluation import Evaluation, OutsideSpace
from harness.protocols import Event, Rollout
from harness.registry.registry import PluginError, Registry, build
from harness.results import TargetResult, TrialResult, trial_fields
from harness.run_length import exact_trial, uses_exact
from harness.space import ControlSpace
from harness.specs import TrialSpec, canonical

#: Batches of at most this many rows are accounted for on Python lists: below it, numpy's
#: fixed cost per call (about 1 us, several calls per round) outweighs the arithmetic.
SMALL_BATCH = 16

#: ``evaluate(batch) -> (costs, rollout or None)``: None when costs came without simulating
Evaluate = Callable[[np.ndarray], tuple[np.ndarray, Rollout | None]]
#: ``simulate(batch) -> Rollout``: the simulator's prediction for a batch of index rows
Simulate = Callable[[np.ndarray], Rollout]

#: The trials that are not one search, by the cell field that makes them so:
#: ``TRIAL_KINDS["closed_loop"](spec, registry, listener, tables)`` runs a receding-horizon
#: drive. The drive is built on this module's :class:`SearchLoop`, so it sits above it and
#: registers itself (:mod:`harness.closed_loop`, imported with the ``harness`` package).
TRIAL_KINDS: dict[str, Callable[..., TrialResult]] = {}


class TrialListener:
    """What a recorder implements; every method is optional. Called only when attached."""

    def start(self, context: dict[str, Any]) -> None: ...

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None: ...

    def events(self, cycle: int, events: list[Event]) -> None: ...

    def target(self, label: str, cycle: int, cost: float) -> None: ...

    def end(self, result: TrialResult) -> None: ...


@dataclass
class TrialParts:
    """The objects built for one trial (exposed for notebooks and recorders)."""

    space: ControlSpace
    world: Any
    heuristic: Any
    simulator: Any
    searcher: Any
    evaluate: Evaluate  # costs from the table, the separable terms, or simulating
    simulate: Simulate
    table: Any = None  # the harness.tables.Table, when the space was tabulated
    evaluation: Evaluation | None = None  # what ``evaluate`` calls (its ``mode`` says which)


def build_models(cell, registry: Registry, space: ControlSpace, world, heuristic_rng):
    """The cell's heuristic (its instance drawn from ``heuristic_rng``) and simulator, for the
    world given: what a trial and a closed-loop drive both build."""
    heuristic = build(
        registry.get("heuristic", cell.heuristic.name),
        space,
        heuristic_rng,
        world,
        **cell.heuristic.options,
    )
    simulator = build(
        registry.get("simulator", cell.simulator.name), space, world, **cell.simulator.options
    )
    return heuristic, simulator


def build_parts(spec: TrialSpec, registry: Registry, tables=None) -> TrialParts:
    cell = spec.cell
    space = ControlSpace(**cell.space)
    world_rng, heuristic_rng, searcher_rng = spec.rngs()
    world = None
    if cell.world is not None:
        world = build(registry.get("world", cell.world.name), world_rng, **cell.world.options)
    heuristic, simulator = build_models(cell, registry, space, world, heuristic_rng)
    searcher = build(
        registry.get("searcher", spec.searcher.name), space, searcher_rng, **spec.searcher.options
    )
    names = (cell.heuristic.name, cell.simulator.name)
    direct = Evaluation(space, heuristic, simulator, names)
    table = None
    if tables is not None:
        code = registry.cell_code(cell)  # the table is keyed by the code that computes it
        table = tables.table_for(spec, space, world, heuristic, simulator, direct.direct, code)
    evaluation = (
        direct if table is None else Evaluation(space, heuristic, simulator, names, table.costs)
    )
    return TrialParts(
        space,
        world,
        heuristic,
        simulator,
        searcher,
        evaluation,
        evaluation.simulate,
        table,
        evaluation,
    )


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _whole(x) -> bool:
    try:
        return int(x) == x
    except (TypeError, ValueError, OverflowError):
        return False


def _resolve_targets(spec: TrialSpec, parts: TrialParts) -> list[TargetResult]:
    heuristic, table = parts.heuristic, parts.table
    out = []
    for t in spec.cell.targets:
        if t.value == "global":
            if table is not None:
                value = table.minimum
            elif callable(getattr(heuristic, "global_minimum", None)):
                value = heuristic.global_minimum()
                if value is not None and not _finite(value):
                    raise PluginError(
                        f"heuristic {spec.cell.heuristic.name!r}: global_minimum() returned "
                        f"{value!r}; it must be a finite number or None (unknown)"
                    )
            else:
                value = None
            if value is None:
                raise PluginError(
                    f"target 'global' needs the landscape's minimum: heuristic "
                    f"{spec.cell.heuristic.name!r} has no global_minimum() and the space of "
                    f"{parts.space.n_config} configurations was not tabulated (raise table_limit "
                    f"or use a numeric target)"
                )
        elif t.precision is not None:
            optimum = getattr(heuristic, "optimum", None)
            if not callable(optimum):
                raise PluginError(
                    f"target {t.label!r} is measured from the heuristic's optimum(), which "
                    f"heuristic {spec.cell.heuristic.name!r} does not have"
                )
            f_opt = optimum()
            if f_opt is None:
                raise PluginError(
                    f"target {t.label!r}: heuristic {spec.cell.heuristic.name!r} does not know "
                    f'the optimum of this instance (optimum() is None); use numbers or "global"'
                )
            value = float(f_opt) + t.precision
        else:
            value = float(t.value)
        k = None
        if table is not None:
            k = table.count_at_most(value + t.tol)
        elif callable(getattr(heuristic, "count_at_most", None)):
            k = heuristic.count_at_most(value + t.tol)
            n = parts.space.n_config
            if k is not None and not (_whole(k) and 0 <= int(k) <= n):
                raise PluginError(
                    f"heuristic {spec.cell.heuristic.name!r}: count_at_most({value + t.tol!r}) "
                    f"returned {k!r}; it must be a whole number from 0 to n_config = {n}, or "
                    f"None (unknown)"
                )
        out.append(TargetResult(t.label, float(value), t.tol, None, None if k is None else int(k)))
    return out


def run_trial(
    spec: TrialSpec,
    registry: Registry,
    listener: TrialListener | None = None,
    tables=None,
) -> TrialResult:
    """Run one trial to its targets (or its budget) and return what it measured.

    Exceptions raised inside a plugin come out as :class:`PluginError` naming the plugin.
    """
    if spec.cell.closed_loop is not None:  # a receding-horizon drive, not one selection
        return TRIAL_KINDS["closed_loop"](spec, registry, listener, tables)
    t0 = time.perf_counter()
    parts = build_parts(spec, registry, tables)
    targets = _resolve_targets(spec, parts)
    names = (spec.searcher.name, spec.cell.heuristic.name)
    if uses_exact(spec.cell, parts.searcher, parts.space.n_config):
        # computed, not searched: nothing to record (a recorder is never started)
        outcome = exact_trial(parts, targets, spec.cell.budget, names)
        return _result(spec, parts, targets, outcome, time.perf_counter() - t0, "exact")
    if listener is not None:
        listener.start({"spec": spec, "parts": parts, "targets": targets})
    loop = SearchLoop(
        parts.space,
        parts.searcher,
        parts.evaluation,
        targets,
        spec.cell.budget,
        stop_on_targets=spec.cell.stop == "targets",
        names=names,
        listener=listener,
    )
    loop.run()
    result = _result(spec, parts, targets, loop, time.perf_counter() - t0)
    if listener is not None:
        listener.end(result)
    return result


def _instance(spec: TrialSpec, parts: TrialParts) -> dict:
    """The heuristic's ``instance()`` and the world's ``describe()``: checked to be JSON here,
    in the worker, so that a plugin returning something else fails its trial, not the store."""
    out: dict = {}
    for kind, obj, method in (
        ("heuristic", parts.heuristic, "instance"),
        ("world", parts.world, "describe"),
    ):
        call = getattr(obj, method, None) if obj is not None else None
        if not callable(call):
            continue
        name = getattr(spec.cell, kind).name
        try:
            value = call()
            canonical(value)
        except (TypeError, ValueError) as err:
            raise PluginError(
                f"{kind} {name!r} {method}() returned something that is not JSON "
                f"(numbers, strings, lists, dicts): {err}"
            ) from err
        except Exception as err:
            raise PluginError(
                f"{kind} {name!r} {method}() raised {type(err).__name__}: {err}"
            ) from err
        if kind == "heuristic":
            if not isinstance(value, dict):
                raise PluginError(
                    f"heuristic {name!r} instance() returned a {type(value).__name__}, not a dict"
                )
            out.update(value)
        else:
            out["world"] = value
    return out


def _result(
    spec: TrialSpec, parts: TrialParts, targets, loop, wall: float, run_length: str = "simulated"
) -> TrialResult:
    """The trial's record from a finished :class:`SearchLoop` or an exact run's outcome."""
    instance = _instance(spec, parts)
    return TrialResult(
        **trial_fields(spec),
        n_config=parts.space.n_config,
        budget=loop.budget,
        instance=instance,
        targets={t.label: t for t in targets},
        best_cost=float(loop.best),
        cycles=loop.cycles,
        distinct=loop.distinct if run_length == "exact" else loop.seen.count(),
        wall_s=wall,
        exhausted=loop.exhausted,
        trace=loop.trace,
        run_length=run_length,
    )


class SearchLoop:
    """The rounds of one search: ask, check, cost, account, tell, until the budget is spent,
    the searcher is exhausted or (``stop_on_targets``) every target is reached.

    A trial is one search (:func:`run_trial`); a closed-loop drive runs one per control step
    (``harness.closed_loop``), its recorder's cycles shifted by ``offset``. After :meth:`run`:
    ``cycles``, ``best`` and ``best_row`` (the first configuration that cost ``best``),
    ``trace``, ``targets[i].cycles``, ``exhausted`` and ``seen.count()`` (distinct).
    """

    def __init__(
        self,
        space: ControlSpace,
        searcher: Any,
        evaluation: Evaluation,
        targets: list[TargetResult],
        budget: int,
        *,
        stop_on_targets: bool,
        names: tuple[str, str],
        listener: Any = None,
        offset: int = 0,
    ) -> None:
        self.space = space
        self.searcher = searcher
        self.evaluation = evaluation
        self.listener = listener
        self.offset = offset
        self._on_target = getattr(listener, "target", None)
        self.s_name, self.h_name = names
        self.budget = int(budget)
        self.stop_on_targets = stop_on_targets
        self.targets = targets
        # the loosest target first: a batch that misses it misses every other
        self.pending = sorted(
            range(len(targets)), key=lambda i: -(targets[i].value + targets[i].tol)
        )
        self.thresholds = [t.value + t.tol for t in targets]
        self.best = np.inf
        self.best_row: np.ndarray | None = None
        self.trace: list[tuple[int, float]] = []
        self.cycles = 0
        self.exhausted = False
        self.seen = DistinctCounter(space)
        self.top = space.max_index
        self.ndim = space.ndim

    # ---- the rounds

    def run(self) -> None:
        self._offer_lookahead()
        while self.cycles < self.budget:
            batch = self._ask()
            if batch is None:
                self.exhausted = True
                return
            n = min(len(batch), self.budget - self.cycles)
            if n <= SMALL_BATCH:
                costs, done = self._take_small(batch[:n] if n < len(batch) else batch)
            else:
                costs, done = self._take(batch[:n] if n < len(batch) else batch)
            if done or self.cycles >= self.budget:  # nothing more will be asked: no tell
                return
            self._tell(batch, costs)

    def _offer_lookahead(self) -> None:
        """Hand a searcher that takes ``lookahead(oracle, budget)`` the costs as data, once,
        before its first ask: only when they come without simulating and nothing listens (a
        recorder gets every round as the searcher steps it). Its batches are then checked,
        costed and counted as any other."""
        look = getattr(self.searcher, "lookahead", None)
        if self.listener is not None or not callable(look):
            return
        oracle = self.evaluation.oracle()
        if oracle is None:
            return
        try:
            look(oracle, self.budget)
        except Exception as err:
            raise PluginError(
                f"searcher {self.s_name!r} lookahead() raised {type(err).__name__}: {err}"
            ) from err

    def _ask(self) -> np.ndarray | None:
        """The searcher's next batch as int64 ``(n, ndim)``, or None when it is exhausted."""
        try:
            batch = self.searcher.ask()
        except Exception as err:
            raise PluginError(
                f"searcher {self.s_name!r} ask() raised {type(err).__name__}: {err}"
            ) from err
        if self.listener is not None:  # unrecorded trials drain once per round, after tell
            self._events()
        if not isinstance(batch, np.ndarray) or batch.dtype.kind not in "iu" or batch.ndim != 2:
            raise PluginError(
                f"searcher {self.s_name!r} asked {_describe_batch(batch)}; "
                f"expected an integer ndarray of shape (n, {self.ndim})"
            )
        if len(batch) == 0:
            return None
        if batch.shape[1] != self.ndim:
            raise PluginError(
                f"searcher {self.s_name!r} asked a batch of shape {batch.shape}; "
                f"expected (n, {self.ndim})"
            )
        return batch if batch.dtype == np.int64 else batch.astype(np.int64)

    def _tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        try:
            self.searcher.tell(batch, costs)
        except Exception as err:
            raise PluginError(
                f"searcher {self.s_name!r} tell() raised {type(err).__name__}: {err}"
            ) from err
        self._events()

    def _events(self) -> None:
        try:
            events = self.searcher.pop_events()
        except Exception as err:
            raise PluginError(
                f"searcher {self.s_name!r} pop_events() raised {type(err).__name__}: {err}"
            ) from err
        if events and self.listener is not None:
            self.listener.events(self.offset + self.cycles, events)

    def _outside(self, row: list[int]) -> PluginError:
        return PluginError(
            f"searcher {self.s_name!r} asked {row}, outside the space "
            f"(indices 0..{self.top} in each of {self.ndim} dimensions)"
        )

    def _wrong_count(self, got: int, n: int) -> PluginError:
        return PluginError(
            f"heuristic {self.h_name!r} returned {got} costs for a batch of {n} candidates"
        )

    def _bad_cost(self, value) -> PluginError:
        return PluginError(f"heuristic {self.h_name!r} returned {value} among its costs")

    # ---- one batch

    def _prepare(self, batch: np.ndarray):
        """Bounds, flat codes and costs of a batch (one compiled pass, or the simulator)."""
        try:
            codes, costs, rollout = self.evaluation.checked(batch)
        except OutsideSpace as err:
            raise self._outside(batch[err.row].tolist()) from None
        if costs.shape != (len(batch),):
            raise self._wrong_count(costs.size, len(batch))
        return codes, costs, rollout

    def _take(self, batch: np.ndarray) -> tuple[np.ndarray, bool]:
        """Cost one batch and account for it; returns its costs and whether the trial is done."""
        n = len(batch)
        codes, costs, rollout = self._prepare(batch)
        bmin = costs.min()
        if not -np.inf < bmin:  # NaN or -inf: no target could be judged honestly
            raise self._bad_cost(bmin)
        used, done = n, False
        if self.pending and bmin <= self.thresholds[self.pending[0]]:
            used, done = self._reached(lambda t: int(np.argmax(costs <= t)), bmin, costs, n)
        if bmin < self.best:
            run = np.minimum(np.minimum.accumulate(costs[:used]), self.best)
            prev = np.concatenate(([self.best], run[:-1]))
            start = self.cycles + 1
            better = np.flatnonzero(run < prev)
            self.trace.extend((start + k, float(run[k])) for k in better.tolist())
            if len(better):
                self.best_row = batch[better[-1]].copy()
            self.best = min(self.best, float(run[-1]))
        if used < n:
            batch = batch[:used]
            codes = None if codes is None else codes[:used]
        self.seen.add(batch if codes is None else codes)
        if self.listener is not None:
            self.listener.batch(self.offset + self.cycles, batch, costs[:used], rollout)
        self.cycles += used
        return costs, done

    def _reached(self, first_at, bmin: float, costs, n: int) -> tuple[int, bool]:
        """Mark the targets this batch reached (``first_at(threshold)`` is the index of the
        first cost meeting it); returns the cycles of the batch used and whether it is done."""
        while self.pending and bmin <= self.thresholds[self.pending[0]]:
            i = self.pending.pop(0)
            first = first_at(self.thresholds[i])
            target = self.targets[i]
            target.cycles = self.cycles + first + 1
            if self._on_target is not None:
                self._on_target(target.label, self.offset + target.cycles, float(costs[first]))
        if self.stop_on_targets and not self.pending:
            return max(t.cycles for t in self.targets) - self.cycles, True
        return n, False

    # ---- one small batch: the same steps on Python lists (the same numbers)

    def _take_small(self, batch: np.ndarray) -> tuple[np.ndarray, bool]:
        n = len(batch)
        codes, costs_array, rollout = self._prepare(batch)
        costs = costs_array.tolist()
        for c in costs:
            if not -np.inf < c:
                raise self._bad_cost(c)
        bmin = min(costs)
        used, done = n, False
        if self.pending and bmin <= self.thresholds[self.pending[0]]:
            used, done = self._reached(
                lambda t: next(k for k, c in enumerate(costs) if c <= t), bmin, costs, n
            )
        best = self.best
        if bmin < best:
            start = self.cycles + 1
            row = -1
            for k in range(used):
                if costs[k] < best:
                    best, row = costs[k], k
                    self.trace.append((start + k, best))
            if row >= 0:
                self.best_row = batch[row].copy()
            self.best = best
        if used < n:
            batch = batch[:used]
            codes = None if codes is None else codes[:used]
        if codes is None:
            self.seen.add(batch)
        else:  # as ints: a million tiny arrays would cost more than their codes
            self.seen.add_codes(codes.tolist())
        if self.listener is not None:
            self.listener.batch(self.offset + self.cycles, batch, costs_array[:used], rollout)
        self.cycles += used
        return costs_array, done


def _describe_batch(batch) -> str:
    if isinstance(batch, np.ndarray):
        return f"an array of dtype {batch.dtype} and shape {batch.shape}"
    return f"a {type(batch).__name__}"
