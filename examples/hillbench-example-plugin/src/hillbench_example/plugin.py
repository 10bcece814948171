"""An example hillbench plugin: one searcher and one heuristic."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, hookimpl


class ExampleWalk(BaseSearcher):
    """Random-neighbour descent: try one random neighbour at a time, restart when stuck.

    Options:
      patience: failed tries in a row before a restart at a random configuration
        (default 2 * ndim).
    """

    def __init__(self, space, rng, *, patience: int | None = None) -> None:
        super().__init__(space, rng)
        self.patience = 2 * space.ndim if patience is None else int(patience)
        if self.patience < 1:
            raise ValueError(f"patience must be >= 1, got {patience!r}")
        self.current: np.ndarray | None = None  # None: the next ask restarts
        self.cost = np.inf
        self.fails = 0

    def ask(self) -> np.ndarray:
        if self.current is None:
            start = self.space.sample(self.rng, 1)
            self.emit("restart", at=start[0].tolist())
            return start
        neighbours = self.space.axis_neighbours(self.current)
        pick = neighbours[self.rng.integers(len(neighbours))]
        self.emit("sweep", src=self.current.tolist(), n=1, offset=0)
        return pick[None]

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        x, c = batch[0], float(costs[0])
        if self.current is None:  # the cost of a restart point
            self.current, self.cost, self.fails = x.copy(), c, 0
        elif c < self.cost:
            self.emit("move", src=self.current.tolist(), dst=x.tolist(), cost=c)
            self.current, self.cost, self.fails = x.copy(), c, 0
        else:
            self.fails += 1
            if self.fails >= self.patience:
                self.current = None


class ExampleSphere:
    """A sphere: the squared distance to a random grid point, minimum 0 there.

    Options:
      scale: multiplies the cost (default 1.0).
    """

    def __init__(self, space, rng, world=None, *, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"scale must be > 0, got {scale!r}")
        self.scale = float(scale)
        self.centre_index = space.sample(rng, 1)[0]
        self.centre = space.values(self.centre_index)

    def cost(self, rollout) -> np.ndarray:
        d = np.asarray(rollout.controls, dtype=np.float64) - self.centre
        return self.scale * np.sum(d * d, axis=-1)

    def global_minimum(self) -> float:
        return 0.0

    def instance(self) -> dict:
        return {"centre_index": self.centre_index.tolist()}


@hookimpl
def register_searchers(register):
    register("example-walk", ExampleWalk)


@hookimpl
def register_heuristics(register):
    register("example-sphere", ExampleSphere)
