"""The plugin contract kit: the checks every registered plugin passes, importable by anyone.

A plugin author runs the same checks as hillbench's own contract test, from pytest::

    from harness.testing import check_searcher, check_heuristic

    def test_my_searcher_keeps_the_contract():
        check_searcher(MySearcher, {"step": 2})

    def test_my_heuristic_keeps_the_contract():
        check_heuristic(MyHeuristic)

Each ``check_*`` function raises :class:`AssertionError` with a message that names the
plugin, its options, the space and what went wrong, and returns ``None`` when the plugin
keeps the contract. :func:`run_contract` runs the right checks for a
:class:`~harness.registry.Registration` and returns the failures as strings; it is what
``hillbench plugins --check`` prints.

What is checked (see ``docs/plugins.md`` for the protocols themselves):

- searcher: every ``ask()`` returns an int64 ``ndarray`` of shape ``(n, ndim)`` inside the
  space; ``tell`` accepts every batch it asked (on landscapes with random costs, a single
  bowl and a flat plateau); events are
  ``Event``-like with a ``str`` kind and JSON-able data, and the standard kinds carry
  their fields (``move`` costs agree with the costs told); the same seed gives the same
  batches and events even when numpy's and Python's global generators differ; an empty
  batch has shape ``(0, ndim)`` and stays empty, and a searcher that exhausts has proposed
  every configuration (``exhaustive=True``: exactly once each); through the real trial
  loop the cycles used equal the budget (or the configurations proposed, when exhausted)
  and equal the evaluations made; a searcher offering ``lookahead`` proposes the same rows
  with it as stepping (:func:`check_lookahead`).
- heuristic: ``cost`` returns a finite float64 array of shape ``(n,)`` for batches of
  several sizes; row ``k`` of a batch costs what it costs alone; the same seed gives the
  same instance and costs; ``global_minimum``, ``count_at_most`` and ``instance``, when
  present, agree with a full enumeration of a small space and are JSON-able; a heuristic
  that declares ``separable_terms()`` returns a ``(ndim, 2**ndiv + 1)`` array whose sums,
  added left to right as the harness adds them, equal ``cost`` to the bit.
- simulator: ``rollout`` returns a ``Rollout`` with ``controls`` ``(n, ndim)`` and, when
  present, ``positions`` ``(n, p, 2)``, ``headings`` ``(n, p)``, ``travel`` ``(p,)`` or
  ``(n, p)``, all finite; rows are independent; it is deterministic.
- world: the same seed gives the same ``describe()``, which is JSON-able.

A plugin class can carry a ``contract`` dict to tell :func:`run_contract` how to check it:
``cases`` (searchers: a list of ``{"options": {...}, "exhaustive": bool}``), ``spaces`` (a
list of ``ControlSpace`` keyword dicts), ``cycles`` (searchers: cycles per drive),
``members`` (families: the members to check), ``world`` and ``simulator`` (heuristics and
simulators: the names, or ``{"name": ..., **options}``, of the parts to pair with).
"""

from __future__ import annotations

from harness.testing.common import (
    DEFAULT_CYCLES,
    HARNESS_BUDGETS,
    LANDSCAPES,
    SMALL_SPACES,
    TIMEOUT_S,
    ContractIdentity,
    ContractLandscape,
    ContractSkipped,
    Landscape,
)
from harness.testing.contract import contract_of, run_contract, space_strategy
from harness.testing.heuristic import check_heuristic
from harness.testing.searcher import EXACT_TRIALS, check_lookahead, check_searcher
from harness.testing.simulator import check_simulator
from harness.testing.world import check_world

__all__ = [
    "ContractIdentity",
    "ContractLandscape",
    "ContractSkipped",
    "DEFAULT_CYCLES",
    "EXACT_TRIALS",
    "HARNESS_BUDGETS",
    "LANDSCAPES",
    "Landscape",
    "SMALL_SPACES",
    "TIMEOUT_S",
    "check_heuristic",
    "check_lookahead",
    "check_searcher",
    "check_simulator",
    "check_world",
    "contract_of",
    "run_contract",
    "space_strategy",
]
