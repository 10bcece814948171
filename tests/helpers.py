"""What the tests share: scenario text and cell builders, command lines, deadlines, results."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from harness.results import TargetResult, TrialResult, trial_fields
from harness.space import ControlSpace
from harness.specs import CellSpec, Component, Target, TrialSpec

T = TypeVar("T")

#: this folder (tests/), and the repository's root
TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


def serial_run(scenario: Path, db: Path, *extra: str) -> list[str]:
    """``hillbench run`` in this process, nothing recorded, no report: a store-only run."""
    return [
        "run", str(scenario), "--db", str(db), "--executor", "serial",
        "--record", "none", "--no-report", *extra,
    ]  # fmt: skip


def stored_trials(db: Path) -> int:
    """Trials in a results database another process may be writing (0 before it exists)."""
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(db, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:  # not created yet
        return 0


def scenario(name: str, **fields: str | None) -> str:
    """A ``[[scenario]]`` table: its name, then one ``key = value`` line a field, in the order
    given (values as TOML text; a field set to None is left out)."""
    lines = ["[[scenario]]", f'name = "{name}"']
    lines += [f"{key} = {value}" for key, value in fields.items() if value is not None]
    return "\n".join(lines) + "\n"


def space(
    ndim: int | str, ndiv: int | str, low: float | str | None = 0.0, high: float | str | None = 1.0
) -> str:
    """A control space as TOML text; ``low=None, high=None`` leave the bounds to their default."""
    bounds = "".join(f", {k} = {v}" for k, v in (("low", low), ("high", high)) if v is not None)
    return f"{{ ndim = {ndim}, ndiv = {ndiv}{bounds} }}"


def wait_until(condition: Callable[[], T], seconds: float, what: str, every: float = 0.2) -> T:
    """Poll ``condition`` until it returns something true, and return that; fail naming
    ``what`` after ``seconds`` (a deadline that guards a hang, never a timing)."""
    deadline = time.monotonic() + seconds
    while not (value := condition()):
        assert time.monotonic() < deadline, f"no {what} in {seconds} s"
        time.sleep(every)
    return value


def stop_group(
    proc: subprocess.Popen, sig: int = signal.SIGTERM, seconds: float = 20
) -> tuple[str | None, str | None]:
    """Send ``sig`` to the process group ``proc`` leads (unless it has ended), SIGKILL the group
    if it has not ended ``seconds`` later; what it wrote to its pipes."""
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    try:
        return proc.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.communicate()


def bowl(
    name: str = "bowl",
    *,
    ndim: int | str = 2,
    ndiv: int | str = 3,
    low: float | str | None = 0.0,
    high: float | str | None = 1.0,
    f: int | str | None = 2,
    targets: str = "[0.0]",
    budget: int | str = 400,
    searchers: str = '["rrhc", "random"]',
    sweep: str | None = None,
    **more: str,
) -> str:
    """Eq. 1 on the identity simulator; ``more`` adds fields (values as TOML text) before the
    searchers, ``f=None`` leaves the heuristic's default frequency."""
    heuristic = '"bowl-cosine"' if f is None else f'{{ name = "bowl-cosine", f = {f} }}'
    return scenario(
        name, space=space(ndim, ndiv, low, high), simulator='"identity"', heuristic=heuristic,
        targets=targets, budget=str(budget), **more, searchers=searchers, sweep=sweep,
    )  # fmt: skip


#: the open-loop robot's control space and world: four coarse controls in a wide corridor
ROBOT_SPACE = space(4, 3, -2.1, 2.1)
WIDE = '{ name = "perlin-corridor", preset = "wide" }'


def corridor(preset: str | None = "wide", **more: float) -> str:
    """A Perlin corridor world as TOML text: its preset (None: none), then ``more`` options."""
    opts = ([f'preset = "{preset}"'] if preset else []) + [f"{k} = {v}" for k, v in more.items()]
    return "{ " + ", ".join(['name = "perlin-corridor"', *opts]) + " }"


def robot(
    name: str = "robot",
    *,
    space: str = ROBOT_SPACE,
    simulator: str = '"diff-drive"',
    heuristic: str = '"path-clearance"',
    world: str = WIDE,
    targets: str = "[0.5]",
    budget: int | str = 700,
    searchers: str = '["rrhc"]',
    **more: str,
) -> str:
    """The robot among walls, open loop (one trajectory a candidate); ``more`` adds fields
    (values as TOML text) before the searchers."""
    return scenario(
        name, space=space, simulator=simulator, heuristic=heuristic, world=world,
        targets=targets, budget=str(budget), **more, searchers=searchers,
    )  # fmt: skip


def drive(
    name: str = "drive",
    *,
    cycles_per_step: int | str = 20,
    max_steps: int = 10,
    simulator: str = '"diff-drive"',
    heuristic: str = '"path-clearance"',
    searchers: str = '["random"]',
    sweep: str | None = None,
    length: float = 3.0,
    world: str | None = None,
    plant: str | None = None,
) -> str:
    """A closed-loop ``[[scenario]]``: the robot in a short wide corridor, coarse control;
    ``world`` replaces the corridor, ``plant`` is the closed loop's plant (TOML text)."""
    loop = f"cycles_per_step = {cycles_per_step}, max_steps = {max_steps}"
    return scenario(
        name, space=ROBOT_SPACE, simulator=simulator, heuristic=heuristic,
        world=world or corridor(length=length, resolution=0.001),
        closed_loop=f"{{ {loop}{'' if plant is None else f', plant = {plant}'} }}",
        searchers=searchers, sweep=sweep,
    )  # fmt: skip


def suite(name: str, trials: int | str, seed: int | None, *scenarios: str) -> str:
    """A scenario file: the ``[suite]`` table (``seed=None`` leaves the default), then the
    scenarios."""
    head = f'[suite]\nname = "{name}"\ntrials = {trials}\n'
    if seed is not None:
        head += f"seed = {seed}\n"
    return "\n".join([head, *scenarios])


def write(directory: Path, text: str, filename: str = "suite.toml") -> Path:
    path = directory / filename
    path.write_text(text)
    return path


def bowl_cell(
    ndim: int,
    ndiv: int,
    *,
    f: float | None = 6.0,
    heuristic: str = "bowl-cosine",
    bounds: bool = True,
    targets: Iterable = (0.0,),
    budget: int = 400,
    **fields: Any,
) -> CellSpec:
    """A cell of Eq. 1 (or another ``heuristic`` of frequency ``f``; None: no options) on the
    identity simulator, in the unit box (``bounds=False``: the space's defaults); ``fields``
    set the rest (suite, scenario, cell, stop, ...)."""
    space = {"ndim": ndim, "ndiv": ndiv, **({"low": 0.0, "high": 1.0} if bounds else {})}
    return CellSpec(**{
        "suite": "t", "scenario": "s", "cell": {}, "space": space,
        "simulator": Component("identity"),
        "heuristic": Component(heuristic, {} if f is None else {"f": f}), "world": None,
        "targets": tuple(Target(t) for t in targets), "budget": budget, **fields,
    })  # fmt: skip


def robot_cell(
    *,
    world: dict | None = None,
    targets: Iterable = ("global",),
    budget: int = 100,
    **fields: Any,
) -> CellSpec:
    """A cell of the robot at coarse control (6561 configurations) in a Perlin corridor of
    options ``world`` (default: the wide preset); ``fields`` set the rest."""
    return CellSpec(**{
        "suite": "t", "scenario": "robot", "cell": {},
        "space": {"ndim": 4, "ndiv": 3, "low": -2.1, "high": 2.1},
        "simulator": Component("diff-drive"), "heuristic": Component("path-clearance"),
        "world": Component("perlin-corridor", {"preset": "wide"} if world is None else world),
        "targets": tuple(Target(t) for t in targets), "budget": budget, **fields,
    })  # fmt: skip


def ask_tell(searcher, cost: Callable, cycles: int, *, empty_round: bool = False) -> list[tuple]:
    """Ask/tell ``searcher`` on ``cost`` until ``cycles`` evaluations or an empty batch:
    [(batch, costs, events)] a round (``empty_round``: the empty batch's round too)."""
    rounds, used = [], 0
    while used < cycles:
        batch = searcher.ask()
        events = list(searcher.pop_events())
        if len(batch) == 0:
            if empty_round:
                rounds.append((batch, np.empty(0), events))
            break
        costs = cost(batch)
        searcher.tell(batch, costs)
        events += searcher.pop_events()
        rounds.append((batch, costs, events))
        used += len(batch)
    return rounds


def result(spec: TrialSpec, **fields) -> TrialResult:
    """A made-up result for ``spec`` (the store and report tests need no real trial);
    ``fields`` override the defaults."""
    out = {
        **trial_fields(spec),
        "n_config": ControlSpace(**spec.cell.space).n_config,
        "budget": spec.cell.budget,
        "instance": {},
        "targets": {
            t.label: TargetResult(t.label, 0.0, t.tol, None, None) for t in spec.cell.targets
        },
        "best_cost": 0.0,
        "cycles": spec.cell.budget,
        "distinct": spec.cell.budget,
        "wall_s": 0.1,
    }
    out.update(fields)
    return TrialResult(**out)


#: the paper's three searchers, and the sweeps the runner tests use
THREE = '["rrhc", "grid-refinement", "random"]'
NDIM_1_2 = '{ "space.ndim" = [1, 2] }'
NDIM_2_3 = '{ "space.ndim" = [2, 3] }'


def into_closed_pipe(*args: str) -> subprocess.CompletedProcess:
    """Run ``hillbench ARGS`` with stdout into a pipe whose reader has already gone.

    The reader closes before the command writes its first byte, which is the earliest ``head``
    can: every write then fails with EPIPE, whatever the machine's load.
    """
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run(
            [sys.executable, "-m", "harness.cli", *args],
            stdout=w,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(w)
