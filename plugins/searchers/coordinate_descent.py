"""Coordinate descent on the grid, with random restarts."""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher


class CoordinateDescent(SteppedSearcher):
    """Coordinate descent: minimise along one dimension at a time, restart when no axis helps.

    Start at a uniformly random configuration. A pass visits every dimension once (in a
    fresh random order, or 0, 1, ... with ``order = "cyclic"``) and minimises the cost
    along that dimension with the others held fixed. When a whole pass moves nowhere,
    the point is a minimum along every axis and the searcher restarts at a uniformly
    random configuration.

    Options:
      line: how a dimension is minimised. "full" (default) evaluates every other value
        along the axis in one batch (an exact line search: 2**ndiv cycles) and moves to
        the lowest if it is lower; "step" walks ±1 along the axis, one candidate per ask,
        first probing both directions together and then continuing in the better one
        while it keeps improving.
      order: "random" (default) or "cyclic".
    """

    def __init__(self, space, rng, *, line: str = "full", order: str = "random") -> None:
        super().__init__(space, rng)
        if line not in ("full", "step"):
            raise ValueError(f"line must be 'full' or 'step', got {line!r}")
        if order not in ("random", "cyclic"):
            raise ValueError(f"order must be 'random' or 'cyclic', got {order!r}")
        self.line, self.order = line, order

    def _full(self, x: np.ndarray, fx: float, j: int):
        cand = np.repeat(x[None], self.space.n_per_dim, axis=0)
        cand[:, j] = np.arange(self.space.n_per_dim)
        cand = cand[cand[:, j] != x[j]]
        if not len(cand):
            return x, fx
        self.emit("sweep", src=x.tolist(), n=len(cand), offset=0)
        costs = yield cand
        k = int(np.argmin(costs))
        if costs[k] < fx:
            self.moved(x, cand[k], costs[k])
            return cand[k].copy(), float(costs[k])
        return x, fx

    def _step(self, x: np.ndarray, fx: float, j: int):
        top = self.space.max_index
        unit = np.zeros_like(x)
        unit[j] = 1
        cand = [x + d * unit for d in (-1, 1) if 0 <= x[j] + d <= top]
        if not cand:
            return x, fx
        cand = np.stack(cand)
        self.emit("sweep", src=x.tolist(), n=len(cand), offset=0)
        costs = yield cand
        k = int(np.argmin(costs))
        if not costs[k] < fx:
            return x, fx
        direction = cand[k] - x
        self.moved(x, cand[k], costs[k])
        x, fx = cand[k].copy(), float(costs[k])
        while 0 <= x[j] + direction[j] <= top:
            y = x + direction
            self.emit("sweep", src=x.tolist(), n=1, offset=0)
            c = float((yield y[None])[0])
            if not c < fx:
                break
            self.moved(x, y, c)
            x, fx = y, c
        return x, fx

    def search(self) -> Search:
        minimise = self._full if self.line == "full" else self._step
        ndim = self.space.ndim
        while True:
            x = self.random_start()
            fx = float((yield x[None])[0])
            while True:
                dims = self.rng.permutation(ndim) if self.order == "random" else range(ndim)
                start = fx
                for j in dims:
                    x, fx = yield from minimise(x, fx, int(j))
                if not fx < start:
                    break  # no axis helped: restart


@hookimpl
def register_searchers(register):
    register("coordinate-descent", CoordinateDescent)
