"""hillbench: a plugin-based benchmarking harness for control-selection search.

This package is the whole API a plugin author imports::

    from harness import hookimpl, BaseSearcher, ControlSpace, Rollout, Event
"""

from harness import closed_loop  # noqa: F401  (registers the closed-loop trial kind)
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
from harness.space import ControlSpace
from harness.specs import CellSpec, Component, Target, TrialSpec
from harness.trial import TrialResult, run_trial

__version__ = "0.1.0"

__all__ = [
    "BaseSearcher",
    "CellSpec",
    "Component",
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
    "hookimpl",
    "hookspec",
    "load_registry",
    "run_trial",
]
