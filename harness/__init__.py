"""hillbench: a plugin-based benchmarking harness for control-selection search.

This package is the whole API a plugin author imports::

    from harness import hookimpl, BaseSearcher, ControlSpace, Rollout, Event
"""

from harness import _moved
from harness.bounds import MAX_BATCH, MAX_ELEMENTS, check_size
from harness.hookspecs import hookimpl, hookspec
from harness.protocols import (
    BaseSearcher,
    Event,
    ExactRun,
    Heuristic,
    Rollout,
    Searcher,
    Simulator,
    World,
)
from harness.registry.registry import PluginError, Registration, Registry, load_registry
from harness.results import TrialResult
from harness.space import ControlSpace
from harness.specs import CellSpec, Component, Target, TrialSpec

__version__ = "0.2.0"

_moved.install()  # the module paths of hillbench 0.1 still import, with a warning

#: Names of the engine, imported when first used: ``import harness`` (every plugin does) loads
#: the plugin API and the registry, not the trial loop.
_LAZY = {
    "run_trial": "harness.engine.trial",
    "CostOracle": "harness.engine.evaluation",
    "oracle_cost": "harness.engine.evaluation",
    "flat_code": "harness.engine.evaluation",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")


__all__ = [
    "BaseSearcher",
    "CellSpec",
    "Component",
    "CostOracle",
    "ControlSpace",
    "Event",
    "ExactRun",
    "Heuristic",
    "PluginError",
    "Registration",
    "Registry",
    "Rollout",
    "Searcher",
    "Simulator",
    "Target",
    "TrialResult",
    "TrialSpec",
    "World",
    "MAX_BATCH",
    "MAX_ELEMENTS",
    "check_size",
    "flat_code",
    "hookimpl",
    "hookspec",
    "load_registry",
    "oracle_cost",
    "run_trial",
]
