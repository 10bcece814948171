"""Tabu search on the grid, with restarts when it stops improving."""

from __future__ import annotations

from collections import deque

import numpy as np

from harness import CostOracle, hookimpl
from harness.stepper import Search, SteppedSearcher, positive_int
from plugins.searchers._ahead import ComputedAhead, full_fits
from plugins.searchers._tabu_kernel import Ahead


class TabuSearch(ComputedAhead, SteppedSearcher):
    """Tabu search: move to the best non-tabu neighbour, even uphill; recent points are tabu.

    Start at a uniformly random configuration. Each step evaluates the neighbours of the
    current point that are not tabu (the last ``tenure`` points visited) and moves to the
    lowest of them even when it is higher than the current cost, which walks the climber
    out of local minima; the point it leaves becomes tabu. Tabu points are not evaluated
    at all, so no cycle is spent on them. When ``patience`` moves in a row have not
    improved on the best cost of the current run, or every neighbour is tabu, the
    searcher restarts at a uniformly random configuration with an empty tabu list.

    Options:
      tenure: how many recently visited points are tabu (default 2*ndim + 2, enough to
        keep an axis climber from stepping straight back into a minimum it just left).
      patience: moves without a new best of the run before a restart (default 4*ndim).
      neighbourhood: "axis" (default) or "full".

    Batches: a restart asks for the start point together with its neighbours; each
    later step asks for the current point's non-tabu neighbours.

    Lookahead: on table and separable evaluation with nothing recording, the rounds are
    computed ahead in compiled code (plugins/searchers/_tabu_kernel.py) and each ask
    returns many rounds' rows: the same rows in the same order.
    """

    def __init__(
        self,
        space,
        rng,
        *,
        tenure: int | None = None,
        patience: int | None = None,
        neighbourhood: str = "axis",
    ) -> None:
        super().__init__(space, rng)
        ndim = space.ndim
        self.tenure = positive_int("tenure", 2 * ndim + 2 if tenure is None else tenure)
        self.patience = positive_int("patience", 4 * ndim if patience is None else patience)
        self._neighbours = self.neighbourhood(neighbourhood)
        self._full = neighbourhood == "full"
        self._ahead: Ahead | None = None

    def lookahead(self, oracle: CostOracle, budget: int) -> None:
        """The costs as data, before the first ask: compute the rounds ahead from now on."""
        if not self.space.flat_fits:  # tabu points are compared by flat code
            return
        if self._full and not full_fits(self.space):
            return
        self._ahead = Ahead(
            self.space, self.rng, oracle, budget,
            full=self._full, tenure=self.tenure, patience=self.patience,
        )  # fmt: skip

    def search(self) -> Search:
        while True:
            x = self.random_start()
            tabu: deque[tuple[int, ...]] = deque(maxlen=self.tenure)
            nb = self._neighbours(x)
            self.emit("sweep", src=x.tolist(), n=len(nb), offset=1)
            costs = yield np.concatenate([x[None], nb])
            fx, costs = float(costs[0]), costs[1:]
            best, stale = fx, 0
            while len(nb) and stale < self.patience:
                k = int(np.argmin(costs))
                self.moved(x, nb[k], costs[k])
                tabu.append(tuple(x.tolist()))
                x, fx = nb[k].copy(), float(costs[k])
                if fx < best:
                    best, stale = fx, 0
                else:
                    stale += 1
                cand = self._neighbours(x)
                keep = [tuple(r) not in tabu for r in cand.tolist()]
                nb = cand[np.array(keep, dtype=bool)] if len(cand) else cand
                if not len(nb):
                    break
                self.emit("sweep", src=x.tolist(), n=len(nb), offset=0)
                costs = yield nb
            # stalled or boxed in by tabu points: restart


@hookimpl
def register_searchers(register):
    register("tabu", TabuSearch)
