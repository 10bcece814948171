"""The configurations rrhc's ``memory`` has evaluated, as bits in cells of neighbours.

A climb evaluates the neighbours of a short path, so the set it grows is a union of thin
tubes; a hash set of flat codes puts every one of them in its own random slot (two cache
misses per row, key and cost: 4x the cost of a climb without memory, measured). Here the
space is cut into cells of up to ``2**CELL_BITS`` (256) neighbouring configurations
(``2**b[j]`` values along dimension ``j``, the bits dealt out over the dimensions,
dimension 0 first), and a cell's configurations are the bits of a few 64-bit words: the
neighbours of a point mostly share its cell or a cell next to it, which the previous sweep
already touched (cells of 64, 512 and 1024 configurations measured slower).

A cell's words are one row ``(key, word, ...)`` of ``bits``: stored directly, row = cell,
when all cells fit in :data:`DIRECT_WORDS` (a table's spaces; the key is unused), else in a
hash table keyed by ``cell + 1`` (open addressing, linear probing, at most half full; 0 is
an empty slot, so a fresh table is zeros). Costs are not stored: a seen configuration's
cost is the oracle's, computed again (the same bits as the cost first told).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from harness.space import ControlSpace
from plugins.searchers._prefetch import prefetch2

#: the most words stored for every cell at once (16 MiB); more than this are hashed
DIRECT_WORDS = 1 << 21
#: configurations in a cell at most: ``2**CELL_BITS``, in ``2**(CELL_BITS - 6)`` words (or one)
CELL_BITS = 8
#: the hash table's first capacity (pairs)
FIRST_CAP = 1 << 10
# rows of :attr:`Visited.layout`
SHIFT, MASK, CSTRIDE, BSHIFT, NCELL = range(5)


def cell_layout(space: ControlSpace) -> np.ndarray:
    """``(5, ndim)`` int64: per dimension the bits ``b`` of a value that index inside a cell
    (SHIFT), their mask (MASK), the stride of the cell coordinate ``v >> b`` in the flat cell
    number (CSTRIDE, C order), the position of the ``b`` bits in the word (BSHIFT) and the
    cells along it (NCELL)."""
    ndim, npd = space.ndim, space.n_per_dim
    b = [0] * ndim
    total, grew = 0, True
    while total < CELL_BITS and grew:
        grew = False
        for j in range(ndim):
            if total < CELL_BITS and (1 << b[j]) < npd:
                b[j] += 1
                total += 1
                grew = True
    ncell = [((npd - 1) >> bj) + 1 for bj in b]
    layout = np.zeros((5, ndim), dtype=np.int64)
    cstride, bshift = 1, 0
    for j in reversed(range(ndim)):
        layout[SHIFT, j], layout[MASK, j] = b[j], (1 << b[j]) - 1
        layout[CSTRIDE, j], layout[BSHIFT, j], layout[NCELL, j] = cstride, bshift, ncell[j]
        cstride *= ncell[j]
        bshift += b[j]
    return layout


def n_cells(layout: np.ndarray) -> int:
    return math.prod(int(n) for n in layout[NCELL])


def words(layout: np.ndarray) -> int:
    """The 64-bit words of a cell."""
    return max(1, 2 ** int(layout[SHIFT].sum()) // 64)


class Visited:
    """The seen set of one trial: ``bits``, one row per cell (direct) or per slot (hashed),
    ``(key, word, word, ...)`` (a direct row's key is unused), and its ``layout``; the kernel
    reads and writes ``bits`` itself."""

    def __init__(self, space: ControlSpace) -> None:
        self.space = space
        self.layout = cell_layout(space)
        cells, width = n_cells(self.layout), 1 + words(self.layout)
        self.direct = cells * width <= DIRECT_WORDS
        self.bits = np.zeros((cells if self.direct else FIRST_CAP, width), dtype=np.int64)

    def full(self, cells: int, more: int) -> bool:
        """Whether ``more`` new cells could fill the hash table past half (never when direct)."""
        return not self.direct and (cells + more) * 2 > len(self.bits)

    def grow(self, cells: int, more: int) -> None:
        """A hash table twice as large (or more) for ``cells`` cells and ``more`` to come."""
        cap = len(self.bits)
        while (cells + more) * 2 > cap:
            cap *= 2
        bits = np.zeros((cap, self.bits.shape[1]), dtype=np.int64)
        _rehash(self.bits, bits)
        self.bits = bits

    def codes(self, count: int) -> np.ndarray:
        """The flat codes of the ``count`` configurations seen, in no particular order."""
        out = np.empty(count, dtype=np.int64)
        n = _codes(self.bits, self.direct, self.layout, self.space.n_per_dim, out)
        if n != count:
            raise AssertionError(f"the seen set holds {n} configurations, counted {count}")
        return out


# --------------------------------------------------------------------------- compiled


@numba.njit(inline="always")
def cell_bit(rows, i, layout):  # pragma: no cover - compiled
    """``(cell, bit)`` of ``rows[i]``: its cell's number and its bit in the cell's word."""
    cell = 0
    bit = 0
    for j in range(rows.shape[1]):
        v = rows[i, j]
        cell += (v >> layout[SHIFT, j]) * layout[CSTRIDE, j]
        bit += (v & layout[MASK, j]) << layout[BSHIFT, j]
    return cell, bit


@numba.njit(inline="always")
def word_slot(bits, cell, hashed):  # pragma: no cover - compiled
    """Where ``cell``'s words are: its own row when direct; else its slot, or the empty slot
    where it would go (linear probing from a multiplicative hash)."""
    if not hashed:
        return cell
    key = cell + 1
    mask = np.uint64(bits.shape[0] - 1)
    s = home_slot(bits, cell)
    while bits[s, 0] != 0 and bits[s, 0] != key:
        s = np.int64((np.uint64(s) + np.uint64(1)) & mask)
    return s


@numba.njit(inline="always")
def home_slot(bits, cell):  # pragma: no cover - compiled
    """The hashed slot where ``cell``'s probe starts (a multiplicative hash of ``cell + 1``)."""
    h = (np.uint64(cell + 1) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(20)
    return np.int64(h & np.uint64(bits.shape[0] - 1))


@numba.njit(inline="always")
def prefetch_cell(bits, cell, hashed):  # pragma: no cover - compiled
    """Ask for the words of ``cell`` (its row, or its hashed home slot) before they are read:
    both ends of the row, which may straddle two cache lines."""
    s = home_slot(bits, cell) if hashed else cell
    prefetch2(bits, s, 0)
    prefetch2(bits, s, bits.shape[1] - 1)


@numba.njit(inline="always")
def is_seen(bits, s, bit):  # pragma: no cover - compiled
    return (bits[s, 1 + (bit >> 6)] >> (bit & 63)) & 1 != 0


@numba.njit(inline="always")
def mark(bits, s, cell, bit, hashed):  # pragma: no cover - compiled
    """Set ``bit`` in the words at ``s``; returns 1 when that claimed a new hashed slot."""
    new = 0
    if hashed and bits[s, 0] == 0:
        bits[s, 0] = cell + 1
        new = 1
    bits[s, 1 + (bit >> 6)] |= np.int64(1) << (bit & 63)
    return new


@numba.njit(cache=True, nogil=True)
def _rehash(bits, new_bits):  # pragma: no cover - compiled
    for i in range(bits.shape[0]):
        if bits[i, 0] != 0:
            s = word_slot(new_bits, bits[i, 0] - 1, True)
            for w in range(bits.shape[1]):
                new_bits[s, w] = bits[i, w]


@numba.njit(cache=True, nogil=True)
def _codes(bits, direct, layout, npd, out):  # pragma: no cover - compiled
    ndim = layout.shape[1]
    n = 0
    for i in range(bits.shape[0]):
        if not direct and bits[i, 0] == 0:
            continue
        cell = i if direct else bits[i, 0] - 1
        for w in range(1, bits.shape[1]):
            word = bits[i, w]
            if word == 0:
                continue
            for b in range(64):
                if (word >> b) & 1 == 0:
                    continue
                bit = (w - 1) * 64 + b
                code = 0
                for j in range(ndim):
                    c = (cell // layout[CSTRIDE, j]) % layout[NCELL, j]
                    o = (bit >> layout[BSHIFT, j]) & layout[MASK, j]
                    code = code * npd + ((c << layout[SHIFT, j]) | o)
                if n < out.shape[0]:
                    out[n] = code
                n += 1
    return n
