"""Progressive grid refinement (the paper's section 2.2)."""

from __future__ import annotations

import math

import numpy as np

from harness import BaseSearcher, hookimpl

_SHUFFLE_LIMIT = 2**24


class GridRefinement(BaseSearcher):
    """Progressive grid refinement: ever finer grids of 2**i divisions, i = 1 … ndiv.

    Level i is every 2**(ndiv-i)-th index along each dimension; points already seen at
    a coarser level are skipped, so every configuration is proposed exactly once and the
    searcher is exhausted after level ndiv.

    Options:
      order: "raster" (C order of the index vector: the last dimension varies fastest)
        or "shuffled" (each level in a random order; levels of more than 2**24 grid
        points use a random affine permutation of the level instead of a full shuffle).
      batch: configurations per ask (default 16384: numpy's cost per call is then
        under 2% of a batch).
    """

    def __init__(self, space, rng, *, order: str = "raster", batch: int = 16384) -> None:
        super().__init__(space, rng)
        if order not in ("raster", "shuffled"):
            raise ValueError(f"order must be 'raster' or 'shuffled', got {order!r}")
        if not isinstance(batch, int) or isinstance(batch, bool) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        if space.n_config >= 2**63:
            raise ValueError(
                f"grid-refinement enumerates levels by int64 codes; this space has "
                f"{space.n_config:.3e} configurations (the limit is 2**63)"
            )
        self.order = order
        self.batch = batch
        self._started = False
        self._level = 0
        self._pos = 0
        self._size = 0
        self._perm = None
        self._affine = None

    def _start_level(self, level: int) -> None:
        self._level = level
        self._pos = 0
        self._side = 2**level + 1
        self._size = self._side**self.space.ndim
        self._step = 2 ** (self.space.ndiv - level)
        self._perm = self._affine = None
        if self.order == "shuffled":
            if self._size <= _SHUFFLE_LIMIT:
                self._perm = self.rng.permutation(self._size)
            else:
                a = int(self.rng.integers(1, self._size))
                while math.gcd(a, self._size) != 1:
                    a += 1
                self._affine = (a, int(self.rng.integers(0, self._size)))
        self._tail = None
        if self.order == "raster":
            self._start_tail()
        self.emit("level", level=level, divisions=2**level, points=self._size)

    def _start_tail(self) -> None:
        """Raster batches as whole blocks: every combination of the last ``k`` dimensions
        (``side**k <= batch`` rows, built once per level) under a few leading prefixes, so a
        batch is copies, not a division per coordinate."""
        ndim, side = self.space.ndim, self._side
        k = 0
        while k < ndim and side ** (k + 1) <= self.batch:
            k += 1
        if k == 0:
            return
        tail = self._unravel_in(np.arange(side**k, dtype=np.int64), k)
        self._tail = tail
        self._tail_odd = (np.bitwise_or.reduce(tail, axis=1) & 1).astype(bool)
        self._head_dims = ndim - k

    def ask(self) -> np.ndarray:
        while True:
            if not self._started:
                self._started = True
                self._start_level(min(1, self.space.ndiv))  # ndiv 0: the corners alone
            elif self._pos >= self._size:
                if self._level >= self.space.ndiv:
                    self.emit("exhausted")
                    return self.empty()
                self._start_level(self._level + 1)
            if self._tail is not None:
                grid = self._raster_block()
                if len(grid):
                    return grid
                continue
            stop = min(self._pos + self.batch, self._size)
            if self._perm is not None:
                codes = self._perm[self._pos : stop]
            elif self._affine is not None:
                a, b = self._affine
                ks = np.arange(self._pos, stop, dtype=object)
                codes = np.array([(a * int(k) + b) % self._size for k in ks], dtype=np.int64)
            else:
                codes = np.arange(self._pos, stop, dtype=np.int64)
            self._pos = stop
            grid = self._unravel(codes)
            if self._level > 1:
                # points where every coordinate is even were seen at the coarser level
                odd = grid[:, 0].copy()
                for j in range(1, self.space.ndim):
                    odd |= grid[:, j]
                grid = grid[(odd & 1).astype(bool)]
            if len(grid):
                grid *= self._step
                return grid

    def _raster_block(self) -> np.ndarray:
        """The next whole prefixes of the level in raster order, coarser points left out."""
        tail, t = self._tail, len(self._tail)
        first = self._pos // t
        m = max(1, min(self.batch // t, self._size // t - first))
        self._pos += m * t
        heads = self._unravel_in(np.arange(first, first + m, dtype=np.int64), self._head_dims)
        grid = np.empty((m * t, self.space.ndim), dtype=np.int64)
        grid[:, : self._head_dims] = np.repeat(heads, t, axis=0)
        grid[:, self._head_dims :] = np.tile(tail, (m, 1))
        if self._level > 1:
            # points where every coordinate is even were seen at the coarser level
            head_odd = (np.bitwise_or.reduce(heads, axis=1) & 1).astype(bool)
            grid = grid[np.repeat(head_odd, t) | np.tile(self._tail_odd, m)]
        grid *= self._step
        return grid

    def _unravel(self, codes: np.ndarray) -> np.ndarray:
        return self._unravel_in(codes, self.space.ndim)

    def _unravel_in(self, codes: np.ndarray, ndim: int) -> np.ndarray:
        """Level coordinates of raster codes over ``ndim`` dimensions: the last fastest."""
        side = self._side
        grid = np.empty((len(codes), ndim), dtype=np.int64)
        if ndim == 0:
            return grid
        rest = codes
        for j in range(ndim - 1, 0, -1):
            rest, grid[:, j] = np.divmod(rest, side)
        grid[:, 0] = rest
        return grid

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        pass


# how harness.testing (and `hillbench plugins --check`) exercises the options
GridRefinement.contract = {
    "cases": [
        {"options": {}, "exhaustive": True},
        {"options": {"order": "shuffled", "batch": 5}, "exhaustive": True},
    ]
}


@hookimpl
def register_searchers(register):
    register("grid-refinement", GridRefinement)
