"""How a batch of configurations becomes costs: from a table, from separable terms, or directly.

Design notes: docs/design-notes.md, `harness.engine.evaluation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from harness.protocols import Rollout
from harness.registry.registry import PluginError, plugin_call
from harness.space import ControlSpace

_NO_TERMS = np.empty((0, 0), dtype=np.float64)
_NO_TABLE = np.empty(0, dtype=np.float64)
_NO_CODES = np.empty(0, dtype=np.int64)


class OutsideSpace(Exception):
    """A batch row outside the space; ``row`` is its index in the batch."""

    def __init__(self, row: int) -> None:
        super().__init__(row)
        self.row = row


@dataclass(frozen=True)
class CostOracle:
    """The costs of every configuration of a trial, as data: what ``lookahead`` receives.

    ``mode`` is ``"table"`` (``table`` holds the cost of every flat C-order code,
    ``terms`` is empty) or ``"separable"`` (``terms[j, v]`` is the term of value ``v``
    along dimension ``j``, shape ``(ndim, n_per_dim)``; ``table`` is empty). A row's cost is
    ``oracle_cost(terms, table, n_per_dim, rows, i)`` in compiled code, or
    :meth:`costs` for a batch: the very numbers the trial loop computes, to the bit.
    """

    mode: str
    n_per_dim: int
    terms: np.ndarray
    table: np.ndarray

    def costs(self, batch: np.ndarray) -> np.ndarray:
        """The costs of an int64 batch ``(n, ndim)`` inside the space."""
        batch = np.ascontiguousarray(batch, dtype=np.int64)
        out = np.empty(len(batch), dtype=np.float64)
        _oracle_costs(self.terms, self.table, self.n_per_dim, batch, out)
        return out


class Evaluation:
    """Costs for batches of one trial; ``mode`` is ``"table"``, ``"separable"`` or ``"direct"``."""

    def __init__(
        self,
        space: ControlSpace,
        heuristic: Any,
        simulator: Any,
        names: tuple[str, str],
        table_costs: np.ndarray | None = None,
    ) -> None:
        self.space = space
        self.heuristic = heuristic
        self.simulator = simulator
        self.h_name, self.s_name = names
        self._rollout = f"simulator {self.s_name!r} rollout()"  # what the guard says, made once
        self._cost = f"heuristic {self.h_name!r} cost()"
        self.table_costs = table_costs
        self.terms: np.ndarray | None = None
        if table_costs is not None:
            self.mode = "table"
            table_costs = np.ascontiguousarray(table_costs, dtype=np.float64)
        elif callable(getattr(heuristic, "separable_terms", None)):
            self.terms = self._separable_terms()
            self.mode = "separable"
        else:
            self.mode = "direct"
        self._table = _NO_TABLE if table_costs is None else table_costs
        self._terms = _NO_TERMS if self.terms is None else self.terms
        self._flat, self._top, self._npd = space.flat_fits, space.max_index, space.n_per_dim

    def _separable_terms(self) -> np.ndarray:
        space = self.space
        terms = plugin_call(
            f"heuristic {self.h_name!r} separable_terms()",
            self.heuristic.separable_terms,
            kind="heuristic",
        )
        terms = np.asarray(terms, dtype=np.float64)
        if terms.shape != (space.ndim, space.n_per_dim):
            raise PluginError(
                f"heuristic {self.h_name!r} separable_terms() returned shape {terms.shape}; "
                f"expected ({space.ndim}, {space.n_per_dim}): one row per dimension, one "
                f"column per grid value"
            )
        return np.ascontiguousarray(terms)

    def checked(self, batch: np.ndarray):
        """``(codes or None, costs, rollout or None)`` for an int64 batch ``(n, ndim)``.

        Raises :class:`OutsideSpace` for a row outside the space. ``codes`` are the flat
        codes when the space has them; the costs come from the compiled pass on the table
        and separable paths, from the simulator and heuristic on the direct one (the caller
        checks their count).
        """
        batch = np.ascontiguousarray(batch)
        n = len(batch)
        flat = self._flat
        codes = np.empty(n, dtype=np.int64) if flat else _NO_CODES
        costs = np.empty(n if self.mode != "direct" else 0, dtype=np.float64)
        bad = _pass(batch, self._top, self._npd, flat, self._terms, self._table, codes, costs)
        if bad >= 0:
            raise OutsideSpace(bad)
        rollout = None
        if self.mode == "direct":
            costs, rollout = self.direct(batch)
        return (codes if flat else None), costs, rollout

    def oracle(self) -> CostOracle | None:
        """The costs as data (table or separable terms); None when they need simulating."""
        if self.mode == "direct":
            return None
        return CostOracle(self.mode, self._npd, self._terms, self._table)

    def __call__(self, batch: np.ndarray):
        """``(costs, rollout)`` for an int64 batch ``(n, ndim)`` inside the space."""
        try:
            _, costs, rollout = self.checked(batch)
        except OutsideSpace as err:
            raise ValueError(f"{batch[err.row].tolist()} lies outside the space") from None
        return costs, rollout

    def simulate(self, batch: np.ndarray) -> Rollout:
        controls = self.space.values(batch)
        return plugin_call(self._rollout, self.simulator.rollout, controls, kind="simulator")

    def direct(self, batch: np.ndarray):
        """Simulate and score, whatever the mode (tables are built and checked with this)."""
        rollout = self.simulate(batch)
        costs = plugin_call(self._cost, self.heuristic.cost, rollout, kind="heuristic")
        return np.asarray(costs, dtype=np.float64), rollout


@numba.njit(inline="always")
def flat_code(rows, i, npd):  # pragma: no cover - compiled
    """The flat C-order code of ``rows[i]`` (Horner's rule, dimension 0 most significant)."""
    c = 0
    for j in range(rows.shape[1]):
        c = c * npd + rows[i, j]
    return c


@numba.njit(inline="always")
def separable_cost(terms, rows, i):  # pragma: no cover - compiled
    """The separable cost of ``rows[i]``: its terms added left to right, dimension 0 first."""
    acc = terms[0, rows[i, 0]]
    for j in range(1, rows.shape[1]):
        acc += terms[j, rows[i, j]]
    return acc


@numba.njit(inline="always")
def oracle_cost(terms, table, npd, rows, i):  # pragma: no cover - compiled
    """The cost of ``rows[i]`` from a :class:`CostOracle`'s arrays, as the trial loop costs it."""
    if terms.shape[0]:
        return separable_cost(terms, rows, i)
    return table[flat_code(rows, i, npd)]


@numba.njit(cache=True, nogil=True)
def _oracle_costs(terms, table, npd, rows, out):  # pragma: no cover - compiled
    for i in range(rows.shape[0]):
        out[i] = oracle_cost(terms, table, npd, rows, i)


@numba.njit(cache=True, nogil=True)
def _pass(batch, top, npd, flat, terms, table, codes, costs):  # pragma: no cover - compiled
    """Bounds, flat codes and (table or separable) costs of a batch, in one pass.

    Returns the index of the first row outside the space, or -1. Separable costs add the
    terms left to right, as ``cost`` must; table costs look the codes up.
    """
    n, ndim = batch.shape
    for i in range(n):
        for j in range(ndim):
            v = batch[i, j]
            if v < 0 or v > top:
                return i
        if flat:
            codes[i] = flat_code(batch, i, npd)
    if terms.shape[0]:
        for i in range(n):
            costs[i] = separable_cost(terms, batch, i)
    elif table.shape[0]:
        for i in range(n):
            costs[i] = table[codes[i]]
    return -1
