"""The plugin contract kit: the checks every registered plugin passes, importable by anyone.

Design notes: docs/design-notes.md, `harness.testing`.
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
