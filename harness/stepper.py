"""A base for searchers written as one generator: ``costs = yield batch``.

Hill climbers are easiest to read as straight-line loops ("evaluate the neighbours, move,
restart"), but the harness drives them through ask/tell. ``SteppedSearcher`` turns one
into the other: ``search()`` yields int64 batches of shape ``(n, ndim)`` and receives
their float64 costs; when it returns, the searcher is exhausted. The generator advances
inside ``tell``, so the events it emits while deciding (a move, a restart) are collected
right after the costs that caused them.
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np

from harness.protocols import BaseSearcher

Search = Generator[np.ndarray, np.ndarray, None]


class SteppedSearcher(BaseSearcher):
    """Ask/tell around a ``search()`` generator. Subclasses implement ``search``."""

    def __init__(self, space, rng) -> None:
        super().__init__(space, rng)
        self._gen: Search | None = None
        self._asked: np.ndarray | None = None  # the batch the generator is waiting on
        self._done = False

    def search(self) -> Search:
        raise NotImplementedError

    def ask(self) -> np.ndarray:
        if self._gen is None:
            self._gen = self.search()
            self._advance(None)
        if self._done:
            return self.empty()
        return self._asked  # until told, the same batch again

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        """The costs of the whole batch asked (the harness never tells part of one)."""
        if self._done or self._asked is None:
            return
        self._advance(np.asarray(costs, dtype=np.float64).reshape(-1))

    def _advance(self, costs: np.ndarray | None) -> None:
        try:
            batch = next(self._gen) if costs is None else self._gen.send(costs)
            while len(batch) == 0:  # nothing to evaluate: answer at once
                batch = self._gen.send(np.empty(0))
        except StopIteration:
            self._done, self._asked = True, None
            self.emit("exhausted")
            return
        self._asked = np.asarray(batch, dtype=np.int64).reshape(-1, self.space.ndim)

    # helpers shared by the climbers ------------------------------------------------

    def random_start(self) -> np.ndarray:
        """A uniformly random configuration, announced with a ``restart`` event."""
        start = self.space.sample(self.rng, 1)[0]
        self.emit("restart", at=start.tolist())
        return start

    def neighbourhood(self, name: str):
        """The space's neighbour function for ``"axis"`` or ``"full"``."""
        if name == "axis":
            return self.space.axis_neighbours
        if name == "full":
            return self.space.full_neighbours
        raise ValueError(f"neighbourhood must be 'axis' or 'full', got {name!r}")

    def moved(self, src: np.ndarray, dst: np.ndarray, cost: float) -> None:
        self.emit("move", src=src.tolist(), dst=dst.tolist(), cost=float(cost))


def positive_int(name: str, value) -> int:
    """An option that must be an integer >= 1 (refused with its name otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def positive_float(name: str, value, *, upper: float | None = None) -> float:
    """An option that must be a number > 0 (and <= ``upper`` when given)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ValueError(f"{name} must be a number > 0, got {value!r}")
    if upper is not None and value > upper:
        raise ValueError(f"{name} must be at most {upper}, got {value!r}")
    return float(value)
