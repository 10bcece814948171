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
    ``identity``). The cost is separable, so the grid minimum and the number of
    configurations at or below any threshold are counted exactly per dimension.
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
        # per-dimension cost of every grid value, sorted: the exact global minimum and K
        self._terms = [
            np.sort(self._term(space.grid_values(j) - self.d[j])) for j in range(space.ndim)
        ]

    def _term(self, x: np.ndarray) -> np.ndarray:
        return self._a * x * x - np.cos(self._w * x) + 1.0

    def cost(self, rollout) -> np.ndarray:
        # the same operations as _term, so costs and the exact counts agree to the bit
        return self._term(rollout.controls - self.d).sum(axis=-1)

    def global_minimum(self) -> float:
        return float(sum(t[0] for t in self._terms))

    def count_at_most(self, threshold: float) -> int:
        return count_sums_at_most(self._terms, threshold)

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


def count_sums_at_most(sorted_terms: list[np.ndarray], threshold: float) -> int:
    """How many tuples (one value from each sorted array) sum to at most ``threshold``.

    Meet in the middle when both halves of the dimensions have at most 2**21 combinations:
    every sum of the first half against the sorted sums of the second, by bisection.
    Otherwise depth-first over the dimensions with pruning: only partial sums that can
    still stay under the threshold are expanded, and the last dimension is bisected.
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

    def count(j: int, remaining: float) -> int:
        terms = sorted_terms[j]
        if remaining >= ceilings[j]:  # every completion fits: count them without expanding
            return int(sizes[j])
        if j == len(sorted_terms) - 1:
            return int(np.searchsorted(terms, remaining, side="right"))
        limit = remaining - floors[j + 1]
        total = 0
        for v in terms[: np.searchsorted(terms, limit, side="right")].tolist():
            total += count(j + 1, remaining - v)
        return total

    return count(0, threshold)


def _all_sums(terms: list[np.ndarray]) -> np.ndarray:
    total = np.zeros(1)
    for t in terms:
        total = (total[:, None] + t[None, :]).ravel()
    return total


@hookimpl
def register_heuristics(register):
    register("bowl-cosine", BowlCosine)
