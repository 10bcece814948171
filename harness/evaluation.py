"""How a batch of configurations becomes costs: from a table, from separable terms, or directly.

Three paths, chosen once per trial, every one counting the same cycles:

* **table**: the cell's exact cost table (``harness.tables``) is indexed by flat codes;
* **separable**: a heuristic that declares ``separable_terms()`` (see ``harness.protocols``)
  is a sum of per-dimension terms of the controls, so a batch costs a gather and an add per
  dimension, added left to right exactly as the heuristic's own ``cost`` adds them: the costs
  equal the elementwise formula to the bit, which targets and ``K`` depend on;
* **direct**: the simulator predicts the rollouts and the heuristic scores them.

The table and separable paths never call the simulator (the rollout is ``None``; a recorder
simulates the paths it draws itself). Each path also has a form for a handful of rows given
as Python lists, which the trial loop uses for small batches, where numpy's fixed cost per
call would dominate.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harness.plugins import PluginError
from harness.protocols import Rollout
from harness.space import ControlSpace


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
        self.table_costs = table_costs
        self.terms: np.ndarray | None = None
        if table_costs is not None:
            self.mode = "table"
        elif callable(getattr(heuristic, "separable_terms", None)):
            self.terms = self._separable_terms()
            self._terms_lists = self.terms.tolist()
            self.mode = "separable"
        else:
            self.mode = "direct"

    def _separable_terms(self) -> np.ndarray:
        space = self.space
        try:
            terms = self.heuristic.separable_terms()
        except Exception as err:
            raise PluginError(
                f"heuristic {self.h_name!r} separable_terms() raised {type(err).__name__}: {err}"
            ) from err
        terms = np.asarray(terms, dtype=np.float64)
        if terms.shape != (space.ndim, space.n_per_dim):
            raise PluginError(
                f"heuristic {self.h_name!r} separable_terms() returned shape {terms.shape}; "
                f"expected ({space.ndim}, {space.n_per_dim}): one row per dimension, one "
                f"column per grid value"
            )
        return np.ascontiguousarray(terms)

    # ---- numpy batches

    def __call__(self, batch: np.ndarray, codes: np.ndarray | None = None):
        """``(costs, rollout)`` for an int64 batch ``(n, ndim)``; ``codes`` are its flat codes
        when the caller has them (the table path needs them)."""
        if self.mode == "table":
            if codes is None:
                codes = self.space.flat(batch)
            return self.table_costs[codes], None
        if self.mode == "separable":
            cols = batch.T
            terms = self.terms
            costs = terms[0].take(cols[0])
            for j in range(1, len(terms)):
                costs += terms[j].take(cols[j])
            return costs, None
        return self.direct(batch)

    def simulate(self, batch: np.ndarray) -> Rollout:
        try:
            return self.simulator.rollout(self.space.values(batch))
        except Exception as err:
            raise PluginError(
                f"simulator {self.s_name!r} raised {type(err).__name__}: {err}"
            ) from err

    def direct(self, batch: np.ndarray):
        """Simulate and score, whatever the mode (tables are built and checked with this)."""
        rollout = self.simulate(batch)
        try:
            costs = np.asarray(self.heuristic.cost(rollout), dtype=np.float64)
        except Exception as err:
            raise PluginError(
                f"heuristic {self.h_name!r} raised {type(err).__name__}: {err}"
            ) from err
        return costs, rollout

    # ---- a few rows as Python lists

    def small(self, rows: list[list[int]], codes: list[int] | None, batch: np.ndarray):
        """``(costs as a list of floats, rollout)`` for rows given both as lists and as the
        int64 ``batch`` they came from; the same numbers as :meth:`__call__`."""
        if self.mode == "separable":
            terms = self._terms_lists
            costs = []
            for row in rows:
                c = terms[0][row[0]]
                for j in range(1, len(row)):
                    c += terms[j][row[j]]
                costs.append(c)
            return costs, None
        if self.mode == "table":
            return self.table_costs[codes].tolist(), None
        costs, rollout = self.direct(batch)
        if costs.shape != (len(rows),):
            return costs, rollout  # the caller reports the wrong count
        return costs.tolist(), rollout
