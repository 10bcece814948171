"""Hooke-Jeeves computed ahead, in compiled code: the rows its ask/tell would propose.

Hooke-Jeeves (plugins/searchers/hooke_jeeves.py) decides every probe, pattern move and step
halving from costs alone between its restarts, so on table and separable evaluation
(``lookahead``) :class:`Ahead` runs its search in compiled code and each ask returns many
asks' rows (the chunks, restart blocks and tell-time check of plugins/searchers/_ahead.py).
Nothing is decided differently: the same probes in the same order (+s before -s, clipped to
the bounds, a probe that would not move skipped), the same strict comparisons and first
lowest of a ``both`` pair; the search is a state machine that stops only between two asks,
so a chunk ends where a stepwise ask would.
"""

from __future__ import annotations

import numba
import numpy as np

from harness import CostOracle, oracle_cost
from harness.space import ControlSpace
from plugins.searchers._ahead import NOUT, NSTARTS, SPOS, Chunks, get_row, put_row
from plugins.searchers._prefetch import far, prefetch

FULL, NEED_STARTS = 0, 1
# slots of the integer state after the shared ones (SPOS, NSTARTS, NOUT)
PHASE, DIM, PROBE, STEP, FROM_P = 3, 4, 5, 6, 7
# phases: a restart, a dimension of an exploratory move, a pattern move
START, EXPLORE, PATTERN = 0, 1, 2
# slots of the float state
FB, FX = 0, 1


class Ahead(Chunks):
    """The asks of one Hooke-Jeeves trial, computed in chunks."""

    def __init__(
        self,
        space: ControlSpace,
        rng: np.random.Generator,
        oracle: CostOracle,
        budget: int,
        *,
        step: int,
        both: bool,
    ) -> None:
        ndim = space.ndim
        super().__init__(space, rng, oracle, budget, 2 if both else 1, 8)
        self.step, self.both = step, both
        self.b = np.zeros(ndim, dtype=np.int64)  # the base point
        self.x = np.zeros(ndim, dtype=np.int64)  # the point an exploration has reached
        self.f = np.full(2, np.inf)  # the base's cost (FB), the exploration's (FX)
        self.hint = far(oracle.table)  # prefetch an exploration's probes from the table

    def ask(self) -> np.ndarray:
        out, out_costs, want = self.new_chunk()
        while _search(
            self.ist, self.b, self.x, self.f, self.step, self.both, self.starts,
            self.space.max_index, self.oracle.n_per_dim, self.oracle.terms, self.oracle.table,
            out, out_costs, want, self.hint, self.strides,
        ) == NEED_STARTS:  # fmt: skip
            self.draw_block()
        return self.chunk_done(out, out_costs)


@numba.njit(inline="always")
def _emit(row, out, out_costs, n_out, terms, table, npd):  # pragma: no cover - compiled
    """Write ``row`` as the next row, costed; returns its cost."""
    put_row(row, out, n_out)
    c = oracle_cost(terms, table, npd, out, n_out)
    out_costs[n_out] = c
    return c


@numba.njit(cache=True, nogil=True)
def _search(
    ist, b, x, f, step, both, starts, top, npd, terms, table, out, out_costs, want, hint,
    strides,
):  # fmt: skip  # pragma: no cover - compiled
    """Append whole asks to ``out`` until it holds ``want`` rows; NEED_STARTS (nothing of that
    ask written) when the restart points ran out. Every ask is checked for room first, so the
    state kept between calls is always that between two asks."""
    ndim = b.shape[0]
    n_out = ist[NOUT]
    while True:
        phase = ist[PHASE]
        if phase == START:
            if n_out >= want:
                break
            if ist[SPOS] >= ist[NSTARTS]:
                ist[NOUT] = n_out
                return NEED_STARTS
            get_row(starts, ist[SPOS], b)
            ist[SPOS] += 1
            f[FB] = _emit(b, out, out_costs, n_out, terms, table, npd)
            n_out += 1
            ist[STEP] = step
            _explore_from(b, x, f, ist, 0)
            if hint:
                _prefetch_probes(x, 0, ist[STEP], top, npd, table, strides)
        elif phase == EXPLORE:
            i = ist[DIM]
            if i == ndim:  # the exploration is over
                if f[FX] < f[FB]:
                    ist[PHASE] = PATTERN
                elif ist[FROM_P]:  # the pattern point paid nothing: explore around b
                    _explore_from(b, x, f, ist, 0)
                    if hint:
                        _prefetch_probes(x, 0, ist[STEP], top, npd, table, strides)
                else:
                    ist[STEP] //= 2
                    if ist[STEP] == 0:  # step 1 found nothing lower: restart
                        ist[PHASE] = START
                    else:
                        _explore_from(b, x, f, ist, 0)
                        if hint:
                            _prefetch_probes(x, 0, ist[STEP], top, npd, table, strides)
                continue
            s = ist[STEP]
            xi = x[i]
            up = min(xi + s, top)
            down = max(xi - s, 0)
            if both:
                if n_out >= want:
                    break
                first = n_out
                if up != xi:
                    x[i] = up
                    _emit(x, out, out_costs, n_out, terms, table, npd)
                    n_out += 1
                if down != xi:
                    x[i] = down
                    _emit(x, out, out_costs, n_out, terms, table, npd)
                    n_out += 1
                x[i] = xi
                pick = first
                for r in range(first + 1, n_out):
                    if out_costs[r] < out_costs[pick]:
                        pick = r
                if n_out > first and out_costs[pick] < f[FX]:
                    x[i] = out[pick, i]
                    f[FX] = out_costs[pick]
                    if hint:
                        _prefetch_probes(x, i + 1, s, top, npd, table, strides)
                ist[DIM] = i + 1
                continue
            # sequential: +s, then -s if +s was not lower, one row per ask
            probe = ist[PROBE]
            if probe == 0 and up == xi:
                probe = 1
            if probe == 1 and down == xi:
                probe = 2
            if probe == 2:  # no probe left in this dimension
                ist[DIM] = i + 1
                ist[PROBE] = 0
                continue
            if n_out >= want:
                ist[PROBE] = probe
                break
            x[i] = up if probe == 0 else down
            c = _emit(x, out, out_costs, n_out, terms, table, npd)
            n_out += 1
            if c < f[FX]:
                f[FX] = c
                ist[DIM] = i + 1
                ist[PROBE] = 0
                if hint:
                    _prefetch_probes(x, i + 1, s, top, npd, table, strides)
            else:
                x[i] = xi
                ist[PROBE] = probe + 1
        else:  # PATTERN: x is lower than b; jump to x + (x - b) and explore there
            if n_out >= want:
                break
            same = True
            for j in range(ndim):
                p = min(max(2 * x[j] - b[j], 0), top)
                b[j] = x[j]
                x[j] = p
                if p != b[j]:
                    same = False
            f[FB] = f[FX]
            if same:  # the pattern point is the base: explore around it
                _explore_from(b, x, f, ist, 0)
                if hint:
                    _prefetch_probes(x, 0, ist[STEP], top, npd, table, strides)
                continue
            f[FX] = _emit(x, out, out_costs, n_out, terms, table, npd)
            n_out += 1
            _explore_from(x, x, f, ist, 1)
            if hint:
                _prefetch_probes(x, 0, ist[STEP], top, npd, table, strides)
    ist[NOUT] = n_out
    return FULL


@numba.njit(inline="always")
def _explore_from(base, x, f, ist, from_p):  # pragma: no cover - compiled
    """Start an exploratory move at ``base`` (its cost in f[FB], or already in f[FX] when
    ``from_p``, the pattern point, which is ``x`` itself)."""
    if not from_p:
        for j in range(base.shape[0]):
            x[j] = base[j]
        f[FX] = f[FB]
    ist[PHASE] = EXPLORE
    ist[DIM] = 0
    ist[PROBE] = 0
    ist[FROM_P] = from_p


@numba.njit(inline="always")
def _prefetch_probes(x, i0, s, top, npd, table, strides):  # pragma: no cover - compiled
    """Prefetch the table costs of the probes of dimensions ``i0`` on from ``x``: what the
    exploration reads next unless a probe is kept first (then this is asked again)."""
    code = 0
    for j in range(x.shape[0]):
        code = code * npd + x[j]
    for j in range(i0, x.shape[0]):
        up = min(x[j] + s, top)
        down = max(x[j] - s, 0)
        prefetch(table, code + (up - x[j]) * strides[j])
        prefetch(table, code + (down - x[j]) * strides[j])
