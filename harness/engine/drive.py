"""Closed-loop (receding-horizon) MPC: the robot drives the whole corridor.

Design notes: docs/design-notes.md, `harness.engine.drive`.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from harness.engine.evaluation import Evaluation
from harness.engine.jit import TrialClock
from harness.engine.loop import SearchLoop, build_models
from harness.engine.tables import Tables, uses_table
from harness.errors import HillbenchError
from harness.registry.registry import PluginError, Registration, Registry, build, plugin_call
from harness.results import TargetResult, TrialResult, trial_fields
from harness.space import ControlSpace
from harness.specs import TrialSpec, canonical

#: The keys of ``closed_loop = { ... }`` and what each takes.
CLOSED_LOOP_KEYS = {
    "cycles_per_step": "search cycles per control step (an integer >= 1)",
    "execute_segments": "segments of each step's best plan the robot drives (1..ndim, default 1)",
    "max_steps": "the drive's step limit (an integer >= 1, default 200)",
    "plant": 'the simulator the robot is driven on, if not the planning one: "mujoco-drive" '
    'or { name = "...", option = value }',
}
STOPS = ("end", "collision", "max_steps", "exhausted")
_WORLD_CACHE_SIZE = 3  # a 10 m corridor's distance field is ~40 MB at 1 mm
#: worlds this process has built (:func:`_world`): the estimate's pilots tell a drive that
#: built its world (and paid for its lazy parts, such as a corridor's distance field, in its
#: first step), a cost of the world paid once per worker, from one that found it built
WORLD_BUILDS = {"count": 0}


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
    # the simulator the plans are executed on, as written: {"name": ..., option: value};
    # None: the planning simulator itself
    plant: dict[str, Any] | None = None

    @property
    def plant_options(self) -> dict[str, Any]:
        return {k: v for k, v in (self.plant or {}).items() if k != "name"}

    @property
    def budget(self) -> int:
        """The most cycles a drive can use."""
        return self.cycles_per_step * self.max_steps

    def describe(self) -> dict:
        out = asdict(self)
        if self.plant is None:  # absent otherwise: identities of drives without one unchanged
            del out["plant"]
        return out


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
    plant = _plant(value["plant"]) if "plant" in value else None
    return ClosedLoop(cps, seg, steps, plant)


def _plant(value: Any) -> dict[str, Any]:
    """``plant = "name"`` or ``{ name = "...", option = value }``, as a table with its name."""
    if isinstance(value, str) and value:
        return {"name": value}
    if isinstance(value, dict) and isinstance(value.get("name"), str) and value["name"]:
        return dict(value)
    raise ClosedLoopError(
        "closed_loop.plant",
        f'must be a simulator name or a table with its name, e.g. plant = "mujoco-drive" or '
        f'plant = {{ name = "mujoco-drive", friction = 0.5 }}, got {value!r}',
    )


def check_parts(
    world: Any, simulator: Any, world_name: str | None, sim_name: str, plant: Any = None
) -> None:
    """Raise :class:`ClosedLoopError` when the world or simulator (or the plant, if any)
    cannot drive a closed loop."""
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
    if plant is None:
        return
    name, sim = plant
    if getattr(sim, "start", None) is None or not callable(getattr(sim, "advance", None)):
        raise ClosedLoopError(
            "closed_loop.plant",
            f"plant {name!r} has no start pose (a `start` attribute and `advance(control, "
            f"segments)`), so the robot cannot be driven on it; use a simulator that has them",
        )
    try:  # each step re-seats the planning model at the plant's pose
        simulator.start = simulator.start
    except AttributeError as err:
        raise ClosedLoopError(
            "simulator",
            f"simulator {sim_name!r} cannot be placed at the plant's pose (its `start` cannot "
            f"be set: {err}); closed_loop.plant needs a planning simulator whose start is "
            f"settable",
        ) from err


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
    loop: ClosedLoop,
    end: float,
    stop: str,
    steps: list[StepResult],
    table_s: float,
    drifts: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The ``drive`` dict of a drive's TrialResult: per-drive metrics and every step.

    With a plant (``drifts``, one per step: ``plan_end`` and ``drift``), the drive also has
    ``plant`` (its name), ``drift_mean`` and ``drift_max`` (metres), and every step record
    its ``plan_end`` and ``drift``; without one, none of these keys exist, so a drive
    without a plant is recorded exactly as before plants existed."""
    regrets = [s.regret for s in steps if s.regret is not None]
    found = [s.found for s in steps if s.found is not None]
    record = {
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
    if drifts is not None:
        values = [x["drift"] for x in drifts]
        record["plant"] = loop.plant["name"]
        record["drift_mean"] = float(np.mean(values)) if values else None
        record["drift_max"] = float(np.max(values)) if values else None
        for step, x in zip(record["step_records"], drifts, strict=True):
            step.update(x)
    return record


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
    """One control step: the trial loop itself (:class:`harness.engine.loop.SearchLoop`) with the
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


# --------------------------------------------------------------------------- the world

_WORLDS: OrderedDict[str, Any] = OrderedDict()


def world_key(spec: TrialSpec, registry: Registry) -> str:
    """What a drive's world is made from: the world plugin's code (its fingerprint, as in
    :meth:`~harness.registry.Registry.trial_code`), its options and the trial's world seed."""
    comp = spec.cell.world
    return canonical([registry.fingerprint("world", comp.name), comp.describe(), spec.world_seed])


def _world(spec: TrialSpec, registry: Registry, rng: np.random.Generator):
    """The trial's world, from a small per-process cache keyed by :func:`world_key`: every
    searcher and every cycles-per-step cell of a trial index drives the same corridor (its seed
    depends on the world options and trial index only), and a long corridor's distance field
    costs more to build than a short drive (12 drives on 2 corridors: 3.2 s cached, 13 s not).
    A world is only read by a drive, never changed."""
    key = world_key(spec, registry)
    world = _WORLDS.get(key)
    if world is None:
        comp = spec.cell.world
        world = build(registry.get("world", comp.name), rng, **comp.options)
        WORLD_BUILDS["count"] += 1
        _WORLDS[key] = world
        while len(_WORLDS) > _WORLD_CACHE_SIZE:
            _WORLDS.popitem(last=False)
    else:
        _WORLDS.move_to_end(key)
    return world


# --------------------------------------------------------------------------- the drive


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


def _driven_path(name: str, path: Any) -> np.ndarray:
    """The points of what ``advance()`` returned; a PluginError naming the simulator else."""
    positions = getattr(path, "positions", None)
    pts = None if positions is None else np.asarray(positions, dtype=np.float64)
    if pts is None or pts.ndim != 3 or pts.shape[0] != 1 or pts.shape[2] != 2 or not len(pts[0]):
        got = type(path).__name__ if pts is None else f"positions of shape {pts.shape}"
        raise PluginError(
            f"simulator {name!r} advance() returned {got}; expected a one-row Rollout with "
            f"positions (1, points, 2)"
        )
    return pts[0]


@dataclass
class _Drive:
    """What one drive is built from, once, before its first step."""

    spec: TrialSpec
    space: ControlSpace
    loop: ClosedLoop
    world: Any
    heuristic: Any
    simulator: Any
    searcher: Registration
    direct: Evaluation  # simulate and score
    tables: Tables
    tabulate: bool  # each step's landscape is tabulated (the cell's table policy)
    tol: float  # the tolerance of "found the step's optimum"
    seeds: np.random.SeedSequence  # step k's searcher: the k-th child
    end: float
    plant: Any = None  # the simulator the plans are driven on (None: ``simulator`` itself)
    drifts: list[dict[str, Any]] = field(default_factory=list)  # per step, with a plant

    @property
    def robot(self) -> Any:
        """The simulator whose state is where the robot is: the plant, if any."""
        return self.simulator if self.plant is None else self.plant

    @property
    def names(self) -> tuple[str, str, str]:
        """The searcher, heuristic and simulator names, for error messages."""
        cell = self.spec.cell
        return self.spec.searcher.name, cell.heuristic.name, cell.simulator.name


def _build_drive(spec: TrialSpec, registry: Registry, tables: Tables | None) -> _Drive:
    """The drive's parts, checked to be able to drive (a :class:`PluginError` else)."""
    cell = spec.cell
    space = ControlSpace(**cell.space)
    loop = parse_closed_loop(cell.closed_loop, space.ndim)
    world_rng, heuristic_rng, searcher_rng = spec.rngs()
    world = _world(spec, registry, world_rng) if cell.world is not None else None
    heuristic, simulator = build_models(cell, registry, space, world, heuristic_rng)
    plant = None
    if loop.plant is not None:
        reg = registry.get("simulator", loop.plant["name"])
        plant = build(reg, space, world, **loop.plant_options)
    try:
        check_parts(
            world,
            simulator,
            cell.world.name if cell.world else None,
            cell.simulator.name,
            None if plant is None else (loop.plant["name"], plant),
        )
    except ClosedLoopError as err:
        raise PluginError(str(err)) from err
    return _Drive(
        spec=spec,
        space=space,
        loop=loop,
        world=world,
        heuristic=heuristic,
        simulator=simulator,
        searcher=registry.get("searcher", spec.searcher.name),
        direct=Evaluation(space, heuristic, simulator, (cell.heuristic.name, cell.simulator.name)),
        tables=tables if tables is not None else Tables(cache_dir=False),
        tabulate=uses_table(cell, heuristic, space.n_config),
        tol=next((t.tol for t in cell.targets if t.value == "global"), 1e-9),
        seeds=searcher_rng.bit_generator.seed_seq,
        end=float(world.end),
        plant=plant,
    )


def _drive_listener(listener: Any, d: _Drive) -> Any:
    """The listener started on the drive, or None: a trial recorder that cannot draw drives
    (no ``drive_start``) is dropped, and the drive runs unrecorded."""
    if listener is None or not callable(getattr(listener, "drive_start", None)):
        return None
    space, simulator = d.space, d.simulator
    listener.drive_start(
        {
            "spec": d.spec,
            "world": d.world,
            "space": space,
            "closed_loop": d.loop,
            "end": d.end,
            # predictions from the current pose, for a recorder that draws candidates
            "simulate": lambda batch: simulator.rollout(space.values(batch)),
        }
    )
    return listener


def _landscape(d: _Drive) -> tuple[float | None, Evaluation, float]:
    """The step's optimum, what its costs come from, and the seconds tabulating took: the
    whole space tabulated at the current pose when the cell allows, else direct evaluation
    and no optimum."""
    t0 = time.perf_counter()
    if not d.tabulate:
        return None, d.direct, time.perf_counter() - t0
    table = d.tables.compute(d.spec, d.space, d.heuristic, d.simulator, d.direct.direct)
    _, h_name, sim_name = d.names
    evaluation = Evaluation(d.space, d.heuristic, d.simulator, (h_name, sim_name), table.costs)
    return table.minimum, evaluation, time.perf_counter() - t0


def _step_searcher(d: _Drive, warm: np.ndarray | None) -> Any:
    """A fresh searcher for the next step, seeded by the next child of the trial's searcher
    seed sequence, warm-started from ``warm`` when it takes ``warm(plan)``."""
    searcher = build(
        d.searcher, d.space, np.random.default_rng(d.seeds.spawn(1)[0]), **d.spec.searcher.options
    )
    if warm is not None and callable(getattr(searcher, "warm", None)):
        plugin_call(f"searcher {d.names[0]!r} warm()", searcher.warm, warm.copy(), kind="searcher")
    return searcher


def _advance(d: _Drive, control) -> tuple[Any, np.ndarray, dict[str, Any] | None]:
    """Execute ``control``'s first segments: the path driven, its points and, with a plant,
    the drift (the plant drives; the planning model says where the plan would have ended)."""
    segs = d.loop.execute_segments
    advance = f"simulator {d.names[2]!r} advance()"
    if d.plant is None:
        path = plugin_call(advance, d.simulator.advance, control, segs, kind="simulator")
        return path, _driven_path(d.names[2], path), None
    planned = plugin_call(advance, d.simulator.advance, control, segs, kind="simulator")
    path = plugin_call(
        f"plant {d.loop.plant['name']!r} advance()",
        d.plant.advance,
        control,
        segs,
        kind="simulator",
    )
    plan_end = _driven_path(d.names[2], planned)[-1]
    pts = _driven_path(d.loop.plant["name"], path)
    drift = {
        "plan_end": [float(v) for v in plan_end],
        "drift": float(np.hypot(*(pts[-1] - plan_end))),
    }
    return path, pts, drift


def _execute(
    d: _Drive,
    k: int,
    pose: list[float],
    res: _Search,
    optimum: float | None,
    *,
    wall_s: float,
    table_s: float,
) -> tuple[StepResult, Any, dict[str, Any] | None]:
    """Drive the first ``execute_segments`` of the step's best plan; the step's record, the
    path driven and, with a plant, the drift: where the planning model put the end of the
    executed segments (``plan_end``) and how far the plant's end is from it (``drift``, m).
    Progress and clearance are taken up to the first wall contact, if any."""
    control = d.space.values(res.best_row[None])[0]
    path, pts, drift = _advance(d, control)
    world = d.spec.cell.world.name if d.spec.cell.world is not None else "world"
    clear = plugin_call(f"world {world!r} distance()", d.world.distance, pts, kind="world")
    clear = np.asarray(clear, dtype=np.float64)
    hit = np.flatnonzero(clear <= 0.0)
    upto = int(hit[0]) if len(hit) else len(pts) - 1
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
        found=None if optimum is None else bool(res.best <= optimum + d.tol),
        cycles_to_optimum=res.hit,
        end_pose=[float(v) for v in d.robot.start],
        progress=float(
            plugin_call(f"world {world!r} progress()", d.world.progress, pts[upto], kind="world")
        ),
        clearance=float(clear[: upto + 1].min()),
        collided=bool(len(hit)),
        wall_s=wall_s,
        table_s=table_s,
    )
    return step, path, drift


def _drive_steps(d: _Drive, listener: Any) -> tuple[list[StepResult], str, float]:
    """The receding-horizon loop: search from the current pose, execute, repeat until a stop.
    Returns the steps, why the drive stopped (:data:`STOPS`) and the seconds tabulating."""
    s_name, h_name, sim_name = d.names
    steps: list[StepResult] = []
    table_total = 0.0
    warm: np.ndarray | None = None
    offset = 0  # cycles so far: a recorder's cycle axis runs over the whole drive
    for k in range(d.loop.max_steps):
        pose = [float(v) for v in d.robot.start]
        if d.plant is not None:  # plan from where the robot is
            what = f"simulator {sim_name!r} start (set)"
            plugin_call(what, setattr, d.simulator, "start", tuple(pose), kind="simulator")
        optimum, evaluation, table_s = _landscape(d)
        table_total += table_s
        searcher = _step_searcher(d, warm)
        if listener is not None:
            listener.step(k, pose, offset)
        t_s = time.perf_counter()
        res = _search(
            searcher, evaluation, d.space, d.loop.cycles_per_step, optimum, d.tol,
            (s_name, h_name), listener, offset,
        )  # fmt: skip
        wall_s = time.perf_counter() - t_s
        offset += res.cycles
        if res.best_row is None:
            return steps, "exhausted", table_total
        step, path, drift = _execute(d, k, pose, res, optimum, wall_s=wall_s, table_s=table_s)
        steps.append(step)
        if drift is not None:
            d.drifts.append(drift)
        if listener is not None:
            listener.executed(k, step, path)
        if step.collided:
            return steps, "collision", table_total
        if step.progress >= d.end:
            return steps, "end", table_total
        warm = shifted_plan(res.best_row, d.loop.execute_segments)
    return steps, "max_steps", table_total


def _drive_result(
    d: _Drive, steps: list[StepResult], stop: str, table_s: float, clock: TrialClock
) -> TrialResult:
    """The drive as a trial's result: target ``end``, the mean per-step regret as
    ``best_cost`` (the mean best cost when no step was tabulated) and the ``drive`` record."""
    drive = drive_record(d.loop, d.end, stop, steps, table_s, d.drifts if d.plant else None)
    regrets = [s.regret for s in steps if s.regret is not None]
    if regrets:
        best_cost = float(np.mean(regrets))
    elif steps:
        best_cost = float(np.mean([s.best_cost for s in steps]))
    else:
        best_cost = math.inf
    (_, h_name, _), heuristic, world = d.names, d.heuristic, d.world
    instance = {}
    if callable(getattr(heuristic, "instance", None)):
        instance = plugin_call(
            f"heuristic {h_name!r} instance()", heuristic.instance, kind="heuristic"
        )
    if callable(getattr(world, "describe", None)):
        w_name = d.spec.cell.world.name
        instance = {
            **instance,
            "world": plugin_call(f"world {w_name!r} describe()", world.describe, kind="world"),
        }
    reached_at = drive["cycles"] if drive["reached"] else None
    return TrialResult(
        **trial_fields(d.spec),
        n_config=d.space.n_config,
        budget=d.loop.budget,
        instance=instance,
        targets={"end": TargetResult("end", d.end, 0.0, reached_at, None)},
        best_cost=best_cost,
        cycles=drive["cycles"],
        distinct=int(sum(s.distinct for s in steps)),
        wall_s=clock.seconds(),
        exhausted=stop == "exhausted",
        trace=[],
        drive=drive,
    )


def run_drive(
    spec: TrialSpec, registry: Registry, listener: Any = None, tables: Any = None
) -> TrialResult:
    """Drive the corridor once (the trial ``spec`` of a closed-loop cell).

    ``listener`` is a :class:`DriveListener` (anything without ``drive_start`` is ignored).
    Exceptions raised inside a plugin come out as :class:`PluginError` naming the plugin."""
    clock = TrialClock()  # numba's one-off compiling is the worker's, not the drive's
    d = _build_drive(spec, registry, tables)
    listener = _drive_listener(listener, d)
    steps, stop, table_s = _drive_steps(d, listener)
    result = _drive_result(d, steps, stop, table_s, clock)
    if listener is not None:
        listener.end(result)
    return result
