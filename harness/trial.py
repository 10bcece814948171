"""The trial loop: the harness owns the cycles, the budget, the targets and the trace."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.plugins import PluginError, Registry, build
from harness.protocols import Event, Rollout
from harness.results import TargetResult, TrialResult
from harness.space import ControlSpace
from harness.specs import TrialSpec

_COMPACT_AT = 1 << 22  # distinct-configuration bookkeeping is compacted past this many rows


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
    evaluate: Any  # callable(batch) -> (costs, rollout or None)
    simulate: Any  # callable(batch) -> Rollout
    table: Any = None  # the cost table, when the space was tabulated


def build_parts(spec: TrialSpec, registry: Registry, tables=None) -> TrialParts:
    cell = spec.cell
    space = ControlSpace(**cell.space)
    world_rng, heuristic_rng, searcher_rng = spec.rngs()
    world = None
    if cell.world is not None:
        world = build(registry.get("world", cell.world.name), world_rng, **cell.world.options)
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
    searcher = build(
        registry.get("searcher", spec.searcher.name), space, searcher_rng, **spec.searcher.options
    )

    h_name, s_name = cell.heuristic.name, cell.simulator.name

    def simulate(batch: np.ndarray) -> Rollout:
        try:
            return simulator.rollout(space.values(batch))
        except Exception as err:
            raise PluginError(f"simulator {s_name!r} raised {type(err).__name__}: {err}") from err

    def evaluate_direct(batch: np.ndarray):
        rollout = simulate(batch)
        try:
            costs = np.asarray(heuristic.cost(rollout), dtype=np.float64)
        except Exception as err:
            raise PluginError(f"heuristic {h_name!r} raised {type(err).__name__}: {err}") from err
        return costs, rollout

    table = None
    if tables is not None:
        table = tables.table_for(spec, space, world, heuristic, simulator, evaluate_direct)
    evaluate = evaluate_direct if table is None else _table_lookup(space, table.costs)
    return TrialParts(space, world, heuristic, simulator, searcher, evaluate, simulate, table)


def _table_lookup(space: ControlSpace, flat_costs: np.ndarray):
    def evaluate(batch: np.ndarray):
        return flat_costs[space.flat(batch)], None

    return evaluate


def _resolve_targets(spec: TrialSpec, parts: TrialParts) -> list[TargetResult]:
    heuristic, table = parts.heuristic, parts.table
    out = []
    for t in spec.cell.targets:
        if t.value == "global":
            if table is not None:
                value = table.minimum
            elif callable(getattr(heuristic, "global_minimum", None)):
                value = heuristic.global_minimum()
            else:
                value = None
            if value is None:
                raise PluginError(
                    f"target 'global' needs the landscape's minimum: heuristic "
                    f"{spec.cell.heuristic.name!r} has no global_minimum() and the space of "
                    f"{parts.space.n_config} configurations was not tabulated (raise table_limit "
                    f"or use a numeric target)"
                )
        else:
            value = float(t.value)
        k = None
        if table is not None:
            k = table.count_at_most(value + t.tol)
        elif callable(getattr(heuristic, "count_at_most", None)):
            k = heuristic.count_at_most(value + t.tol)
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
        from harness.closed_loop import run_drive

        return run_drive(spec, registry, listener, tables)
    t0 = time.perf_counter()
    parts = build_parts(spec, registry, tables)
    space, searcher, evaluate = parts.space, parts.searcher, parts.evaluate
    targets = _resolve_targets(spec, parts)
    budget = int(spec.cell.budget)
    stop_on_targets = spec.cell.stop == "targets"
    s_name = spec.searcher.name

    if listener is not None:
        listener.start({"spec": spec, "parts": parts, "targets": targets})

    pending = sorted(range(len(targets)), key=lambda i: -(targets[i].value + targets[i].tol))
    thresholds = [targets[i].value + targets[i].tol for i in range(len(targets))]
    best = np.inf
    trace: list[tuple[int, float]] = []
    cycles = 0
    exhausted = False
    seen = _Distinct(space)
    top = np.uint64(space.max_index)

    def pop_events() -> list[Event]:
        try:
            return searcher.pop_events()
        except Exception as err:
            raise PluginError(
                f"searcher {s_name!r} pop_events() raised {type(err).__name__}: {err}"
            ) from err

    while cycles < budget:
        try:
            batch = searcher.ask()
        except Exception as err:
            raise PluginError(
                f"searcher {s_name!r} ask() raised {type(err).__name__}: {err}"
            ) from err
        if listener is not None:  # unrecorded trials drain once per round, after tell
            events = pop_events()
            if events:
                listener.events(cycles, events)
        if not isinstance(batch, np.ndarray) or batch.dtype.kind not in "iu" or batch.ndim != 2:
            raise PluginError(
                f"searcher {s_name!r} asked {_describe_batch(batch)}; "
                f"expected an integer ndarray of shape (n, {space.ndim})"
            )
        n = len(batch)
        if n == 0:
            exhausted = True
            break
        if batch.shape[1] != space.ndim:
            raise PluginError(
                f"searcher {s_name!r} asked a batch of shape {batch.shape}; "
                f"expected (n, {space.ndim})"
            )
        if batch.dtype != np.int64:
            batch = batch.astype(np.int64)
        # one comparison finds rows below 0 too: as unsigned they are huge
        if batch.view(np.uint64).max() > top:
            row = batch[~space.contains(batch)][0]
            raise PluginError(
                f"searcher {s_name!r} asked {row.tolist()}, outside the space "
                f"(indices 0..{top} in each of {space.ndim} dimensions)"
            )
        if n > budget - cycles:
            n = budget - cycles
            batch = batch[:n]
        costs, rollout = evaluate(batch)
        if costs.shape != (n,):
            raise PluginError(
                f"heuristic {spec.cell.heuristic.name!r} returned {costs.size} costs "
                f"for a batch of {n} candidates"
            )
        bmin = costs.min()
        if not -np.inf < bmin:  # NaN or -inf: no target could be judged honestly
            raise PluginError(
                f"heuristic {spec.cell.heuristic.name!r} returned {bmin} among its costs"
            )
        used = n
        done = False
        if pending and bmin <= thresholds[pending[0]]:
            while pending and bmin <= thresholds[pending[0]]:
                i = pending.pop(0)
                first = int(np.argmax(costs <= thresholds[i]))
                targets[i].cycles = cycles + first + 1
                if listener is not None:
                    listener.target(targets[i].label, cycles + first + 1, float(costs[first]))
            if stop_on_targets and not pending:
                done = True
                used = max(t.cycles for t in targets) - cycles
        if bmin < best:
            run = np.minimum(np.minimum.accumulate(costs[:used]), best)
            prev = np.concatenate(([best], run[:-1]))
            for k in np.flatnonzero(run < prev).tolist():
                trace.append((cycles + k + 1, float(run[k])))
            best = min(best, float(run[-1]))
        taken = batch[:used] if used < n else batch
        seen.add(taken)
        if listener is not None:
            listener.batch(cycles, taken, costs[:used], rollout)
        cycles += used
        if done or cycles >= budget:  # nothing more will be asked: no tell
            break
        try:
            searcher.tell(batch, costs)
        except Exception as err:
            raise PluginError(
                f"searcher {s_name!r} tell() raised {type(err).__name__}: {err}"
            ) from err
        if listener is None:
            pop_events()  # unheard, but drained so they do not pile up
        else:
            events = pop_events()
            if events:
                listener.events(cycles, events)

    distinct = seen.count()
    heuristic = parts.heuristic
    instance = heuristic.instance() if callable(getattr(heuristic, "instance", None)) else {}
    if parts.world is not None and callable(getattr(parts.world, "describe", None)):
        instance = {**instance, "world": parts.world.describe()}
    result = TrialResult(
        suite=spec.cell.suite,
        scenario=spec.cell.scenario,
        cell=dict(spec.cell.cell),
        searcher=s_name,
        searcher_options=dict(spec.searcher.options),
        trial=spec.trial,
        seed=spec.seed,
        n_config=space.n_config,
        budget=budget,
        instance=instance,
        targets={t.label: t for t in targets},
        best_cost=float(best),
        cycles=cycles,
        distinct=distinct,
        wall_s=time.perf_counter() - t0,
        exhausted=exhausted,
        trace=trace,
    )
    if listener is not None:
        listener.end(result)
    return result


def _describe_batch(batch) -> str:
    if isinstance(batch, np.ndarray):
        return f"an array of dtype {batch.dtype} and shape {batch.shape}"
    return f"a {type(batch).__name__}"


class _Distinct:
    """Counts the distinct configurations a trial proposed, in O(n log n) overall.

    Batches wait in a list until they outnumber the sorted set of distinct configurations
    seen so far (and at least ``_COMPACT_AT`` rows), then merge into it: the set at least
    doubles between merges, so no row is sorted more than a logarithmic number of times.
    """

    def __init__(self, space: ControlSpace) -> None:
        self.space = space
        self.unique: np.ndarray | None = None  # flat codes, or rows when they do not fit
        self.pending: list[np.ndarray] = []
        self.pending_rows = 0

    def add(self, rows: np.ndarray) -> None:
        self.pending.append(rows)
        self.pending_rows += len(rows)
        if self.pending_rows > _COMPACT_AT and self.pending_rows > len(self):
            self._merge()

    def __len__(self) -> int:
        return 0 if self.unique is None else len(self.unique)

    def _merge(self) -> None:
        if not self.pending:
            return
        new = np.concatenate(self.pending)
        if self.space.flat_fits:
            new = self.space.flat(new)
        if self.unique is not None:
            new = np.concatenate([self.unique, new])
        self.unique = np.unique(new) if new.ndim == 1 else np.unique(new, axis=0)
        self.pending, self.pending_rows = [], 0

    def count(self) -> int:
        self._merge()
        return len(self)
