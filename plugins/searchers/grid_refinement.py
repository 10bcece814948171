"""Progressive grid refinement (the paper's section 2.2)."""

from __future__ import annotations

import math

import numpy as np

from harness import BaseSearcher, ExactRun, hookimpl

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

    Exact run lengths (``exact_visits``): the order is fixed (the shuffled one by the
    searcher's own random numbers), so the cycle at which any configuration is proposed is
    computed: the points of the coarser levels, then its rank inside its level less the
    coarser points skipped before it. Equal to simulation trial by trial; the shuffled
    order offers it while every level it passes holds at most 2**24 points.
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
        self._computed = False  # exact_visits drew the order: no ask() may follow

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
        if self._computed:
            raise RuntimeError("ask() after exact_visits(): one searcher object, one run")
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

    # ---- exact run lengths

    def exact_visits(self, marked: np.ndarray, stop_rows: int, budget: int) -> ExactRun:
        """When each of ``marked`` is proposed (see :class:`harness.ExactRun`)."""
        if self._started:
            raise RuntimeError("exact_visits needs a searcher that has not been asked yet")
        self._started = self._computed = True  # its order is drawn now: one run per object
        marked = np.asarray(marked, dtype=np.int64).reshape(-1, self.space.ndim)
        ndiv = self.space.ndiv
        levels = self._levels_of(marked)
        cycles = np.zeros(len(marked), dtype=np.int64)
        stop_cycle = None
        # every level's order is drawn as ask() would draw it; the shuffled ranks hold ~5
        # arrays of the level's size (at most 2**24 points: ~700 MB at that limit)
        for level in range(min(1, ndiv), ndiv + 1):
            self._start_level(level)
            at = np.flatnonzero(levels == level)
            if len(at):
                cycles[at] = self._offset(level) + self._ranks(marked[at], level) + 1
                stops = at[at < stop_rows]
                if len(stops):
                    stop_cycle = int(cycles[stops].min())
                    break
        self.pop_events()  # the levels started here are not a search anyone watches
        if stop_cycle is not None and stop_cycle > budget:
            stop_cycle = None  # the budget ends the run first
        end = min(budget, self.space.n_config) if stop_cycle is None else stop_cycle
        seen = np.flatnonzero((cycles > 0) & (cycles <= end))
        order = seen[np.argsort(cycles[seen], kind="stable")]
        return ExactRun(
            cycles=cycles[order],
            rows=order.astype(np.int64),
            end=int(end),
            distinct=int(end),  # every configuration is proposed once
            exhausted=stop_cycle is None and end == self.space.n_config,
        )

    def _levels_of(self, rows: np.ndarray) -> np.ndarray:
        """The level at which each configuration is first proposed."""
        ndiv = self.space.ndiv
        if ndiv == 0:
            return np.zeros(len(rows), dtype=np.int64)
        # trailing zero bits common to every coordinate (0 counts as divisible by all)
        common = np.bitwise_or.reduce(rows, axis=1) if rows.shape[1] else np.zeros(len(rows))
        common = np.asarray(common, dtype=np.int64)
        t = np.full(len(rows), ndiv, dtype=np.int64)
        nz = common != 0
        low_bit = common[nz] & -common[nz]
        t[nz] = np.minimum(np.log2(low_bit).astype(np.int64), ndiv)
        return np.maximum(1, ndiv - t)

    def _offset(self, level: int) -> int:
        """The cycles spent on the levels before ``level``: the grid one level coarser."""
        if level <= 1:
            return 0
        return (2 ** (level - 1) + 1) ** self.space.ndim

    def _ranks(self, rows: np.ndarray, level: int) -> np.ndarray:
        """0-based position among the points level ``level`` proposes, in its order."""
        u = rows // self._step  # level coordinates
        side, ndim = self._side, self.space.ndim
        weights = side ** np.arange(ndim - 1, -1, -1, dtype=np.int64)
        codes = u @ weights
        if self.order == "raster":
            if level <= 1:
                return codes
            # coarser points (every coordinate even) raster-before each point
            evens = (side + 1) // 2
            below = np.zeros(len(u), dtype=np.int64)
            prefix_even = np.ones(len(u), dtype=bool)
            for j in range(ndim):
                below += prefix_even * ((u[:, j] + 1) // 2) * evens ** (ndim - 1 - j)
                prefix_even &= u[:, j] % 2 == 0
            return codes - below
        if self._perm is None:
            raise NotImplementedError(
                f"grid-refinement order = 'shuffled' has no exact run length past "
                f"{_SHUFFLE_LIMIT} points a level (level {level} has {self._size}); "
                f"use run_length = 'simulate'"
            )
        perm = self._perm
        where = np.empty(self._size, dtype=np.int64)
        where[perm] = np.arange(self._size, dtype=np.int64)
        k = where[codes]
        if level <= 1:
            return k
        coarse = np.ones(self._size, dtype=bool)  # in permutation order: all coordinates even
        rest = perm.copy()
        for _ in range(ndim):
            rest, digit = np.divmod(rest, side)
            coarse &= digit % 2 == 0
        coarse_before = np.concatenate(([0], np.cumsum(coarse, dtype=np.int64)))
        return k - coarse_before[k]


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
