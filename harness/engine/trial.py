"""One trial: its parts built from its spec, its targets resolved, one search run (or, for a
closed-loop cell, one receding-horizon drive: :mod:`harness.engine.drive`), and its result."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from harness.engine.drive import run_drive
from harness.engine.evaluation import Evaluation
from harness.engine.jit import TrialClock
from harness.engine.loop import Evaluate, SearchLoop, Simulate, TrialListener, build_models
from harness.engine.run_length import exact_trial, uses_exact
from harness.registry.registry import PluginError, Registry, build, plugin_call
from harness.results import TargetResult, TrialResult, trial_fields
from harness.space import ControlSpace
from harness.specs import TrialSpec, canonical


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
    table: Any = None  # the harness.engine.tables.Table, when the space was tabulated
    evaluation: Evaluation | None = None  # what ``evaluate`` calls (its ``mode`` says which)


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
    h_name = spec.cell.heuristic.name
    out = []
    for t in spec.cell.targets:
        if t.value == "global":
            if table is not None:
                value = table.minimum
            elif callable(getattr(heuristic, "global_minimum", None)):
                value = plugin_call(
                    f"heuristic {h_name!r} global_minimum()",
                    heuristic.global_minimum,
                    kind="heuristic",
                )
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
            f_opt = plugin_call(f"heuristic {h_name!r} optimum()", optimum, kind="heuristic")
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
            what = f"heuristic {h_name!r} count_at_most()"
            k = plugin_call(what, heuristic.count_at_most, value + t.tol, kind="heuristic")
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
        return run_drive(spec, registry, listener, tables)
    clock = TrialClock()  # numba's one-off compiling is the worker's cost, not the trial's
    parts = build_parts(spec, registry, tables)
    targets = _resolve_targets(spec, parts)
    names = (spec.searcher.name, spec.cell.heuristic.name)
    if uses_exact(spec.cell, parts.searcher, parts.space.n_config):
        # computed, not searched: nothing to record (a recorder is never started)
        outcome = exact_trial(parts, targets, spec.cell.budget, names)
        return _result(spec, parts, targets, outcome, clock, "exact")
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
    result = _result(spec, parts, targets, loop, clock)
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
        value = plugin_call(f"{kind} {name!r} {method}()", call, kind=kind)
        try:
            canonical(value)
        except (TypeError, ValueError) as err:
            raise PluginError(
                f"{kind} {name!r} {method}() returned something that is not JSON "
                f"(numbers, strings, lists, dicts): {err}"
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
    spec: TrialSpec,
    parts: TrialParts,
    targets,
    loop,
    clock: TrialClock,
    run_length: str = "simulated",
) -> TrialResult:
    """The trial's record from a finished :class:`SearchLoop` or an exact run's outcome; its
    ``wall_s`` is read from ``clock`` last, so that it counts the distinct configurations too."""
    instance = _instance(spec, parts)
    distinct = loop.distinct if run_length == "exact" else loop.seen.count()
    return TrialResult(
        **trial_fields(spec),
        n_config=parts.space.n_config,
        budget=loop.budget,
        instance=instance,
        targets={t.label: t for t in targets},
        best_cost=float(loop.best),
        cycles=loop.cycles,
        distinct=distinct,
        wall_s=clock.seconds(),
        exhausted=loop.exhausted,
        trace=loop.trace,
        run_length=run_length,
    )
