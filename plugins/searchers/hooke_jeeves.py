"""Hooke-Jeeves pattern search on the grid, with random restarts."""

from __future__ import annotations

import numpy as np

from harness import CostOracle, hookimpl
from harness.stepper import Search, SteppedSearcher, positive_int
from plugins.searchers._ahead import ComputedAhead
from plugins.searchers._hooke_jeeves_kernel import Ahead


class HookeJeeves(ComputedAhead, SteppedSearcher):
    """Hooke-Jeeves pattern search on the grid: coordinate probes, pattern moves, step halving.

    From a base point b with step s (in grid indices), an exploratory move probes each
    dimension in turn: b + s along it, and if that is not lower, b - s; a lower probe is
    kept before the next dimension is probed. If exploration found a point x lower than
    b, a pattern move jumps to p = x + (x - b), explores around p, and keeps going in
    that direction while it pays; otherwise the step is halved. When a step of 1 finds
    nothing lower, b is a local minimum of the axis neighbourhood and the searcher
    restarts at a uniformly random configuration with the initial step.

    Options:
      step: the initial step in grid indices, or "auto" (default): a quarter of the
        range, 2**(ndiv-2) (at least 1). Halving keeps it an integer down to 1.
      probe: "sequential" (default, the textbook method: +s first, -s only if +s was not
        lower, one candidate per ask) or "both" (both probes of a dimension in one ask,
        the lower one kept if it improves: two cycles per dimension, fewer asks).

    Probes that fall outside the bounds are clipped to them; a probe that would not move
    is skipped without being evaluated. Every probe and pattern point evaluated is a
    cycle, repeats included.

    Lookahead: on table and separable evaluation with nothing recording, the search runs
    in compiled code (plugins/searchers/_hooke_jeeves_kernel.py), many asks' rows per ask:
    the same rows in the same order. A recorded trial steps as above, with its events.
    """

    def __init__(self, space, rng, *, step: int | str = "auto", probe: str = "sequential") -> None:
        super().__init__(space, rng)
        if step == "auto":
            step = max(1, 2 ** (space.ndiv - 2)) if space.ndiv >= 2 else 1
        self.step = positive_int("step", step)
        if probe not in ("sequential", "both"):
            raise ValueError(f"probe must be 'sequential' or 'both', got {probe!r}")
        self.probe = probe
        self._ahead: Ahead | None = None

    def lookahead(self, oracle: CostOracle, budget: int) -> None:
        """The costs as data, before the first ask: compute the asks ahead from now on."""
        self._ahead = Ahead(
            self.space, self.rng, oracle, budget, step=self.step, both=self.probe == "both"
        )

    def _explore(self, base: np.ndarray, fbase: float, s: int):
        x, fx = base.copy(), fbase
        top = self.space.max_index
        for i in range(self.space.ndim):
            probes = []
            for sign in (1, -1):
                y = x.copy()
                y[i] = min(max(x[i] + sign * s, 0), top)
                if y[i] != x[i]:
                    probes.append(y)
            if not probes:
                continue
            if self.probe == "both":
                cand = np.stack(probes)
                self.emit("sweep", src=x.tolist(), n=len(cand), offset=0)
                costs = yield cand
                k = int(np.argmin(costs))
                if costs[k] < fx:
                    x, fx = cand[k], float(costs[k])
                continue
            for y in probes:
                self.emit("sweep", src=x.tolist(), n=1, offset=0)
                c = float((yield y[None])[0])
                if c < fx:
                    x, fx = y, c
                    break
        return x, fx

    def search(self) -> Search:
        top = self.space.max_index
        while True:
            b = self.random_start()
            fb = float((yield b[None])[0])
            s = self.step
            while s >= 1:
                x, fx = yield from self._explore(b, fb, s)
                if not fx < fb:
                    s //= 2
                    if s:
                        self.emit("step", step=s)
                    continue
                while True:  # pattern moves while they pay
                    self.moved(b, x, fx)
                    p = np.clip(2 * x - b, 0, top)
                    b, fb = x, fx
                    if np.array_equal(p, b):
                        break
                    fp = float((yield p[None])[0])
                    y, fy = yield from self._explore(p, fp, s)
                    if not fy < fb:
                        break
                    x, fx = y, fy
            # step 1 found nothing lower: a local minimum, restart


@hookimpl
def register_searchers(register):
    register("hooke-jeeves", HookeJeeves)
