"""Resolved, hashable descriptions of cells and trials, and the seeds they derive."""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_TOL = 1e-9


def canonical(obj: Any) -> str:
    """A stable JSON text for hashing: sorted keys, no spaces."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_jsonable)


def _jsonable(obj: Any):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON-able: {obj!r}")


def digest(obj: Any, n: int = 16) -> str:
    """The first ``n`` hex digits of the sha256 of ``obj``'s canonical JSON."""
    return hashlib.sha256(canonical(obj).encode()).hexdigest()[:n]


def seed_of(obj: Any) -> int:
    """A 60-bit seed from a stable hash of ``obj``: independent of run order, process and
    machine. Every seed taken from a hash comes from here."""
    return int(digest(obj, 15), 16)


_UNSAFE = re.compile(r"[^A-Za-z0-9._,=+-]+")


def path_stem(text: Any, limit: int = 80) -> str:
    """A file-name-safe stem for a name, distinct for distinct names.

    A name that is already safe (letters, digits, ``._,=+-``) is kept as it is; any other is
    cleaned and gets a short hash of the exact name, so ``x/y`` and ``x_y`` (or ``<a>`` and
    ``_a_``) never share a file: ``x_y`` and ``x_y-1f2e3d4c``. Long names are cut and hashed.
    Every output path made from a scenario, cell, searcher or suite name goes through here.
    """
    text = str(text)
    clean = _UNSAFE.sub("_", text).strip("._")
    if clean == text and 0 < len(text) <= limit:
        return text
    keep = max(1, limit - 9)
    return f"{(clean or '_')[:keep]}-{digest(text, 8)}"


def options_label(name: str, options: dict[str, Any]) -> str:
    """``rrhc``, ``rrhc[memory=True]``: a plugin by its name and sorted options, everywhere
    (the tables, the report, the recordings' paths and ``hillbench recordings``)."""
    if not options:
        return name
    return name + "[" + ",".join(f"{k}={v}" for k, v in sorted(options.items())) + "]"


def cell_label(cell: dict[str, Any]) -> str:
    """``space.ndim=3`` (the sweep's keys in the scenario's order); ``default`` unswept."""
    return ",".join(f"{k}={v}" for k, v in cell.items()) or "default"


# -- labels of a stored configuration (a cell's ``describe()``, as the store keeps it) ------

#: the paper's control resolutions of the robot (ndim 4): ndiv 3 is coarse, 5 fine
RESOLUTION = {3: "coarse", 5: "fine"}


def world_label(config: dict[str, Any]) -> str | None:
    """``perlin-corridor[length=8.0,preset=wide]`` (options sorted); None without a world."""
    w = config.get("world")
    if not w:
        return None
    return options_label(w["name"], w.get("options") or {})


def corridor_label(config: dict[str, Any]) -> str:
    """A corridor by its ``preset`` (``wide``), else the world's label; ``-`` without a world."""
    opts = (config.get("world") or {}).get("options") or {}
    if "preset" in opts:
        return str(opts["preset"])
    return world_label(config) or "-"


def corridor_preset(config: dict[str, Any], *names: str) -> str | None:
    """``wide`` or ``thin`` when the world's preset, its name or one of ``names`` (the
    scenario, the cell) says so: the paper's two corridors; else None."""
    w = config.get("world") or {}
    opts = w.get("options") or {}
    for v in (opts.get("preset"), w.get("name"), *names):
        for p in ("wide", "thin"):
            if isinstance(v, str) and p in v.lower():
                return p
    return None


def resolution_name(config: dict[str, Any]) -> str | None:
    """``coarse`` or ``fine`` for the paper's 4-segment control spaces, else None."""
    space = config.get("space", {})
    return RESOLUTION.get(space.get("ndiv")) if space.get("ndim") == 4 else None


def resolution_label(config: dict[str, Any], named: bool = True) -> str:
    """``coarse (ndiv=3)``, or ``ndiv=6`` for a space the paper has no name for (``named``:
    whether the paper's names apply, i.e. the cell is a robot in a corridor)."""
    ndiv = config.get("space", {}).get("ndiv")
    base = f"ndiv={ndiv}" if ndiv is not None else ""
    name = resolution_name(config) if named else None
    return f"{name} ({base})" if name else base


@dataclass(frozen=True)
class Component:
    """A plugin name with its options, as a scenario names it."""

    name: str
    options: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> dict:
        return {"name": self.name, "options": dict(self.options)}

    @property
    def label(self) -> str:
        return options_label(self.name, self.options)


#: the value of a target measured from the heuristic's continuous optimum: "f_opt+0.01"
PRECISION_PREFIX = "f_opt+"


def _short(x: float) -> str:
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))


@dataclass(frozen=True)
class Target:
    """A benchmark cost: a number, ``"global"`` (the landscape's grid minimum), or
    ``"f_opt+p"`` (:meth:`precision` p above the heuristic's continuous optimum, BBOB's f_opt).
    """

    value: float | str
    tol: float = DEFAULT_TOL

    @classmethod
    def above_optimum(cls, precision: float, tol: float = DEFAULT_TOL) -> Target:
        """The target ``{ precision = p }`` of a scenario file: cost <= optimum() + p."""
        return cls(PRECISION_PREFIX + _short(float(precision)), tol)

    @property
    def precision(self) -> float | None:
        """p of a target ``"f_opt+p"``; None for a number or ``"global"``."""
        if isinstance(self.value, str) and self.value.startswith(PRECISION_PREFIX):
            return float(self.value[len(PRECISION_PREFIX) :])
        return None

    @property
    def label(self) -> str:
        """``"0.05"``, ``"global"``, ``"f_opt+0.01"``: short, never equal for different values."""
        if isinstance(self.value, str):
            return self.value
        return _short(self.value)


@dataclass(frozen=True)
class CellSpec:
    """One point of a scenario's sweep, with everything resolved."""

    suite: str
    scenario: str
    cell: dict[str, Any]
    space: dict[str, Any]
    simulator: Component
    heuristic: Component
    world: Component | None
    targets: tuple[Target, ...]
    budget: int
    stop: str = "targets"
    evaluation: str = "auto"
    table_limit: int = 2_000_000
    closed_loop: dict[str, Any] | None = None  # receding-horizon drives (harness/engine/drive.py)
    # seconds a trial may run before its worker is stopped (not in the identity: it decides
    # whether a trial fails, not its numbers)
    trial_timeout: float | None = None
    # "simulate", "exact" or "auto" (exact when n_config > exact_above): engine/run_length.py.
    # Not in describe(): a trial's identity says whether *it* is computed (Registry.trial_code)
    run_length: str = "simulate"
    exact_above: int = 0

    def describe(self) -> dict:
        """Everything that determines the cell's numbers (names excluded)."""
        out = {
            "space": self.space,
            "simulator": self.simulator.describe(),
            "heuristic": self.heuristic.describe(),
            "world": self.world.describe() if self.world else None,
            "targets": [[t.value, t.tol] for t in self.targets],
            "budget": self.budget,
            "stop": self.stop,
        }
        if self.closed_loop is not None:  # absent otherwise: open-loop identities unchanged
            out["closed_loop"] = dict(self.closed_loop)
        return out

    @property
    def label(self) -> str:
        return cell_label(self.cell)

    def exact_for(self, searcher: object, n_config: int) -> bool:
        """Whether a trial by ``searcher`` (the object or its class) gets an exact run length
        (harness/engine/run_length.py): the one place it is decided, for the trial and its identity.
        ``"exact"``: whenever the searcher offers ``exact_visits``; ``"auto"``: when the space
        has more than ``exact_above`` configurations too. Never for ``stop = "budget"``."""
        if self.stop != "targets" or not callable(getattr(searcher, "exact_visits", None)):
            return False
        if self.run_length == "exact":
            return True
        return self.run_length == "auto" and n_config > self.exact_above

    def instance_describe(self) -> dict:
        """What determines a trial's world and heuristic instance (not targets or budget)."""
        return {
            "space": self.space,
            "simulator": self.simulator.describe(),
            "heuristic": self.heuristic.describe(),
            "world": self.world.describe() if self.world else None,
        }


@dataclass(frozen=True)
class TrialSpec:
    """One trial: a cell, a searcher, a trial index and the suite seed."""

    cell: CellSpec
    searcher: Component
    trial: int
    suite_seed: int

    @property
    def seed(self) -> int:
        """The trial's instance seed: the same for every searcher, so comparisons are paired.

        It draws the heuristic's instance (Eq. 1's ``d``) and keys cost tables.
        """
        return seed_of([self.suite_seed, self.cell.instance_describe(), self.trial])

    @property
    def world_seed(self) -> int:
        """The world's seed: the suite seed, the world (name and options) and the trial index.

        It leaves out the space, the simulator and the heuristic, so cells that differ only in
        control resolution (the paper's coarse and fine control) meet the same corridors.
        """
        world = self.cell.world.describe() if self.cell.world else None
        return seed_of([self.suite_seed, world, self.trial])

    def rngs(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        """Generators for the world, the heuristic instance and the searcher."""
        searcher_key = seed_of(self.searcher.describe())
        return (
            np.random.default_rng(np.random.SeedSequence(self.world_seed)),
            np.random.default_rng(np.random.SeedSequence([self.seed, 0])),
            np.random.default_rng(np.random.SeedSequence([self.seed, 1, searcher_key])),
        )

    def identity(self, code: dict[str, str | None] | None = None) -> str:
        """A hash of everything that determines this trial's result.

        ``code`` is :meth:`harness.registry.Registry.trial_code`: the fingerprints of the
        harness and of this trial's searcher, heuristic, simulator and world (DESIGN.md,
        Identity). Without it the hash covers the trial's description only.
        """
        return digest(
            {
                "cell": self.cell.describe(),
                "searcher": self.searcher.describe(),
                "trial": self.trial,
                "suite_seed": self.suite_seed,
                "code": code or {},
            },
            24,
        )


@dataclass
class Suite:
    """A scenario file, validated: its cells, each with its searchers and number of trials."""

    path: Path
    name: str
    trials: int
    seed: int
    cells: list[tuple[CellSpec, list[Component], int]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # what validation adjusted, with its line

    def trial_specs(self) -> list[TrialSpec]:
        """Every trial of the suite: cells × searchers × trial indices."""
        out = []
        for cell, searchers, trials in self.cells:
            for searcher in searchers:
                for k in range(trials):
                    out.append(TrialSpec(cell, searcher, k, self.seed))
        return out
