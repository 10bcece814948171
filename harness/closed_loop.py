"""Closed-loop (receding-horizon) MPC: the robot drives the whole corridor.

A cell with ``closed_loop = { cycles_per_step = N, execute_segments = 1, max_steps = 200 }``
runs *drives* instead of single control selections. A drive is one trial (one world
instance, one searcher, one seed): at every control step the searcher gets a fresh budget
of ``N`` cycles from the robot's current pose, the robot executes the first
``execute_segments`` segments of the best plan found, and the next step starts from the pose
reached. The drive ends when the robot passes the world's ``end`` (``stop = "end"``), touches
a wall on the executed path (``"collision"``), runs out of steps (``"max_steps"``) or the
searcher proposes nothing (``"exhausted"``).

What the parts must offer (documented in harness/protocols.py and docs/plugins.md): the
simulator ``start`` (the pose) and ``advance(control, segments)``; the world ``end``,
``progress(points)`` and ``distance(points)``. The harness never reads inside a pose, so a
third-party simulator that offers these two members drives unchanged.

Per step the whole control space is tabulated at the current pose (when the cell's
``evaluation`` and ``table_limit`` allow: path-clearance with diff-drive has a fast path,
31 ms for the fine 1,185,921-configuration space), which gives the step's exact optimum,
the regret (best found - optimum) and whether the step found the optimum within its budget;
the searcher's costs are then looked up in that table (bit-identical to direct evaluation,
checked on a sample every step). Every proposal is a cycle; a step always spends its whole
budget (the searcher cannot know it has found the optimum). ``wall_s`` of a step is the
search (ask, evaluate, tell), ``table_s`` the tabulation.

Seeds: the world, heuristic and searcher streams are the trial's (:meth:`TrialSpec.rngs`);
step ``k``'s searcher is a fresh instance seeded by the ``k``-th child of the trial's
searcher seed sequence. Nothing depends on the executor or on order.

Warm starts: a searcher with ``warm(plan)`` gets, before every step but the first, the
previous step's best configuration shifted left by the executed segments, **the freed
entries repeating the old last entry** (``[u1, u2, u3, u4]`` after one executed segment
becomes ``[u2, u3, u4, u4]``: keep turning as planned rather than go straight).

The drive's :class:`~harness.trial.TrialResult`: ``cycles`` is the drive's total,
``budget`` is ``cycles_per_step * max_steps``, target ``"end"`` is reached (at the drive's
total cycles) when the robot passes the finish and censored otherwise, ``best_cost`` is the
mean per-step regret (the mean best cost when no step could be tabulated), and ``drive``
holds the per-drive metrics and every step (:func:`drive_record`; stored by
harness/drive_store.py).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from harness.errors import HillbenchError
from harness.evaluation import Evaluation
from harness.plugins import PluginError, Registry, build
from harness.results import TargetResult, TrialResult, trial_fields
from harness.space import ControlSpace
from harness.specs import TrialSpec, canonical
from harness.trial import TRIAL_KINDS, SearchLoop, build_models

#: The keys of ``closed_loop = { ... }`` and what each takes.
CLOSED_LOOP_KEYS = {
    "cycles_per_step": "search cycles per control step (an integer >= 1)",
    "execute_segments": "segments of each step's best plan the robot drives (1..ndim, default 1)",
    "max_steps": "the drive's step limit (an integer >= 1, default 200)",
}
STOPS = ("end", "collision", "max_steps", "exhausted")
_WORLD_CACHE_SIZE = 3  # a 10 m corridor's distance field is ~40 MB at 1 mm


class ClosedLoopError(HillbenchError):
    """A ``closed_loop`` setting or part is unusable. ``key`` is the scenario key to blame
    (``closed_loop.cycles_per_step``, ``world``, ``simulator``)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class ClosedLoop:
    cycles_per_step: int
    execute_segments: int = 1
    max_steps: int = 200

    @property
    def budget(self) -> int:
        """The most cycles a drive can use."""
        return self.cycles_per_step * self.max_steps

    def describe(self) -> dict:
        return asdict(self)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def parse_closed_loop(value: Any, ndim: int) -> ClosedLoop:
    """The validated setting of a scenario's ``closed_loop``; :class:`ClosedLoopError` else."""
    example = "closed_loop = { cycles_per_step = 100, execute_segments = 1, max_steps = 200 }"
    if not isinstance(value, dict):
        raise ClosedLoopError("closed_loop", f"must be a table, e.g. {example}")
    for key in value:
        if key not in CLOSED_LOOP_KEYS:
            raise ClosedLoopError(
                f"closed_loop.{key}",
                f"unknown closed_loop key {key!r}; accepted: {', '.join(CLOSED_LOOP_KEYS)}",
            )
    if "cycles_per_step" not in value:
        raise ClosedLoopError("closed_loop", f"needs cycles_per_step, e.g. {example}")
    cps = value["cycles_per_step"]
    if not _is_int(cps) or cps < 1:
        raise ClosedLoopError(
            "closed_loop.cycles_per_step",
            f"must be an integer >= 1 (the search cycles per control step), got {cps!r}",
        )
    seg = value.get("execute_segments", 1)
    if not _is_int(seg) or not 1 <= seg <= ndim:
        raise ClosedLoopError(
            "closed_loop.execute_segments",
            f"must be an integer in 1..{ndim} (space.ndim), got {seg!r}",
        )
    steps = value.get("max_steps", 200)
    if not _is_int(steps) or steps < 1:
        raise ClosedLoopError("closed_loop.max_steps", f"must be an integer >= 1, got {steps!r}")
    return ClosedLoop(cps, seg, steps)


def check_parts(world: Any, simulator: Any, world_name: str | None, sim_name: str) -> None:
    """Raise :class:`ClosedLoopError` when the world or simulator cannot drive a closed loop."""
    if world is None:
        raise ClosedLoopError(
            "world",
            'closed_loop needs a world with an end to drive to, e.g. world = "perlin-corridor"',
        )
    missing = [m for m in ("progress", "distance") if not callable(getattr(world, m, None))]
    end = getattr(world, "end", None)
    if end is None or isinstance(end, bool) or not isinstance(end, int | float) or not end > 0:
        raise ClosedLoopError(
            "world",
            f"world {world_name!r} has no end (a finish distance `end` > 0, got {end!r}), so "
            f"a closed-loop drive cannot finish; give the world one (perlin-corridor: raise "
            f"length above lead_in + run_out) or remove closed_loop",
        )
    if missing:
        raise ClosedLoopError(
            "world",
            f"world {world_name!r} has no {' or '.join(m + '(points)' for m in missing)}; "
            f"closed_loop measures progress and clearance with them (see docs/plugins.md)",
        )
    if getattr(simulator, "start", None) is None or not callable(
        getattr(simulator, "advance", None)
    ):
        raise ClosedLoopError(
            "simulator",
            f"simulator {sim_name!r} has no start pose (a `start` attribute and "
            f"`advance(control, segments)`), so the robot cannot move between steps; use "
            f'simulator = "diff-drive" or add them (see docs/plugins.md), or remove closed_loop',
        )


# ---------------------------------------------------------------------------- results


@dataclass
class StepResult:
    """One control step of a drive."""

    step: int
    pose: list[float]  # where the step started (the simulator's start)
    plan: list[int]  # the best configuration found
    control: list[float]  # its physical control
    cycles: int
    distinct: int
    best_cost: float
    optimum: float | None  # the step's exact grid minimum (None: not tabulated)
    regret: float | None  # best_cost - optimum
    found: bool | None  # best_cost <= optimum + tol
    cycles_to_optimum: int | None
    end_pose: list[float]  # where the executed segments took the robot
    progress: float  # metres along the course at the step's end (or at the collision)
    clearance: float  # smallest wall distance on the executed path (up to a collision)
    collided: bool
    wall_s: float  # the search: ask, evaluate, tell
    table_s: float  # tabulating the step's landscape


def drive_record(
    loop: ClosedLoop, end: float, stop: str, steps: list[StepResult], table_s: float
) -> dict[str, Any]:
    """The ``drive`` dict of a drive's TrialResult: per-drive metrics and every step."""
    regrets = [s.regret for s in steps if s.regret is not None]
    found = [s.found for s in steps if s.found is not None]
    return {
        "closed_loop": loop.describe(),
        "stop": stop,
        "reached": stop == "end",
        "collisions": int(sum(s.collided for s in steps)),
        "progress": steps[-1].progress if steps else 0.0,
        "end": float(end),
        "min_clearance": min((s.clearance for s in steps), default=None),
        "steps": len(steps),
        "cycles": int(sum(s.cycles for s in steps)),
        "wall_s_per_step": float(np.mean([s.wall_s for s in steps])) if steps else 0.0,
        "table_s": float(table_s),
        "mean_regret": float(np.mean(regrets)) if regrets else None,
        "found_rate": float(np.mean(found)) if found else None,
        "step_records": [asdict(s) for s in steps],
    }


# ------------------------------------------------------------------------ the step search


@dataclass
class _Search:
    best: float
    best_row: np.ndarray | None
    cycles: int
    distinct: int
    hit: int | None
    exhausted: bool


def _search(
    searcher: Any,
    evaluation: Evaluation,
    space: ControlSpace,
    budget: int,
    optimum: float | None,
    tol: float,
    names: tuple[str, str],
    listener: Any = None,
    offset: int = 0,
) -> _Search:
    """One control step: the trial loop itself (:class:`harness.trial.SearchLoop`) with the
    step's budget, run to it whatever it finds; ``hit`` is the cycle the step's optimum was
    first met."""
    targets = [] if optimum is None else [TargetResult("optimum", optimum, tol, None, None)]
    loop = SearchLoop(
        space, searcher, evaluation, targets, budget,
        stop_on_targets=False, names=names, listener=listener, offset=offset,
    )  # fmt: skip
    loop.run()
    hit = targets[0].cycles if targets else None
    return _Search(loop.best, loop.best_row, loop.cycles, loop.seen.count(), hit, loop.exhausted)


def shifted_plan(plan: np.ndarray, segments: int) -> np.ndarray:
    """The warm start: ``plan`` shifted left by ``segments``, the last entry repeated."""
    plan = np.asarray(plan, dtype=np.int64)
    return np.concatenate([plan[segments:], np.repeat(plan[-1:], segments)])


# --------------------------------------------------------------------------- the drive

_WORLDS: OrderedDict[str, Any] = OrderedDict()


def _world(spec: TrialSpec, registry: Registry, rng: np.random.Generator):
    """The trial's world, from a small per-process cache: every searcher and every
    cycles-per-step cell of a trial index drives the same corridor (its seed depends on the
    world options and trial index only), and a long corridor's field is costly to build.
    A world is only read by a drive, never changed."""
    comp = spec.cell.world
    reg = registry.get("world", comp.name)
    key = canonical([comp.describe(), spec.world_seed, reg.origin, registry.versions()])
    world = _WORLDS.get(key)
    if world is None:
        world = build(reg, rng, **comp.options)
        _WORLDS[key] = world
        while len(_WORLDS) > _WORLD_CACHE_SIZE:
            _WORLDS.popitem(last=False)
    else:
        _WORLDS.move_to_end(key)
    return world


class DriveListener:
    """What a drive recorder implements (all called only when attached): ``drive_start``
    marks it as one; ``batch`` and ``events`` are the trial listener's, with ``cycle``
    counted over the whole drive."""

    def drive_start(self, context: dict[str, Any]) -> None: ...

    def step(self, step: int, pose: list[float], cycle: int) -> None: ...

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None: ...

    def events(self, cycle: int, events: list) -> None: ...

    def executed(self, step: int, result: StepResult, path) -> None: ...

    def end(self, result: TrialResult) -> None: ...


def run_drive(
    spec: TrialSpec, registry: Registry, listener: Any = None, tables: Any = None
) -> TrialResult:
    """Drive the corridor once (the trial ``spec`` of a closed-loop cell).

    ``listener`` is a :class:`DriveListener` (anything without ``drive_start`` is ignored).
    Exceptions raised inside a plugin come out as :class:`PluginError` naming the plugin."""
    from harness.tables import Tables, uses_table

    t0 = time.perf_counter()
    cell = spec.cell
    space = ControlSpace(**cell.space)
    loop = parse_closed_loop(cell.closed_loop, space.ndim)
    world_rng, heuristic_rng, searcher_rng = spec.rngs()
    world = _world(spec, registry, world_rng) if cell.world is not None else None
    heuristic, simulator = build_models(cell, registry, space, world, heuristic_rng)
    try:
        check_parts(world, simulator, cell.world.name if cell.world else None, cell.simulator.name)
    except ClosedLoopError as err:
        raise PluginError(str(err)) from err
    s_reg = registry.get("searcher", spec.searcher.name)
    h_name, sim_name, s_name = cell.heuristic.name, cell.simulator.name, spec.searcher.name
    tol = next((t.tol for t in cell.targets if t.value == "global"), 1e-9)
    tables = tables if tables is not None else Tables(cache_dir=False)
    tabulate = uses_table(cell, heuristic, space.n_config)
    seeds = searcher_rng.bit_generator.seed_seq
    end = float(world.end)

    def call(what: str, name: str, fn, *args):
        try:
            return fn(*args)
        except Exception as err:
            raise PluginError(f"{what} {name!r} raised {type(err).__name__}: {err}") from err

    direct = Evaluation(space, heuristic, simulator, (h_name, sim_name))  # simulate and score

    if listener is not None and not callable(getattr(listener, "drive_start", None)):
        listener = None  # a trial recorder that cannot draw drives: the drive runs unrecorded
    if listener is not None:
        listener.drive_start(
            {
                "spec": spec,
                "world": world,
                "space": space,
                "closed_loop": loop,
                "end": end,
                # predictions from the current pose, for a recorder that draws candidates
                "simulate": lambda batch: simulator.rollout(space.values(batch)),
            }
        )
    steps: list[StepResult] = []
    table_total = 0.0
    warm: np.ndarray | None = None
    stop = "max_steps"
    offset = 0
    for k in range(loop.max_steps):
        pose = [float(v) for v in simulator.start]
        t_tab = time.perf_counter()
        if tabulate:
            table = tables.compute(spec, space, heuristic, simulator, direct.direct)
            optimum = table.minimum
            evaluation = Evaluation(space, heuristic, simulator, (h_name, sim_name), table.costs)
        else:
            optimum, evaluation = None, direct
        table_s = time.perf_counter() - t_tab
        table_total += table_s
        step_rng = np.random.default_rng(seeds.spawn(1)[0])
        searcher = build(s_reg, space, step_rng, **spec.searcher.options)
        if warm is not None and callable(getattr(searcher, "warm", None)):
            call("searcher", s_name, searcher.warm, warm.copy())
        if listener is not None:
            listener.step(k, pose, offset)
        t_s = time.perf_counter()
        res = _search(
            searcher,
            evaluation,
            space,
            loop.cycles_per_step,
            optimum,
            tol,
            (s_name, h_name),
            listener,
            offset,
        )
        wall_s = time.perf_counter() - t_s
        offset += res.cycles
        if res.best_row is None:
            stop = "exhausted"
            break
        control = space.values(res.best_row[None])[0]
        path = call("simulator", sim_name, simulator.advance, control, loop.execute_segments)
        pts = np.asarray(path.positions, dtype=np.float64)[0]
        clear = np.asarray(world.distance(pts), dtype=np.float64)
        hit = np.flatnonzero(clear <= 0.0)
        upto = int(hit[0]) if len(hit) else len(pts) - 1
        progress = float(world.progress(pts[upto]))
        step = StepResult(
            step=k,
            pose=pose,
            plan=res.best_row.tolist(),
            control=control.tolist(),
            cycles=res.cycles,
            distinct=res.distinct,
            best_cost=res.best,
            optimum=optimum,
            regret=None if optimum is None else res.best - optimum,
            found=None if optimum is None else bool(res.best <= optimum + tol),
            cycles_to_optimum=res.hit,
            end_pose=[float(v) for v in simulator.start],
            progress=progress,
            clearance=float(clear[: upto + 1].min()),
            collided=bool(len(hit)),
            wall_s=wall_s,
            table_s=table_s,
        )
        steps.append(step)
        if listener is not None:
            listener.executed(k, step, path)
        if step.collided:
            stop = "collision"
            break
        if progress >= end:
            stop = "end"
            break
        warm = shifted_plan(res.best_row, loop.execute_segments)

    drive = drive_record(loop, end, stop, steps, table_total)
    regrets = [s.regret for s in steps if s.regret is not None]
    best_cost = (
        float(np.mean(regrets))
        if regrets
        else float(np.mean([s.best_cost for s in steps]))
        if steps
        else math.inf
    )
    instance = heuristic.instance() if callable(getattr(heuristic, "instance", None)) else {}
    if callable(getattr(world, "describe", None)):
        instance = {**instance, "world": world.describe()}
    result = TrialResult(
        **trial_fields(spec),
        n_config=space.n_config,
        budget=loop.budget,
        instance=instance,
        targets={
            "end": TargetResult(
                "end", end, 0.0, drive["cycles"] if drive["reached"] else None, None
            )
        },
        best_cost=best_cost,
        cycles=drive["cycles"],
        distinct=int(sum(s.distinct for s in steps)),
        wall_s=time.perf_counter() - t0,
        exhausted=stop == "exhausted",
        trace=[],
        drive=drive,
    )
    if listener is not None:
        listener.end(result)
    return result


TRIAL_KINDS["closed_loop"] = run_drive
