"""rrhc's climbs computed ahead, in compiled code: the rows its ask/tell would propose.

Random-restart hill climbing decides every move from costs alone, so when the trial's costs
are data (a table or separable terms: :class:`harness.engine.evaluation.CostOracle`) the whole
climb can be computed without a round through Python per neighbour sweep. :class:`Ahead`
does that for :class:`plugins.searchers.rrhc.RandomRestartHillClimbing` (its
``lookahead``): each ``ask`` returns the rows of many consecutive sweeps, exactly the rows
and in exactly the order the stepwise searcher would ask them, and the harness checks,
costs and counts them as any batch. Nothing is decided differently:

* sweeps, moves and ties are the stepwise code's: neighbours in the space's order (axis:
  dimension 0 down, up, dimension 1 down, ...; full: ``itertools.product((-1, 0, 1))``),
  the lowest cost moved to if strictly lower, ties to the first; with ``memory``, the
  neighbours already seen are not asked again and come after the fresh ones in the choice;
* restarts draw from the searcher's generator in the same order (block by block,
  plugins/searchers/_ahead.py); ``memory``'s last resort (a point drawn from the
  configurations not seen yet, after 64 draws of seen ones) rewinds the generator to the
  block's start, replays the draws used and draws in Python, exactly as the stepwise code
  (it is rare: only a space nearly run out gets there);
* ``memory``'s seen set is plugins/searchers/_visited.py (bits in cells of neighbours); a
  seen neighbour's cost is computed again from the oracle, the same bits as first told;
* an axis sweep costs its neighbours first; their first lowest is where the climb goes next
  (or the next restart point, at a minimum) but for a rare tie that memory breaks the other
  way, so the next sweep's table costs and seen-set cells are prefetched then
  (plugins/searchers/_prefetch.py), a hint that changes no value: 1.2-2.4x on tables past
  the caches, 1.3-3x with memory, measured kernel alone;
* the kernel stops at the trial's budget (the last chunk may end up to one sweep past it;
  the harness evaluates only up to the budget, as for any batch).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from harness import CostOracle, oracle_cost
from harness.space import ControlSpace, _full_offsets
from plugins.searchers._ahead import (
    NOUT,
    NSTARTS,
    SPOS,
    Chunks,
    get_row,
    put_row,
)
from plugins.searchers._prefetch import far, prefetch
from plugins.searchers._visited import (
    BSHIFT,
    CSTRIDE,
    MASK,
    SHIFT,
    Visited,
    cell_bit,
    is_seen,
    mark,
    prefetch_cell,
    word_slot,
)

#: draws of seen points before ``memory`` draws from what is left (rrhc's rule)
REDRAWS = 64

# kernel statuses
FULL, NEED_STARTS, FALLBACK, EXHAUSTED, GROW = range(5)
# slots of the integer state after the shared ones (SPOS, NSTARTS, NOUT)
PHASE, TRIES, FORCED, COUNT, CELLS = 3, 4, 5, 6, 7
RESTART, CLIMB = 0, 1


class Ahead(Chunks):
    """The climbs of one rrhc trial, computed in chunks (see the module docstring).

    ``left_point(seen_codes)`` is the searcher's own last-resort draw for ``memory``.
    """

    def __init__(
        self,
        space: ControlSpace,
        rng: np.random.Generator,
        oracle: CostOracle,
        budget: int,
        *,
        full: bool,
        memory: bool,
        left_point: Callable[[np.ndarray], np.ndarray],
    ) -> None:
        ndim = space.ndim
        offsets = _full_offsets(ndim) if full else np.empty((0, ndim), dtype=np.int64)
        n_nb = len(offsets) if full else 2 * ndim
        super().__init__(space, rng, oracle, budget, 1 + n_nb, 8)
        self.memory, self.left_point, self.offsets = memory, left_point, offsets
        self.cur = np.zeros(ndim, dtype=np.int64)
        self.forced = np.zeros(ndim, dtype=np.int64)  # the next start, when ist[FORCED]
        self.cur_cost = np.full(1, np.inf)
        self.known_rows = np.empty((n_nb, ndim), dtype=np.int64)  # memory's seen neighbours
        self.known_cost = np.empty(n_nb, dtype=np.float64)
        self.known_at = np.empty(n_nb, dtype=np.int64)  # axis: a seen neighbour as j * npd + v
        # memory's seen set (plugins/searchers/_visited.py); a stand-in without memory
        self.visited = Visited(space) if memory else None
        self.bits = self.visited.bits if memory else np.zeros((1, 2), dtype=np.int64)
        self.hashed = memory and not self.visited.direct
        self.layout = self.visited.layout if memory else np.zeros((5, ndim), dtype=np.int64)
        # the largest count of configurations the kernel compares with (memory's exhaustion)
        self.n_config = min(space.n_config, 2**62) if space.flat_fits else 2**62
        self.exhausted = False
        self.nb_cost = np.empty(2 * ndim, dtype=np.float64)  # scratch: an axis sweep's costs
        self.hint_at = np.zeros(ndim, dtype=np.int64)  # scratch: where the next sweep is
        # prefetch the next sweep's lines: worth it where they are far (memory's seen
        # set, a table past the caches), measured
        self.hint = bool(memory or far(oracle.table))

    def warm(self, plan: np.ndarray) -> None:
        """Start the next climb at ``plan`` (no draw, as the stepwise warm start)."""
        self.forced[:] = plan
        self.ist[FORCED] = 1

    def ask(self) -> np.ndarray:
        if self.exhausted:
            return np.empty((0, self.space.ndim), dtype=np.int64)
        out, out_costs, want = self.new_chunk()
        while True:
            status = _climb(
                self.ist, self.cur, self.cur_cost, self.forced, self.starts, self.offsets,
                self.space.max_index, self.oracle.n_per_dim, self.oracle.terms,
                self.oracle.table, self.memory, self.bits, self.layout, self.n_config,
                out, out_costs, want, self.known_rows, self.known_cost, self.strides,
                self.prefix, self.known_at, self.hashed, self.nb_cost, self.hint,
                self.hint_at,
            )  # fmt: skip
            if status == FULL:
                break
            if status == EXHAUSTED:
                self.exhausted = True
                break
            if status == NEED_STARTS:
                self.draw_block()
            elif status == FALLBACK:
                self._fall_back()
            elif status == GROW:
                self._grow()
        return self.chunk_done(out, out_costs)

    # ---- what the kernel hands back to Python

    def _fall_back(self) -> None:
        """memory's last resort: the generator where stepping leaves it, then a Python draw."""
        self.rewind()
        seen = self.visited.codes(int(self.ist[COUNT]))
        self.forced[:] = self.left_point(seen)[0]
        self.ist[FORCED] = 1

    def _grow(self) -> None:
        """A larger hash table, sized for the cells the rest of the budget would add at the
        rate so far (at most 4x the cells now): one rehash where doubling would take
        several (15% of a climb's time at ndim 5-6, measured)."""
        cells, count = int(self.ist[CELLS]), max(int(self.ist[COUNT]), 1)
        rest = max(self.left - int(self.ist[NOUT]), 0)
        more = max(self.max_batch, min(rest * cells // count, 3 * cells))
        self.visited.grow(cells, more)
        self.bits = self.visited.bits


# --------------------------------------------------------------------------- compiled


@numba.njit(inline="always")
def _copy_row(src, k, dst, i):  # pragma: no cover - compiled
    for j in range(src.shape[1]):
        dst[i, j] = src[k, j]


@numba.njit(inline="always")
def _candidate(
    out,
    i,
    nk,
    out_costs,
    terms,
    table,
    npd,
    memory,
    bits,
    hashed,
    layout,
    ist,
    known_rows,
    known_cost,
):  # pragma: no cover - compiled
    """Take the neighbour just written to ``out[i]``: cost it and keep it (``i + 1``), or,
    with memory, set it aside as known with its cost. Returns the rows and the known."""
    c = oracle_cost(terms, table, npd, out, i)
    if memory:
        cell, bit = cell_bit(out, i, layout)
        s = word_slot(bits, cell, hashed)
        if is_seen(bits, s, bit):
            _copy_row(out, i, known_rows, nk)
            known_cost[nk] = c
            return i, nk + 1
        ist[CELLS] += mark(bits, s, cell, bit, hashed)
        ist[COUNT] += 1
    out_costs[i] = c
    return i + 1, nk


@numba.njit(inline="always")
def _hint(
    at, npd, top, strides, table, separable, memory, bits, hashed, layout, restart
):  # fmt: skip  # pragma: no cover - compiled
    """Prefetch what the axis sweep of ``at`` will read: its neighbours' table costs (and,
    at a ``restart``, its own), and with memory its cell and the cells next to it that a
    neighbour falls in."""
    ndim = at.shape[0]
    if not separable:
        code = 0
        for j in range(ndim):
            code = code * npd + at[j]
        if restart:
            prefetch(table, code)
        for j in range(ndim):
            if at[j] > 0:
                prefetch(table, code - strides[j])
            if at[j] < top:
                prefetch(table, code + strides[j])
    if memory:
        cell = 0
        for j in range(ndim):
            cell += (at[j] >> layout[SHIFT, j]) * layout[CSTRIDE, j]
        prefetch_cell(bits, cell, hashed)
        for j in range(ndim):
            low = at[j] & layout[MASK, j]
            if low == 0 and at[j] > 0:
                prefetch_cell(bits, cell - layout[CSTRIDE, j], hashed)
            if low == layout[MASK, j] and at[j] < top:
                prefetch_cell(bits, cell + layout[CSTRIDE, j], hashed)


@numba.njit(cache=True, nogil=True)
def _climb(
    ist, cur, cur_cost, forced, starts, offsets, top, npd, terms, table, memory,
    bits, layout, n_config, out, out_costs, want, known_rows, known_cost, strides, prefix,
    known_at, hashed, nb_cost, hint, hint_at,
):  # fmt: skip  # pragma: no cover - compiled
    """Append whole batches (a restart with its sweep, or a sweep) to ``out`` until it holds
    ``want`` rows; returns a status when Python must act first (nothing of that batch is
    written yet, so the call resumes where it stopped)."""
    ndim = cur.shape[0]
    full = offsets.shape[0] > 0
    max_batch = 1 + (offsets.shape[0] if full else 2 * ndim)
    separable = terms.shape[0] > 0
    while True:
        n_out = ist[NOUT]
        if n_out >= want:
            return FULL
        if memory and hashed and (ist[CELLS] + max_batch) * 2 > bits.shape[0]:
            return GROW
        if ist[PHASE] == RESTART:
            if ist[FORCED]:
                ist[FORCED] = 0
                for j in range(ndim):
                    cur[j] = forced[j]
            else:
                while True:
                    if memory and ist[TRIES] == REDRAWS:  # 64 seen: draw once more, fall back
                        if ist[SPOS] >= ist[NSTARTS]:
                            return NEED_STARTS
                        ist[SPOS] += 1
                        ist[TRIES] = 0
                        return FALLBACK
                    if ist[SPOS] >= ist[NSTARTS]:
                        return NEED_STARTS
                    s = ist[SPOS]
                    ist[SPOS] += 1
                    get_row(starts, s, cur)
                    if not memory:
                        break
                    ist[TRIES] += 1
                    if ist[TRIES] == 1 and ist[COUNT] >= n_config:
                        ist[TRIES] = 0
                        return EXHAUSTED
                    cell, bit = cell_bit(starts, s, layout)
                    if not is_seen(bits, word_slot(bits, cell, hashed), bit):
                        ist[TRIES] = 0
                        break
            put_row(cur, out, n_out)
            c = oracle_cost(terms, table, npd, out, n_out)
            out_costs[n_out] = c
            if memory:
                cell, bit = cell_bit(out, n_out, layout)
                ist[CELLS] += mark(bits, word_slot(bits, cell, hashed), cell, bit, hashed)
                ist[COUNT] += 1
            cur_cost[0] = c
            n_out += 1
            ist[PHASE] = CLIMB
        # the sweep: the neighbours of cur, in the space's order, written where they go
        first = n_out
        nk = 0
        if full:
            for k in range(offsets.shape[0]):
                inside = True
                for j in range(ndim):
                    v = cur[j] + offsets[k, j]
                    if v < 0 or v > top:
                        inside = False
                        break
                    out[n_out, j] = v
                if inside:
                    n_out, nk = _candidate(
                        out, n_out, nk, out_costs, terms, table, npd,
                        memory, bits, hashed, layout, ist, known_rows, known_cost,
                    )  # fmt: skip
        else:
            # each neighbour differs from cur in one dimension j: its flat code is cur's
            # plus or minus a stride, its separable cost shares cur's first j terms
            # (prefix[j], added left to right as ever; the rest is added after, in order),
            # and its cell and bit are cur's with dimension j's part replaced
            cur_code = 0
            if not separable:
                for j in range(ndim):
                    cur_code = cur_code * npd + cur[j]
            if separable:
                acc = 0.0
                for j in range(ndim):
                    prefix[j] = acc
                    acc = terms[0, cur[0]] if j == 0 else acc + terms[j, cur[j]]
            # pass 1: the neighbours' costs, as rows (without memory) or kept for pass 2
            # (nb_cost[2 j] down, [2 j + 1] up), and the first lowest: where the climb goes
            # next, unless memory's choice (fresh rows first) breaks a tie otherwise
            low = np.inf
            low_k = -1
            for j in range(ndim):
                cj = cur[j]
                for up in range(2):
                    v = cj + 2 * up - 1
                    if 0 <= v <= top:
                        if separable:
                            c = terms[0, v] if j == 0 else prefix[j] + terms[j, v]
                            for q in range(j + 1, ndim):
                                c += terms[q, cur[q]]
                        else:
                            c = table[cur_code + (2 * up - 1) * strides[j]]
                        if c < low:
                            low = c
                            low_k = 2 * j + up
                        if memory:  # its row waits for pass 2
                            nb_cost[2 * j + up] = c
                        else:
                            put_row(cur, out, n_out)
                            out[n_out, j] = v
                            out_costs[n_out] = c
                            n_out += 1
            if hint:  # the next sweep's lines asked for now, to be in cache by then
                if low < cur_cost[0]:
                    for j in range(ndim):
                        hint_at[j] = cur[j]
                    hint_at[low_k >> 1] += 2 * (low_k & 1) - 1
                    _hint(hint_at, npd, top, strides, table, separable, memory, bits, hashed,
                          layout, False)  # fmt: skip
                elif ist[FORCED] == 0 and ist[SPOS] < ist[NSTARTS]:
                    get_row(starts, ist[SPOS], hint_at)
                    _hint(hint_at, npd, top, strides, table, separable, memory, bits, hashed,
                          layout, True)  # fmt: skip
            if memory:
                # pass 2: each neighbour fresh (a row) or seen (kept aside); its cell and bit
                # are cur's with dimension j's part replaced
                cur_cell = 0
                cur_bit = 0
                for j in range(ndim):
                    cur_cell += (cur[j] >> layout[SHIFT, j]) * layout[CSTRIDE, j]
                    cur_bit += (cur[j] & layout[MASK, j]) << layout[BSHIFT, j]
                # counts kept in registers through the sweep (a store to ist, an int64
                # array like out, would make every later load of the loop wait on it)
                count = ist[COUNT]
                cells = ist[CELLS]
                for j in range(ndim):
                    cj = cur[j]
                    sh, m = layout[SHIFT, j], layout[MASK, j]
                    cs, bs = layout[CSTRIDE, j], layout[BSHIFT, j]
                    base_cell = cur_cell - (cj >> sh) * cs  # cur's cell and bit without j
                    base_bit = cur_bit - ((cj & m) << bs)
                    for up in range(2):
                        v = cj + 2 * up - 1
                        if 0 <= v <= top:
                            c = nb_cost[2 * j + up]
                            cell = base_cell + (v >> sh) * cs
                            bit = base_bit + ((v & m) << bs)
                            s = word_slot(bits, cell, hashed)
                            if is_seen(bits, s, bit):  # known: kept aside as (j, v)
                                known_at[nk] = j * npd + v
                                known_cost[nk] = c
                                nk += 1
                                continue
                            cells += mark(bits, s, cell, bit, hashed)
                            count += 1
                            put_row(cur, out, n_out)
                            out[n_out, j] = v
                            out_costs[n_out] = c
                            n_out += 1
                ist[COUNT] = count
                ist[CELLS] = cells
        ist[NOUT] = n_out
        # the choice: the first lowest cost, fresh rows first, then the known ones
        best = np.inf
        pick = -1
        for r in range(first, n_out):
            if out_costs[r] < best:
                best = out_costs[r]
                pick = r
        known = -1
        for q in range(nk):
            if known_cost[q] < best:
                best = known_cost[q]
                known = q
        if best < cur_cost[0]:  # never when nothing was compared (best stays inf)
            if known >= 0 and full:
                get_row(known_rows, known, cur)
            elif known >= 0:
                cur[known_at[known] // npd] = known_at[known] % npd
            else:
                get_row(out, pick, cur)
            cur_cost[0] = best
            continue
        ist[PHASE] = RESTART
