"""The cross-entropy method on the grid, with restarts when the distribution collapses."""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher, positive_float, positive_int


class CrossEntropy(SteppedSearcher):
    """Cross-entropy method: sample a population, refit the sampling law to its elite, repeat.

    Each generation draws ``population`` configurations from an independent normal law
    per dimension over the grid indices (rounded to the nearest index and clipped to the
    bounds), evaluates them as one batch, and refits the mean and standard deviation to
    the ``elite`` lowest of them, smoothed with the previous law:
    ``new = smoothing * elite_fit + (1 - smoothing) * old``. When every standard
    deviation has shrunk below ``min_std`` (the law has collapsed onto about one
    configuration) or ``patience`` generations in a row have not improved the run's
    best cost, the searcher restarts with a broad law centred on a uniformly random
    configuration.

    Options:
      population: configurations per generation (= per ask; default 32).
      elite: the fraction of the population refitted to, in (0, 1] (default 0.2; at
        least 2 configurations).
      smoothing: weight of the new fit, in (0, 1] (default 0.7).
      min_std: restart when every standard deviation is below this, in grid indices
        (default 0.3).
      patience: generations without a new best of the run before a restart (default 10).
      init_std: the initial standard deviation, as a fraction of the range 2**ndiv
        (default 0.5).

    Events: ``restart`` (at the new centre), ``move`` when the run's best improves (src
    the previous best, dst the new one, cost its cost) and ``generation`` (the law's
    mean and standard deviation).
    """

    def __init__(
        self,
        space,
        rng,
        *,
        population: int = 32,
        elite: float = 0.2,
        smoothing: float = 0.7,
        min_std: float = 0.3,
        patience: int = 10,
        init_std: float = 0.5,
    ) -> None:
        super().__init__(space, rng)
        self.population = positive_int("population", population)
        self.elite = positive_float("elite", elite, upper=1.0)
        self.smoothing = positive_float("smoothing", smoothing, upper=1.0)
        self.min_std = positive_float("min_std", min_std)
        self.patience = positive_int("patience", patience)
        self.init_std = positive_float("init_std", init_std)
        self.n_elite = min(self.population, max(2, round(self.elite * self.population)))

    def search(self) -> Search:
        rng, top, ndim = self.rng, self.space.max_index, self.space.ndim
        a = self.smoothing
        while True:
            centre = self.random_start()
            mean = centre.astype(float)
            std = np.full(ndim, self.init_std * max(top, 1))
            best_x, best, stale = None, np.inf, 0
            while stale < self.patience and np.any(std >= self.min_std):
                draw = rng.normal(mean, std, size=(self.population, ndim))
                pop = np.clip(np.rint(draw), 0, top).astype(np.int64)
                costs = yield pop
                order = np.argsort(costs, kind="stable")
                k = int(order[0])
                if costs[k] < best:
                    if best_x is not None:
                        self.moved(best_x, pop[k], costs[k])
                    best_x, best, stale = pop[k].copy(), float(costs[k]), 0
                else:
                    stale += 1
                elite = pop[order[: self.n_elite]].astype(float)
                mean = a * elite.mean(axis=0) + (1 - a) * mean
                std = a * elite.std(axis=0) + (1 - a) * std
                self.emit("generation", mean=mean.tolist(), std=std.tolist())
            # collapsed or stalled: restart


@hookimpl
def register_searchers(register):
    register("cross-entropy", CrossEntropy)
