"""Tabu search computed ahead, in compiled code: the rows its ask/tell would propose.

Tabu search (plugins/searchers/tabu.py) decides every move from costs alone between its
restarts, so on table and separable evaluation (``lookahead``) :class:`Ahead` computes its
rounds in compiled code and each ask returns many rounds' rows (the chunks, restart blocks
and tell-time check of plugins/searchers/_ahead.py). Nothing is decided differently: the
neighbours in the space's order less the tabu ones (the last ``tenure`` points left,
compared by flat code), the first lowest moved to even uphill, the point left made tabu, a
restart (empty tabu list) after ``patience`` moves without a new best of the run or when
every neighbour is tabu. Spaces without flat codes keep the stepwise path.
"""

from __future__ import annotations

import numba
import numpy as np

from harness import CostOracle, oracle_cost
from harness.space import ControlSpace, _full_offsets
from plugins.searchers._ahead import NOUT, NSTARTS, SPOS, Chunks, get_row, put_row

FULL, NEED_STARTS = 0, 1
# slots of the integer state after the shared ones (SPOS, NSTARTS, NOUT)
PHASE, STALE, NTABU, HEAD = 3, 4, 5, 6
RESTART, CLIMB = 0, 1


class Ahead(Chunks):
    """The rounds of one tabu-search trial, computed in chunks."""

    def __init__(
        self,
        space: ControlSpace,
        rng: np.random.Generator,
        oracle: CostOracle,
        budget: int,
        *,
        full: bool,
        tenure: int,
        patience: int,
    ) -> None:
        ndim = space.ndim
        offsets = _full_offsets(ndim) if full else np.empty((0, ndim), dtype=np.int64)
        n_nb = len(offsets) if full else 2 * ndim
        super().__init__(space, rng, oracle, budget, 1 + n_nb, 7)
        self.offsets, self.patience = offsets, patience
        self.cur = np.zeros(ndim, dtype=np.int64)
        self.fx_best = np.full(2, np.inf)  # the current cost, the run's best
        self.tabu = np.empty(tenure, dtype=np.int64)  # a ring of flat codes

    def ask(self) -> np.ndarray:
        out, out_costs, want = self.new_chunk()
        while _rounds(
            self.ist, self.cur, self.fx_best, self.tabu, self.patience, self.starts,
            self.offsets, self.space.max_index, self.oracle.n_per_dim, self.oracle.terms,
            self.oracle.table, self.strides, self.prefix, out, out_costs, want,
        ) == NEED_STARTS:  # fmt: skip
            self.draw_block()
        return self.chunk_done(out, out_costs)


@numba.njit(cache=True, nogil=True)
def _rounds(
    ist, cur, fx_best, tabu, patience, starts, offsets, top, npd, terms, table, strides,
    prefix, out, out_costs, want,
):  # fmt: skip  # pragma: no cover - compiled
    """Append whole rounds (a restart with its sweep, or a sweep) to ``out`` until it holds
    ``want`` rows; NEED_STARTS (nothing of that round written) when the restart points ran
    out."""
    ndim = cur.shape[0]
    full = offsets.shape[0] > 0
    separable = terms.shape[0] > 0
    tenure = tabu.shape[0]
    while True:
        n_out = ist[NOUT]
        if n_out >= want:
            return FULL
        restart = ist[PHASE] == RESTART
        if restart:
            if ist[SPOS] >= ist[NSTARTS]:
                return NEED_STARTS
            get_row(starts, ist[SPOS], cur)
            ist[SPOS] += 1
            ist[NTABU] = 0
            ist[HEAD] = 0
            put_row(cur, out, n_out)
            c = oracle_cost(terms, table, npd, out, n_out)
            out_costs[n_out] = c
            fx_best[0] = c
            fx_best[1] = c
            ist[STALE] = 0
            n_out += 1
        # the sweep: cur's neighbours in the space's order, less the tabu ones
        cur_code = 0
        for j in range(ndim):
            cur_code = cur_code * npd + cur[j]
        ntabu = ist[NTABU]
        first = n_out
        if full:
            for k in range(offsets.shape[0]):
                inside = True
                code = 0
                for j in range(ndim):
                    v = cur[j] + offsets[k, j]
                    if v < 0 or v > top:
                        inside = False
                        break
                    out[n_out, j] = v
                    code = code * npd + v
                if not inside:
                    continue
                is_tabu = False
                for q in range(ntabu):
                    if tabu[q] == code:
                        is_tabu = True
                        break
                if is_tabu:
                    continue
                out_costs[n_out] = oracle_cost(terms, table, npd, out, n_out)
                n_out += 1
        else:
            # a neighbour differs from cur in one dimension j: its code is cur's plus or
            # minus a stride, its separable cost starts from cur's first j terms (prefix[j],
            # added left to right as ever; the rest added after, in order)
            if separable:
                acc = 0.0
                for j in range(ndim):
                    prefix[j] = acc
                    acc = terms[0, cur[0]] if j == 0 else acc + terms[j, cur[j]]
            for j in range(ndim):
                for step in (-1, 1):
                    v = cur[j] + step
                    if v < 0 or v > top:
                        continue
                    code = cur_code + step * strides[j]
                    is_tabu = False
                    for q in range(ntabu):
                        if tabu[q] == code:
                            is_tabu = True
                            break
                    if is_tabu:
                        continue
                    put_row(cur, out, n_out)
                    out[n_out, j] = v
                    if separable:
                        c = terms[0, v] if j == 0 else prefix[j] + terms[j, v]
                        for q in range(j + 1, ndim):
                            c += terms[q, cur[q]]
                    else:
                        c = table[code]
                    out_costs[n_out] = c
                    n_out += 1
        ist[NOUT] = n_out
        m = n_out - first
        if m == 0 or ist[STALE] >= patience:  # boxed in, or stalled: restart
            ist[PHASE] = RESTART
            continue
        # move to the first lowest, even uphill; the point left becomes tabu
        best = out_costs[first]
        pick = first
        for r in range(first + 1, n_out):
            if out_costs[r] < best:
                best = out_costs[r]
                pick = r
        tabu[ist[HEAD]] = cur_code
        ist[HEAD] = (ist[HEAD] + 1) % tenure
        if ist[NTABU] < tenure:
            ist[NTABU] += 1
        get_row(out, pick, cur)
        fx_best[0] = best
        if best < fx_best[1]:
            fx_best[1] = best
            ist[STALE] = 0
        else:
            ist[STALE] += 1
        ist[PHASE] = CLIMB
