"""What the suite-runner, store and report tests share: scenario text, command lines, results."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

from harness.results import TargetResult, TrialResult, trial_fields
from harness.space import ControlSpace
from harness.specs import TrialSpec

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


def bowl(
    name: str = "bowl",
    *,
    ndim: int = 2,
    ndiv: int = 3,
    f: int | str | None = 2,
    targets: str = "[0.0]",
    budget: int | str = 400,
    searchers: str = '["rrhc", "random"]',
    sweep: str | None = None,
    **more: str,
) -> str:
    """A ``[[scenario]]`` of Eq. 1 on the identity simulator; ``more`` adds ``key = value``
    lines (values as TOML text), ``f=None`` leaves the heuristic's default frequency."""
    heuristic = '"bowl-cosine"' if f is None else f'{{ name = "bowl-cosine", f = {f} }}'
    lines = [
        "[[scenario]]",
        f'name = "{name}"',
        f"space = {{ ndim = {ndim}, ndiv = {ndiv}, low = 0.0, high = 1.0 }}",
        'simulator = "identity"',
        f"heuristic = {heuristic}",
        f"targets = {targets}",
        f"budget = {budget}",
        *(f"{k} = {v}" for k, v in more.items()),
        f"searchers = {searchers}",
    ]
    if sweep is not None:
        lines.append(f"sweep = {sweep}")
    return "\n".join(lines) + "\n"


def drive(
    name: str = "drive",
    *,
    cycles_per_step: int = 20,
    max_steps: int = 10,
    heuristic: str = '"path-clearance"',
    searchers: str = '["random"]',
    sweep: str | None = None,
    length: float = 3.0,
) -> str:
    """A closed-loop ``[[scenario]]``: the robot in a short wide corridor, coarse control."""
    lines = [
        "[[scenario]]",
        f'name = "{name}"',
        "space = { ndim = 4, ndiv = 3, low = -2.1, high = 2.1 }",
        'simulator = "diff-drive"',
        f"heuristic = {heuristic}",
        'world = { name = "perlin-corridor", preset = "wide", '
        f"length = {length}, resolution = 0.001 }}",
        f"closed_loop = {{ cycles_per_step = {cycles_per_step}, max_steps = {max_steps} }}",
        f"searchers = {searchers}",
    ]
    if sweep is not None:
        lines.append(f"sweep = {sweep}")
    return "\n".join(lines) + "\n"


def suite(name: str, trials: int, seed: int, *scenarios: str) -> str:
    """A scenario file: the ``[suite]`` table, then the scenarios."""
    head = f'[suite]\nname = "{name}"\ntrials = {trials}\nseed = {seed}\n'
    return "\n".join([head, *scenarios])


def write(directory: Path, text: str, filename: str = "suite.toml") -> Path:
    path = directory / filename
    path.write_text(text)
    return path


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
