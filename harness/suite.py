"""Running a suite: every trial of every cell, each isolated from the others' failures."""

from __future__ import annotations

import json
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from harness.plugins import PluginError, Registry
from harness.scenario import Suite
from harness.space import ControlSpace
from harness.specs import TrialSpec
from harness.trial import TargetResult, TrialResult, run_trial


def failed_result(spec: TrialSpec, err: BaseException) -> TrialResult:
    """The record of a trial whose plugin raised: kept, marked, and left out of statistics."""
    return TrialResult(
        suite=spec.cell.suite,
        scenario=spec.cell.scenario,
        cell=dict(spec.cell.cell),
        searcher=spec.searcher.name,
        searcher_options=dict(spec.searcher.options),
        trial=spec.trial,
        seed=spec.seed,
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
        error=f"{type(err).__name__}: {err}",
    )


def run_one(spec: TrialSpec, registry: Registry, listener=None, tables=None) -> TrialResult:
    """Run a trial; a plugin that raises gives a failed result instead of an exception."""
    try:
        return run_trial(spec, registry, listener=listener, tables=tables)
    except PluginError as err:
        return failed_result(spec, err)
    except Exception as err:  # a bug outside any plugin still must not sink the suite
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        return failed_result(spec, RuntimeError(f"harness error: {tb}"))


def run_suite(
    suite: Suite,
    registry: Registry,
    specs: Iterable[TrialSpec] | None = None,
    on_result: Callable[[TrialSpec, TrialResult], None] | None = None,
    listener_for: Callable[[TrialSpec], object] | None = None,
    tables=None,
) -> list[TrialResult]:
    """Run trials one after another in this process, in suite order."""
    results = []
    for spec in suite.trial_specs() if specs is None else specs:
        listener = listener_for(spec) if listener_for is not None else None
        result = run_one(spec, registry, listener, tables)
        results.append(result)
        if on_result is not None:
            on_result(spec, result)
    return results


def jsonl_record(result: TrialResult, fields: str = "summary") -> dict:
    """The documented per-trial JSON object (``run --jsonl``)."""
    out = result.to_json()
    if fields == "summary":
        out.pop("trace", None)
    return out


def write_jsonl(path: str | Path, results: Iterable[TrialResult]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as fh:
        for r in results:
            fh.write(json.dumps(jsonl_record(r, "full")) + "\n")
