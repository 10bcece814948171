"""Stochastic hill climbing with random restarts."""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher


class StochasticHillClimbing(SteppedSearcher):
    """Stochastic hill climbing: move to a random improving neighbour, restart at minima.

    Start at a uniformly random configuration; evaluate all its neighbours; among those
    strictly lower than the current cost pick one at random and move there; when none is
    lower (a local minimum), restart at a uniformly random configuration.

    Options:
      neighbourhood: "axis" (±1 along each dimension, up to 2*ndim; default) or "full"
        (all 3**ndim - 1 combinations).
      choice: "uniform" (every improving neighbour equally likely; default) or
        "proportional" (probability proportional to the improvement, so steeper steps
        are likelier).

    Batches: like rrhc, a restart asks for the start point together with its neighbours,
    and each later step asks for the current point's neighbours.
    """

    def __init__(self, space, rng, *, neighbourhood: str = "axis", choice: str = "uniform") -> None:
        super().__init__(space, rng)
        if choice not in ("uniform", "proportional"):
            raise ValueError(f"choice must be 'uniform' or 'proportional', got {choice!r}")
        self._neighbours = self.neighbourhood(neighbourhood)
        self.choice = choice

    def search(self) -> Search:
        rng = self.rng
        while True:
            x = self.random_start()
            nb = self._neighbours(x)
            self.emit("sweep", src=x.tolist(), n=len(nb), offset=1)
            costs = yield np.concatenate([x[None], nb])
            fx, costs = float(costs[0]), costs[1:]
            while True:
                gain = fx - costs
                better = (gain > 0).nonzero()[0]
                if not len(better):
                    break  # a local minimum: restart
                if self.choice == "uniform":
                    k = int(better[rng.integers(len(better))])
                else:
                    w = gain[better]
                    k = int(better[rng.choice(len(better), p=w / w.sum())])
                self.moved(x, nb[k], costs[k])
                x, fx = nb[k].copy(), float(costs[k])
                nb = self._neighbours(x)
                self.emit("sweep", src=x.tolist(), n=len(nb), offset=0)
                costs = yield nb


@hookimpl
def register_searchers(register):
    register("stochastic-hc", StochasticHillClimbing)
