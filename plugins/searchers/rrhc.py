"""Random-restart hill climbing (the paper's section 2.1)."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, CostOracle, hookimpl
from plugins.searchers._ahead import full_fits
from plugins.searchers._rrhc_kernel import Ahead


class RandomRestartHillClimbing(BaseSearcher):
    """Random-restart hill climbing: steepest descent over grid neighbours, restart at minima.

    Start at a uniformly random configuration; evaluate its neighbours; move to the lowest
    if strictly lower than the current cost (ties go to the first in neighbour order);
    otherwise restart at a uniformly random configuration.

    Options:
      neighbourhood: "axis" (±1 along each dimension, up to 2*ndim) or "full"
        (all 3**ndim - 1 combinations).
      memory: false re-evaluates every proposal (the paper); true skips configurations
        already evaluated and reuses their costs (needs a flat index that fits int64).
      warm_start: false (the paper: every climb starts at random); true makes the first
        climb of a closed-loop control step start at the plan given by ``warm(plan)``
        (the previous step's best plan, shifted; see harness/engine/drive.py) instead.

    Batches: a restart asks for the new point together with its neighbours (the next
    thing the climb would evaluate anyway, so cycle counts are unchanged); each later
    step asks for the current point's neighbours.

    Lookahead: when the harness offers the costs as data (``lookahead``: table or
    separable evaluation, nothing recording), the climbs are computed ahead in compiled
    code (plugins/searchers/_rrhc_kernel.py) and each ask returns many sweeps' rows at once:
    the same rows in the same order, so the same trial, at array speed. A recorded trial
    steps as above, with its events.
    """

    def __init__(
        self,
        space,
        rng,
        *,
        neighbourhood: str = "axis",
        memory: bool = False,
        warm_start: bool = False,
    ) -> None:
        super().__init__(space, rng)
        if not isinstance(warm_start, bool):
            raise ValueError(f"warm_start must be true or false, got {warm_start!r}")
        self.warm_start = warm_start
        self._warm: np.ndarray | None = None
        if neighbourhood not in ("axis", "full"):
            raise ValueError(f"neighbourhood must be 'axis' or 'full', got {neighbourhood!r}")
        if not isinstance(memory, bool):
            raise ValueError(f"memory must be true or false, got {memory!r}")
        if memory and not space.flat_fits:
            raise ValueError("memory = true needs a space whose flat index fits int64")
        self._neighbours = (
            space.axis_neighbours if neighbourhood == "axis" else space.full_neighbours
        )
        self.memory = memory
        self._seen: dict[int, float] = {}
        self._current: np.ndarray | None = None
        self._current_cost = np.inf
        self._pending_restart = True
        self._known: np.ndarray | None = None  # (rows, costs) for remembered neighbours
        self._full = neighbourhood == "full"
        self._ahead: Ahead | None = None

    def lookahead(self, oracle: CostOracle, budget: int) -> None:
        """The costs as data, before the first ask: compute the climbs ahead from now on."""
        if self._full and not full_fits(self.space):
            return
        self._ahead = Ahead(
            self.space, self.rng, oracle, budget,
            full=self._full, memory=self.memory, left_point=self._left_point,
        )  # fmt: skip

    def _fresh(self, cand: np.ndarray) -> np.ndarray:
        """With memory, split off neighbours already evaluated (their costs are reused)."""
        if not self.memory or len(cand) == 0:
            self._known = None
            return cand
        flats = self.space.flat(cand)
        seen = np.array([f in self._seen for f in flats.tolist()], dtype=bool)
        if seen.any():
            costs = np.array([self._seen[f] for f in flats[seen].tolist()])
            self._known = (cand[seen], costs)
        else:
            self._known = None
        return cand[~seen]

    def warm(self, plan: np.ndarray) -> None:
        """The closed loop's shifted previous plan: the first climb starts there (warm_start)."""
        if self.warm_start:
            self._warm = np.asarray(plan, dtype=np.int64).reshape(1, self.space.ndim).copy()

    def _restart_point(self) -> np.ndarray | None:
        """A uniformly random configuration; with memory, a fresh one (None: none left).

        The first climb after ``warm(plan)`` starts at the plan instead."""
        if self._warm is not None:
            start, self._warm = self._warm, None
            return start
        start = self.space.sample(self.rng, 1)
        if not self.memory:
            return start
        if len(self._seen) >= self.space.n_config:
            return None
        for _ in range(64):
            if int(self.space.flat(start[0])) not in self._seen:
                return start
            start = self.space.sample(self.rng, 1)
        # the space is mostly seen: draw from what is left (it is small, or we would not be here)
        return self._left_point(np.fromiter(self._seen, dtype=np.int64, count=len(self._seen)))

    def _left_point(self, seen: np.ndarray) -> np.ndarray:
        """A uniformly random configuration whose flat code is not in ``seen``, ``(1, ndim)``."""
        left = np.setdiff1d(np.arange(self.space.n_config, dtype=np.int64), seen)
        return self.space.unflat(left[self.rng.integers(len(left))])[None]

    def ask(self) -> np.ndarray:
        if self._ahead is not None:
            if self._warm is not None:
                self._ahead.warm(self._warm[0])
                self._warm = None
            return self._ahead.ask()
        # a loop, not recursion: with memory, a climb may pass many points whose
        # neighbours are all known, and each of those is decided without asking
        while True:
            if self._pending_restart:
                start = self._restart_point()
                if start is None:
                    self.emit("exhausted")
                    return self.empty()
                self._current = start[0]
                self._current_cost = np.inf
                self.emit("restart", at=start[0].tolist())
                nb = self._fresh(self._neighbours(start[0]))
                self.emit("sweep", src=start[0].tolist(), n=len(nb), offset=1)
                return np.concatenate([start, nb])
            nb = self._fresh(self._neighbours(self._current))
            if len(nb):
                self.emit("sweep", src=self._current.tolist(), n=len(nb), offset=0)
                return nb
            self._decide(nb, np.empty(0))  # with memory, every neighbour is known

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        if self._ahead is not None:
            self._ahead.check(costs)
            return
        if self.memory:
            for f, c in zip(self.space.flat(batch).tolist(), costs.tolist(), strict=True):
                self._seen[f] = c
        if self._pending_restart:
            self._current_cost = float(costs[0])
            batch, costs = batch[1:], costs[1:]
            self._pending_restart = False
        self._decide(batch, costs)

    def _decide(self, batch: np.ndarray, costs: np.ndarray) -> None:
        if self._known is not None:
            batch = np.concatenate([batch, self._known[0]])
            costs = np.concatenate([costs, self._known[1]])
        k = int(costs.argmin()) if len(costs) else -1
        if k >= 0 and costs[k] < self._current_cost:
            self.emit(
                "move", src=self._current.tolist(), dst=batch[k].tolist(), cost=float(costs[k])
            )
            self._current = batch[k].copy()
            self._current_cost = float(costs[k])
        else:
            self._pending_restart = True


# how harness.testing (and `hillbench plugins --check`) exercises the options
RandomRestartHillClimbing.contract = {
    "cases": [
        {"options": {}},
        {"options": {"neighbourhood": "full"}},
        {"options": {"memory": True}},
        {"options": {"warm_start": True}},
    ]
}


@hookimpl
def register_searchers(register):
    register("rrhc", RandomRestartHillClimbing)
