"""The discrete control space of the paper (Eq. 2).

Each of ``ndim`` dimensions has ``2**ndiv + 1`` evenly spaced values from ``low`` to
``high`` inclusive. A configuration is an integer index vector; its physical control is
``low + index * (high - low) / 2**ndiv``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numba
import numpy as np

INDEX_DTYPE = np.int64


@dataclass(frozen=True)
class ControlSpace:
    """A grid of ``(2**ndiv + 1) ** ndim`` control configurations."""

    ndim: int
    ndiv: int
    low: float | tuple[float, ...] = 0.0
    high: float | tuple[float, ...] = 1.0
    _lo: np.ndarray = field(init=False, repr=False, compare=False)
    _step: np.ndarray = field(init=False, repr=False, compare=False)
    _strides: np.ndarray | None = field(init=False, repr=False, compare=False)
    _axis: np.ndarray = field(init=False, repr=False, compare=False)
    _max: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.ndim, int) or isinstance(self.ndim, bool) or self.ndim < 1:
            raise ValueError(f"ndim must be an integer >= 1, got {self.ndim!r}")
        if (
            not isinstance(self.ndiv, int)
            or isinstance(self.ndiv, bool)
            or not 0 <= self.ndiv <= 30
        ):
            raise ValueError(f"ndiv must be an integer from 0 to 30, got {self.ndiv!r}")
        for name in ("low", "high"):
            size = np.size(getattr(self, name))
            if size not in (1, self.ndim):
                raise ValueError(
                    f"{name} has {size} values but ndim is {self.ndim}: "
                    f"give one number or one per dimension"
                )
        lo = np.broadcast_to(np.asarray(self.low, dtype=float), (self.ndim,)).copy()
        hi = np.broadcast_to(np.asarray(self.high, dtype=float), (self.ndim,)).copy()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(
                "need finite low < high in every dimension, "
                f"got low={self.low!r} high={self.high!r}"
            )
        object.__setattr__(self, "_lo", lo)
        object.__setattr__(self, "_max", 2**self.ndiv)
        object.__setattr__(self, "_step", (hi - lo) / 2**self.ndiv)
        strides = None
        if self.flat_fits:
            strides = np.array(
                [self.n_per_dim ** (self.ndim - 1 - j) for j in range(self.ndim)], dtype=INDEX_DTYPE
            )
        object.__setattr__(self, "_strides", strides)
        axis = np.zeros((2 * self.ndim, self.ndim), dtype=INDEX_DTYPE)
        for j in range(self.ndim):
            axis[2 * j, j] = -1
            axis[2 * j + 1, j] = 1
        object.__setattr__(self, "_axis", axis)

    @property
    def n_per_dim(self) -> int:
        return 2**self.ndiv + 1

    @property
    def n_config(self) -> int:
        """Exact number of configurations (a Python int; may exceed 2**63)."""
        return self.n_per_dim**self.ndim

    @property
    def max_index(self) -> int:
        return 2**self.ndiv

    @property
    def flat_fits(self) -> bool:
        """Whether every configuration has a flat int64 index (kept below 2**62 for headroom)."""
        return self.n_config <= 2**62

    def values(self, indices: np.ndarray) -> np.ndarray:
        """Physical controls for index vectors, shape ``(..., ndim)``."""
        return self._lo + np.asarray(indices) * self._step

    def grid_values(self, dim: int = 0) -> np.ndarray:
        """All physical values along one dimension."""
        return self._lo[dim] + np.arange(self.n_per_dim) * self._step[dim]

    def contains(self, indices: np.ndarray) -> np.ndarray:
        """Which rows of ``indices`` lie inside the bounds."""
        indices = np.asarray(indices)
        return ((indices >= 0) & (indices <= self._max)).all(axis=-1)

    def sample(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """``n`` uniformly random configurations, shape ``(n, ndim)``."""
        return rng.integers(
            0, self.max_index, size=(n, self.ndim), endpoint=True, dtype=INDEX_DTYPE
        )

    def axis_neighbours(self, index: np.ndarray) -> np.ndarray:
        """The ±1 neighbours along each dimension inside the bounds (up to ``2*ndim``).

        Order: dimension 0 down, dimension 0 up, dimension 1 down, ...
        """
        # one compiled call: this is every hill climber's inner loop, one call per step
        return _axis_neighbours(np.asarray(index, dtype=INDEX_DTYPE).reshape(-1), self._max)

    def full_neighbours(self, index: np.ndarray) -> np.ndarray:
        """All ``3**ndim - 1`` neighbours (every combination of -1, 0, +1) inside the bounds."""
        if self.ndim > 12:
            raise ValueError(
                f"the full neighbourhood of {self.ndim} dimensions has 3**{self.ndim} - 1 "
                f"configurations; use the axis neighbourhood above 12 dimensions"
            )
        offsets = _full_offsets(self.ndim)
        cand = np.asarray(index, dtype=INDEX_DTYPE) + offsets
        return cand[self.contains(cand)]

    def flat(self, indices: np.ndarray) -> np.ndarray:
        """Flat (C-order) int64 index of each configuration; requires :attr:`flat_fits`."""
        if self._strides is None:
            raise ValueError(f"n_config = {self.n_config} does not fit a flat int64 index")
        return np.asarray(indices, dtype=INDEX_DTYPE) @ self._strides

    def unflat(self, flat: np.ndarray) -> np.ndarray:
        """Index vectors for flat indices (inverse of :meth:`flat`)."""
        if self._strides is None:
            raise ValueError(f"n_config = {self.n_config} does not fit a flat int64 index")
        flat = np.asarray(flat, dtype=INDEX_DTYPE)
        return (flat[..., None] // self._strides) % self.n_per_dim

    def describe(self) -> dict:
        low = self.low if np.isscalar(self.low) else list(self.low)
        high = self.high if np.isscalar(self.high) else list(self.high)
        return {"ndim": self.ndim, "ndiv": self.ndiv, "low": low, "high": high}


@numba.njit(cache=True, nogil=True)
def _axis_neighbours(index, top):  # pragma: no cover - compiled
    ndim = index.shape[0]
    n = 0
    for j in range(ndim):
        n += (index[j] > 0) + (index[j] < top)
    out = np.empty((n, ndim), dtype=np.int64)
    k = 0
    for j in range(ndim):
        for step in (-1, 1):
            v = index[j] + step
            if 0 <= v <= top:
                out[k, :] = index
                out[k, j] = v
                k += 1
    return out


_OFFSETS: dict[int, np.ndarray] = {}


def _full_offsets(ndim: int) -> np.ndarray:
    if ndim not in _OFFSETS:
        rows = [r for r in itertools.product((-1, 0, 1), repeat=ndim) if any(r)]
        _OFFSETS[ndim] = np.array(rows, dtype=INDEX_DTYPE)
    return _OFFSETS[ndim]
