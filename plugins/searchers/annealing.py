"""Simulated annealing on the grid, with restarts when the temperature has run out."""

from __future__ import annotations

import math

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher, positive_float, positive_int


class SimulatedAnnealing(SteppedSearcher):
    """Simulated annealing on the grid: random neighbour steps, uphill accepted by temperature.

    Each step proposes one uniformly random neighbour of the current configuration and
    moves there if it is lower, or with probability exp(-Δ/T) if it is Δ higher. The
    temperature starts at t0 and is multiplied by ``cooling`` after every proposal;
    when it falls below ``t0 * t_final`` the run has frozen, and the searcher restarts
    at a uniformly random configuration with the temperature back at t0 (so it never
    stalls in a local minimum).

    Options:
      t0: the initial temperature in cost units, or "auto" (default): the first
        ``2*ndim`` proposals after the first start only accept improvements and measure
        the uphill steps they see; t0 is set so the median uphill step is accepted with
        probability 1/2 (t0 = median Δ / ln 2). This makes the schedule independent of
        the scale of the cost.
      cooling: the factor applied to the temperature after each proposal, in (0, 1)
        (default 0.99: about 690 proposals per run with the default t_final).
      t_final: the run freezes, and restarts, when T < t0 * t_final (default 1e-3).
      neighbourhood: "axis" (default) or "full": where the random step may go.
      batch: proposals per ask (default 1). With k > 1, k random neighbours of the
        current point are evaluated together and the Metropolis rule is applied to them
        in order; the first accepted one is taken and the rest were evaluated in vain
        (and counted). The temperature cools once per proposal evaluated.
    """

    def __init__(
        self,
        space,
        rng,
        *,
        t0: float | str = "auto",
        cooling: float = 0.99,
        t_final: float = 1e-3,
        neighbourhood: str = "axis",
        batch: int = 1,
    ) -> None:
        super().__init__(space, rng)
        if t0 != "auto":
            t0 = positive_float("t0", t0)
        self.t0 = t0
        self.cooling = positive_float("cooling", cooling)
        if not self.cooling < 1:
            raise ValueError(f"cooling must be < 1, got {cooling!r}")
        self.t_final = positive_float("t_final", t_final, upper=1.0)
        self._neighbours = self.neighbourhood(neighbourhood)
        self.batch = positive_int("batch", batch)

    def _propose(self, x: np.ndarray) -> np.ndarray:
        nb = self._neighbours(x)
        return nb[self.rng.integers(len(nb), size=self.batch)]

    def search(self) -> Search:
        rng = self.rng
        t0 = None if self.t0 == "auto" else float(self.t0)
        warmup = 2 * self.space.ndim
        uphill: list[float] = []
        while True:
            x = self.random_start()
            fx = float((yield x[None])[0])
            if t0 is None:  # measure the typical uphill step with a greedy start
                seen = 0
                while seen < warmup:
                    cand = self._propose(x)
                    self.emit("sweep", src=x.tolist(), n=len(cand), offset=0)
                    costs = yield cand
                    seen += len(cand)
                    uphill.extend((costs[costs > fx] - fx).tolist())
                    better = (costs < fx).nonzero()[0]
                    if len(better):
                        k = int(better[0])
                        self.moved(x, cand[k], costs[k])
                        x, fx = cand[k].copy(), float(costs[k])
                t0 = float(np.median(uphill)) / math.log(2) if uphill else 1.0
                self.emit("temperature", t0=t0)
            t, t_end = t0, t0 * self.t_final
            while t >= t_end:
                cand = self._propose(x)
                self.emit("sweep", src=x.tolist(), n=len(cand), offset=0)
                costs = yield cand
                u = rng.random(len(cand))
                for k in range(len(cand)):
                    delta = float(costs[k]) - fx
                    accept = delta < 0 or u[k] < math.exp(-delta / t)
                    t *= self.cooling
                    if accept:
                        if not np.array_equal(cand[k], x):
                            self.moved(x, cand[k], costs[k])
                        x, fx = cand[k].copy(), float(costs[k])
                        break
            # frozen: restart


@hookimpl
def register_searchers(register):
    register("annealing", SimulatedAnnealing)
