"""A small Python API for notebooks: everything the CLI does for one trial, without the CLI.

Design notes: docs/design-notes.md, `harness.api`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from harness.engine.loop import TrialListener
from harness.engine.tables import Tables
from harness.engine.trial import TrialParts, build_parts, run_trial
from harness.registry.registry import Registry, load_registry
from harness.results import TrialResult
from harness.scenario import load_suite
from harness.specs import CellSpec, Component, TrialSpec
from harness.suite.run import Suite


class Session:
    """A loaded scenario file with its plugin registry.

    ``plugins`` are extra plugin module names (as ``--plugin``). Tables of exact ground truth
    are built and cached as the CLI does when the scenario asks for them.
    """

    def __init__(
        self,
        path: str | Path,
        plugins: Iterable[str] = (),
        trials: int | None = None,
        seed: int | None = None,
    ) -> None:
        self.registry: Registry = load_registry(plugins)
        self.suite: Suite = load_suite(path, self.registry, trials=trials, seed=seed)
        self.tables = Tables()

    @property
    def cells(self) -> list[CellSpec]:
        return [cell for cell, _, _ in self.suite.cells]

    def cell(self, scenario: str, **values) -> CellSpec:
        """The cell of ``scenario`` whose swept values include ``values`` (dotted keys)."""
        found = [
            c
            for c in self.cells
            if c.scenario == scenario and all(c.cell.get(k) == v for k, v in values.items())
        ]
        if len(found) != 1:
            options = [f"{c.scenario} {c.cell}" for c in self.cells]
            raise KeyError(
                f"{len(found)} cells match scenario={scenario!r} {values}; cells: {options}"
            )
        return found[0]

    def trial(self, cell: CellSpec, searcher: str | Component, index: int = 0) -> TrialSpec:
        """The trial ``index`` of ``searcher`` (a name or a Component with options) in ``cell``."""
        comp = searcher if isinstance(searcher, Component) else Component(searcher)
        return TrialSpec(cell, comp, index, self.suite.seed)

    def build(self, trial: TrialSpec) -> TrialParts:
        """The trial's world, heuristic, simulator, searcher and evaluator, nothing run yet."""
        return build_parts(trial, self.registry, self.tables)

    def world(self, cell: CellSpec, index: int = 0):
        """The world instance trial ``index`` of ``cell`` meets (the same for every searcher)."""
        first = self.suite.cells[self.cells.index(cell)][1][0]
        return self.build(TrialSpec(cell, first, index, self.suite.seed)).world

    def evaluate(self, trial: TrialSpec | TrialParts, batch: np.ndarray):
        """Costs (and the rollout, when simulated) of a batch of index vectors."""
        parts = trial if isinstance(trial, TrialParts) else self.build(trial)
        return parts.evaluate(np.asarray(batch, dtype=np.int64))

    def run(self, trial: TrialSpec, listener: TrialListener | None = None) -> TrialResult:
        """Run one trial exactly as the suite runner would."""
        return run_trial(trial, self.registry, listener=listener, tables=self.tables)
