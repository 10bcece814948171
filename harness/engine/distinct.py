"""How many different configurations a trial proposed: exact, at sort speed, in bounded memory.

Design notes: docs/design-notes.md, `harness.engine.distinct`.
"""

from __future__ import annotations

import numpy as np

from harness.space import ControlSpace

MERGE_AT = 1 << 24  # codes buffered before a merge into the sorted set (64 MiB as uint32)
BYTEMAP_FLUSH = 1 << 20  # codes buffered before they are marked in the byte map
BYTEMAP_LIMIT = 1 << 26  # spaces up to this many configurations use one byte each
_SMALL_FLUSH = 1 << 12  # codes from small batches, kept as Python ints until this many


class DistinctCounter:
    """Counts the distinct configurations added to it; :meth:`count` is exact."""

    def __init__(self, space: ControlSpace) -> None:
        self.flat = space.flat_fits
        self.n_config = space.n_config
        self.bytemap_mode = self.flat and self.n_config <= BYTEMAP_LIMIT
        self.code_dtype = np.uint32 if self.n_config <= 2**32 else np.int64
        self._bytemap: np.ndarray | None = None
        self._unique: np.ndarray | None = None  # sorted distinct codes (or rows)
        self._pending: list[np.ndarray] = []  # byte-map and row modes
        self._pending_n = 0
        self._small: list[int] = []
        self.sorted_mode = self.flat and not self.bytemap_mode
        self._buf = np.empty(0, dtype=self.code_dtype)  # sorted mode: codes, in arrival order
        self._buf_n = 0

    def add(self, codes_or_rows: np.ndarray) -> None:
        """Add a batch: flat int64 codes when the space has them, else ``(n, ndim)`` rows."""
        if self.sorted_mode:
            need = self._buf_n + len(codes_or_rows)
            if need > len(self._buf):
                grown = np.empty(max(need, 2 * len(self._buf), 1 << 16), dtype=self.code_dtype)
                grown[: self._buf_n] = self._buf[: self._buf_n]
                self._buf = grown
            self._buf[self._buf_n : need] = codes_or_rows  # uint32 when it fits: a faster sort
            self._buf_n = need
            if need >= MERGE_AT and need >= self._unique_n():
                self._merge_buffer()
            return
        self._pending.append(codes_or_rows)
        self._pending_n += len(codes_or_rows)
        if self.bytemap_mode:
            if self._pending_n >= BYTEMAP_FLUSH:
                self._merge(final=False)
        elif self._pending_n >= max(MERGE_AT, self._unique_n()):  # whole rows
            self._merge(final=False)

    def add_codes(self, codes: list[int]) -> None:
        """Add flat codes given as Python ints (the trial loop's small-batch path)."""
        self._small.extend(codes)
        if len(self._small) >= _SMALL_FLUSH:
            self._flush_small()

    def count(self) -> int:
        self._flush_small()
        if self.sorted_mode:
            if self._unique is None:  # everything still buffered: one sort, count the changes
                codes = self._buf[: self._buf_n]
                codes.sort()
                return int(len(codes) > 0) + int(np.count_nonzero(codes[1:] != codes[:-1]))
            self._merge_buffer()
            return self._unique_n()
        self._merge(final=True)
        if self._bytemap is not None:
            return int(np.count_nonzero(self._bytemap))
        return self._unique_n()

    def _unique_n(self) -> int:
        return 0 if self._unique is None else len(self._unique)

    def _flush_small(self) -> None:
        if self._small:
            small, self._small = self._small, []
            self.add(np.array(small, dtype=np.int64))

    def _merge_buffer(self) -> None:
        """Sort the buffered codes and merge them into the sorted distinct set."""
        codes = self._buf[: self._buf_n]
        self._buf_n = 0
        codes.sort()
        new = _dedupe_sorted(codes)  # a copy: the buffer is reused
        if self._unique is not None:
            both = np.concatenate([self._unique, new])
            both.sort(kind="stable")  # two sorted runs: timsort merges them in linear time
            new = _dedupe_sorted(both)
        self._unique = new

    def _merge(self, final: bool) -> None:
        if not self._pending:
            return
        new = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        self._pending, self._pending_n = [], 0
        if not self.flat:
            if self._unique is not None:
                new = np.concatenate([self._unique, new])
            self._unique = np.unique(new, axis=0)
            return
        if self.bytemap_mode and (self._bytemap is not None or not final):
            if self._bytemap is None:
                self._bytemap = np.zeros(self.n_config, dtype=np.uint8)
            self._bytemap[new] = 1
            return
        self._unique = _sorted_unique(new)  # a short trial in a byte-map space: no map needed


def _sorted_unique(codes: np.ndarray) -> np.ndarray:
    codes.sort()
    return _dedupe_sorted(codes)


def _dedupe_sorted(codes: np.ndarray) -> np.ndarray:
    """The distinct values of sorted ``codes``, always a new array."""
    if len(codes) < 2:
        return codes.copy()
    keep = np.empty(len(codes), dtype=bool)
    keep[0] = True
    np.not_equal(codes[1:], codes[:-1], out=keep[1:])
    return codes[keep]
