"""First-improvement hill climbing with random restarts."""

from __future__ import annotations

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher, positive_int


class FirstImprovement(SteppedSearcher):
    """First-improvement hill climbing: take the first improving neighbour, restart at minima.

    Start at a uniformly random configuration. Visit its neighbours in a fresh random
    order and move to the first one strictly lower than the current cost; when no
    neighbour is lower (a local minimum), restart at a uniformly random configuration.

    Options:
      neighbourhood: "axis" (±1 along each dimension, up to 2*ndim; default) or "full"
        (all 3**ndim - 1 combinations).
      batch: neighbours evaluated per ask (default 1). With 1 the climber is the textbook
        one: it evaluates a neighbour, and stops at the first improvement. With k > 1 it
        evaluates k neighbours at a time and moves to the first improving one among them
        in the random order; the others in that batch were evaluated all the same, and
        every one of them is counted as a cycle.

    Batches: a restart asks for the start point alone; each later ask is the next
    ``batch`` neighbours of the current point in its random order.
    """

    def __init__(self, space, rng, *, neighbourhood: str = "axis", batch: int = 1) -> None:
        super().__init__(space, rng)
        self._neighbours = self.neighbourhood(neighbourhood)
        self.batch = positive_int("batch", batch)

    def search(self) -> Search:
        rng = self.rng
        while True:
            x = self.random_start()
            fx = float((yield x[None])[0])
            while True:
                nb = self._neighbours(x)
                nb = nb[rng.permutation(len(nb))]
                moved = False
                for s in range(0, len(nb), self.batch):
                    chunk = nb[s : s + self.batch]
                    self.emit("sweep", src=x.tolist(), n=len(chunk), offset=0)
                    costs = yield chunk
                    better = (costs < fx).nonzero()[0]
                    if len(better):
                        k = int(better[0])
                        self.moved(x, chunk[k], costs[k])
                        x, fx = chunk[k].copy(), float(costs[k])
                        moved = True
                        break
                if not moved:
                    break  # a local minimum: restart


@hookimpl
def register_searchers(register):
    register("first-improvement", FirstImprovement)
