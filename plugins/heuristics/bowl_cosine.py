"""Eq. 1 of the paper: a quadratic bowl with a superimposed cosine wave."""

from __future__ import annotations

import numpy as np

from harness import hookimpl


class BowlCosine:
    """Eq. 1: sum_j 0.05 f² (d_j - c_j)² - cos(2π f (d_j - c_j)) + 1, minimum 0 at d.

    Options:
      f: the cosine frequency (complexity; more local minima as it grows), default 6.
      d: "grid" (default) draws the centre d as a uniformly random grid point, so the
        global minimum is exactly 0; "continuous" draws d uniformly in the box, so the
        grid's minimum is the sum of the per-dimension minima (still exact).

    The rollout's controls are the physical control values (pair with simulator
    ``identity``). The cost is separable: it declares ``separable_terms()``, so the harness
    costs a batch by gathering per-dimension terms, and the grid minimum and the number of
    configurations at or below any threshold are counted exactly from the sorted terms.
    The terms are added left to right, dimension 0 first, in ``cost`` as in the harness.
    """

    def __init__(self, space, rng, world=None, *, f: float = 6.0, d: str = "grid") -> None:
        if d not in ("grid", "continuous"):
            raise ValueError(f"d must be 'grid' or 'continuous', got {d!r}")
        self.space = space
        self.f = float(f)
        if d == "grid":
            self.d_index = space.sample(rng, 1)[0]
            self.d = space.values(self.d_index)
        else:
            self.d_index = None
            lo, hi = (
                space.values(np.zeros(space.ndim)),
                space.values(np.full(space.ndim, space.max_index)),
            )
            self.d = rng.uniform(lo, hi)
        self._a = 0.05 * self.f**2
        self._w = 2 * np.pi * self.f
        # per-dimension cost of every grid value; sorted, they give the exact minimum and K
        self._grid_terms = np.stack(
            [self._term(space.grid_values(j) - self.d[j]) for j in range(space.ndim)]
        )
        self._orders = [np.argsort(t, kind="stable") for t in self._grid_terms]
        self._terms = [t[o] for t, o in zip(self._grid_terms, self._orders, strict=True)]

    def _term(self, x: np.ndarray) -> np.ndarray:
        return self._a * x * x - np.cos(self._w * x) + 1.0

    def cost(self, rollout) -> np.ndarray:
        # the same operations as the grid terms, added left to right: costs, the harness's
        # gathered sums and the exact counts agree to the bit
        terms = self._term(rollout.controls - self.d)
        total = terms[..., 0].copy()
        for j in range(1, terms.shape[-1]):
            total += terms[..., j]
        return total

    def separable_terms(self) -> np.ndarray:
        """``(ndim, 2**ndiv + 1)``: the term of every grid value along every dimension."""
        return self._grid_terms

    def global_minimum(self) -> float:
        return float(sum(t[0] for t in self._terms))

    def count_at_most(self, threshold: float) -> int | None:
        """The exact K, or None when counting it would take more than ``COUNT_WORK`` steps."""
        return count_sums_at_most(self._terms, threshold)

    def configurations_at_most(self, threshold: float, limit: int) -> np.ndarray | None:
        """The configurations costing at most ``threshold`` (and perhaps a few more, within
        rounding: the harness keeps those its own costs put at most the threshold),
        ``(K, ndim)`` grid indices in no order, or None past ``limit`` (exact run lengths use
        them: harness/engine/run_length.py)."""
        return tuples_at_most(self._terms, self._orders, threshold, limit)

    def scene(self):
        """Drawn as the recording's world: Eq. 1 over (c1, c2), the slice through ``d``."""
        from harness.scene import Landscape, Scene

        return Scene(
            landscape=Landscape(
                through=self.d, label="global minimum d", title="Eq. 1 cost landscape"
            )
        )

    def instance(self) -> dict:
        if self.d_index is not None:
            return {"d_index": self.d_index.tolist()}
        return {"d": self.d.tolist()}


#: the most partial sums the depth-first count expands before it gives up (K unknown)
COUNT_WORK = 2_000_000


class _TooMuchWork(Exception):
    pass


def count_sums_at_most(
    sorted_terms: list[np.ndarray], threshold: float, work: int = COUNT_WORK
) -> int | None:
    """How many tuples (one value from each sorted array) sum to at most ``threshold``.

    Meet in the middle when both halves of the dimensions have at most 2**21 combinations:
    every sum of the first half against the sorted sums of the second, by bisection.
    Otherwise depth-first over the dimensions with pruning: only partial sums that can
    still stay under the threshold are expanded, and the last dimension is bisected. That
    count is exponential for loose thresholds in many dimensions, so it stops after
    ``work`` expansions and returns None: K is then unknown, never a hang.
    """
    half = len(sorted_terms) // 2
    if half and all(
        np.prod([len(t) for t in part], dtype=float) <= 2**21
        for part in (sorted_terms[:half], sorted_terms[half:])
    ):
        left = _all_sums(sorted_terms[:half])
        right = np.sort(_all_sums(sorted_terms[half:]))
        return int(np.searchsorted(right, threshold - left, side="right").sum())
    floors = np.cumsum([t[0] for t in sorted_terms][::-1])[::-1].tolist() + [0.0]
    ceilings = np.cumsum([t[-1] for t in sorted_terms][::-1])[::-1].tolist() + [0.0]
    sizes = np.cumprod([len(t) for t in sorted_terms][::-1], dtype=object)[::-1].tolist()

    budget = [work]

    def count(j: int, remaining: float) -> int:
        terms = sorted_terms[j]
        if remaining >= ceilings[j]:  # every completion fits: count them without expanding
            return int(sizes[j])
        if j == len(sorted_terms) - 1:
            return int(np.searchsorted(terms, remaining, side="right"))
        limit = remaining - floors[j + 1]
        expand = terms[: np.searchsorted(terms, limit, side="right")].tolist()
        budget[0] -= len(expand)
        if budget[0] < 0:
            raise _TooMuchWork
        total = 0
        for v in expand:
            total += count(j + 1, remaining - v)
        return total

    try:
        return count(0, threshold)
    except _TooMuchWork:
        return None


def tuples_at_most(
    sorted_terms: list[np.ndarray], orders: list[np.ndarray], threshold: float, limit: int
) -> np.ndarray | None:
    """Every tuple of grid indices whose terms, added left to right, sum to at most
    ``threshold``: ``(K, ndim)``, or None past ``limit`` tuples (or ``8 * limit`` partial
    ones on the way). ``orders[j]`` maps sorted position to grid index along dimension j.

    Dimension by dimension, each partial sum is extended only by values that can still stay
    under the threshold, with a little slack for rounding: every tuple that meets it is
    listed, and a caller judging by its own costs (the harness) drops the few that do not.
    """
    ndim = len(sorted_terms)
    floors = np.concatenate((np.cumsum([t[0] for t in sorted_terms][::-1])[::-1], [0.0]))
    slack = 1e-9 * (1.0 + abs(threshold) + float(np.sum([abs(t[-1]) for t in sorted_terms])))
    partial = np.zeros(1)
    rows = np.zeros((1, 0), dtype=np.int64)
    for j in range(ndim):
        t = sorted_terms[j]
        room = threshold - partial - floors[j + 1] + slack
        count = np.searchsorted(t, room, side="right")
        total = int(count.sum())
        if total > 8 * limit:
            return None
        parent = np.repeat(np.arange(len(partial)), count)
        within = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        partial = t[within] if j == 0 else partial[parent] + t[within]
        rows = np.column_stack((rows[parent], orders[j][within]))
    if len(rows) > limit:
        return None
    return rows


def _all_sums(terms: list[np.ndarray]) -> np.ndarray:
    total = np.zeros(1)
    for t in terms:
        total = (total[:, None] + t[None, :]).ravel()
    return total


@hookimpl
def register_heuristics(register):
    register("bowl-cosine", BowlCosine)
