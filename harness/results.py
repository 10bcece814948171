"""What one trial measured: :class:`TrialResult` and its :class:`TargetResult` per target.

These are the records every other part passes around: the trial loop makes them, the
executors ship them, the store keeps them, the statistics and the report read them. They
depend on nothing that runs a trial, so the store (and anything that only reads results)
stays below the runner.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from harness.space import ControlSpace
from harness.specs import TrialSpec
from harness.usertext import ERROR_CHARS, clip


@dataclass
class TargetResult:
    label: str
    value: float
    tol: float
    cycles: int | None
    K: int | None


@dataclass
class TrialResult:
    """Everything one trial measured. ``targets[label].cycles`` is None when censored."""

    suite: str
    scenario: str
    cell: dict[str, Any]
    searcher: str
    searcher_options: dict[str, Any]
    trial: int
    seed: int
    n_config: int
    budget: int
    instance: dict[str, Any]
    targets: dict[str, TargetResult]
    best_cost: float
    cycles: int
    distinct: int
    wall_s: float
    exhausted: bool = False
    trace: list[tuple[int, float]] = field(default_factory=list)
    error: str | None = None
    drive: dict[str, Any] | None = None  # a closed-loop drive's metrics and steps
    # "simulated" (the search ran) or "exact" (its run length was computed: run_length.py)
    run_length: str = "simulated"

    def cycles_to(self, label: str) -> int | None:
        return self.targets[label].cycles

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["targets"] = {
            k: {"value": t.value, "tol": t.tol, "cycles": t.cycles, "K": t.K}
            for k, t in self.targets.items()
        }
        out["trace"] = [[int(c), float(v)] for c, v in self.trace]
        # strict JSON has no Infinity or NaN: a trial that evaluated nothing has no best cost
        if not np.isfinite(out["best_cost"]):
            out["best_cost"] = None
        for t in out["targets"].values():
            if not np.isfinite(t["value"]):
                t["value"] = None
        return out


def trial_fields(spec: TrialSpec) -> dict[str, Any]:
    """The fields of a :class:`TrialResult` that say which trial it is (from its spec)."""
    return {
        "suite": spec.cell.suite,
        "scenario": spec.cell.scenario,
        "cell": dict(spec.cell.cell),
        "searcher": spec.searcher.name,
        "searcher_options": dict(spec.searcher.options),
        "trial": spec.trial,
        "seed": spec.seed,
    }


def failed_result(spec: TrialSpec, err: BaseException) -> TrialResult:
    """The record of a trial whose plugin raised: kept, marked, and left out of statistics."""
    return TrialResult(
        **trial_fields(spec),
        n_config=ControlSpace(**spec.cell.space).n_config,
        budget=spec.cell.budget,
        instance={},
        targets={
            t.label: TargetResult(t.label, float("nan"), t.tol, None, None)
            for t in spec.cell.targets
        },
        best_cost=float("nan"),
        cycles=0,
        distinct=0,
        wall_s=0.0,
        # a plugin's message may be megabytes: each stored failure keeps its start
        error=clip(f"{type(err).__name__}: {err}", ERROR_CHARS),
    )
