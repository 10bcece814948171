"""Pure random search (the paper's section 2.2)."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, ExactRun, hookimpl

_PERMUTE_LIMIT = 2**24
_DRAW_AT_LEAST = 1024  # small batches are cut from draws of this many rows


class RandomSearch(BaseSearcher):
    """Pure random search: uniformly random configurations.

    Options:
      replacement: true (the paper) draws with replacement; false never proposes a
        configuration twice and is exhausted after n_config proposals.
      batch: configurations per ask (default 16384: numpy's cost per call is then under
        2% of a batch); counting is per configuration, so a hit inside a batch counts the
        cycles up to it.

    Exact run lengths (``exact_visits``), equal to simulation in distribution: with
    replacement every cycle proposes one of K marked configurations with probability
    K / n_config, so the cycles between them are geometric and which one is uniform; without
    replacement the marked configurations sit at a uniformly random K-subset of the
    positions 1..n_config, in a uniformly random order (the first is the negative
    hypergeometric). With replacement the distinct count is its expectation given the
    cycles and how the run ended (before the stopping draw the draws avoid the stopping
    set), rounded; it needs n_config / K <= 2**52 (int64 sums).
    """

    def __init__(self, space, rng, *, replacement: bool = True, batch: int = 16384) -> None:
        super().__init__(space, rng)
        if not isinstance(batch, int) or isinstance(batch, bool) or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        if not isinstance(replacement, bool):
            raise ValueError(f"replacement must be true or false, got {replacement!r}")
        self.batch = batch
        self.replacement = replacement
        self._order: np.ndarray | None = None
        self._pos = 0
        self._seen: set | None = None
        self._drawn: np.ndarray | None = None  # rows drawn ahead for small batches
        self._drawn_pos = 0
        if not self.replacement:
            if space.flat_fits and space.n_config <= _PERMUTE_LIMIT:
                self._order = rng.permutation(space.n_config)
            else:
                self._seen = set()

    def ask(self) -> np.ndarray:
        if self.replacement:
            if self.batch >= _DRAW_AT_LEAST:
                return self.space.sample(self.rng, self.batch)
            # one numpy call per row would cost more than the rest of the round: draw rows
            # ahead (the same uniform, independent draws) and hand them out a batch at a time
            if self._drawn is None or self._drawn_pos + self.batch > len(self._drawn):
                self._drawn = self.space.sample(self.rng, _DRAW_AT_LEAST // self.batch * self.batch)
                self._drawn_pos = 0
            start, self._drawn_pos = self._drawn_pos, self._drawn_pos + self.batch
            return self._drawn[start : self._drawn_pos]
        if self._order is not None:
            chunk = self._order[self._pos : self._pos + self.batch]
            self._pos += len(chunk)
            if len(chunk) == 0:
                self.emit("exhausted")
            return self.space.unflat(chunk)
        return self._ask_rejecting()

    def _ask_rejecting(self) -> np.ndarray:
        # The space is too large to permute (over 2**24 configurations), so repeats are
        # rare: draw a batch at once and reject the configurations already proposed.
        rows: list[np.ndarray] = []
        wanted = min(self.batch, self.space.n_config - len(self._seen))
        while wanted > 0:
            cand = self.space.sample(self.rng, wanted)
            keys = (
                self.space.flat(cand).tolist()
                if self.space.flat_fits
                else [tuple(r) for r in cand.tolist()]
            )
            for row, key in zip(cand, keys, strict=True):
                if key not in self._seen:
                    self._seen.add(key)
                    rows.append(row)
            wanted = min(self.batch - len(rows), self.space.n_config - len(self._seen))
        if not rows:
            self.emit("exhausted")
            return self.empty()
        return np.array(rows, dtype=np.int64)

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        pass

    def exact_visits(self, marked: np.ndarray, stop_rows: int, budget: int) -> ExactRun:
        """When each of ``marked`` is proposed, in distribution (see :class:`harness.ExactRun`)."""
        k, n = len(marked), self.space.n_config
        if self.replacement and k and n / k > _GAP_LIMIT:
            raise NotImplementedError(
                f"random search's exact run length draws int64 gaps: n_config / K = {n / k:.3g} "
                f"is over 2**52; use run_length = 'simulate'"
            )
        rng = np.random.default_rng(self.rng.integers(2**63))  # its own stream, drawn once
        if self.replacement:
            cycles, rows = self._visits_with_replacement(rng, k, n, stop_rows, budget)
        else:
            cycles, rows = self._visits_without_replacement(rng, k, n, stop_rows, budget)
        stops = np.flatnonzero(rows < stop_rows)
        if len(stops):
            cycles, rows = cycles[: stops[0] + 1], rows[: stops[0] + 1]
            end = int(cycles[-1])
        else:
            end = int(budget) if self.replacement else int(min(budget, n))
        if self.replacement:
            distinct = _expected_distinct(n, stop_rows, end, stopped=bool(len(stops)))
        else:
            distinct = end
        return ExactRun(
            cycles=cycles,
            rows=rows,
            end=end,
            distinct=min(distinct, end),
            exhausted=not self.replacement and end == n and not len(stops),
            law="distribution",
        )

    @staticmethod
    def _visits_with_replacement(rng, k: int, n: int, stop_rows: int, budget: int):
        """Geometric gaps between proposals of the marked set, a uniform row each."""
        cycles, rows, at, block = [], [], 0, 256
        while at < budget and k:
            gaps = rng.geometric(k / n, size=block).astype(np.int64)
            r = rng.integers(k, size=block)
            # cut where the float sum passes the budget, so the int64 sum cannot overflow
            past = np.searchsorted(np.cumsum(gaps, dtype=np.float64) + at, budget * 1.000001 + 2)
            c = at + np.cumsum(gaps[: past + 1])
            cycles.append(c)
            rows.append(r[: past + 1])
            at = int(c[-1])
            if past < block or (r < stop_rows).any():
                break
            block = min(block * 2, 1 << 16)
        if not cycles:
            return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
        c, r = np.concatenate(cycles), np.concatenate(rows)
        keep = c <= budget
        return c[keep], r[keep].astype(np.int64)

    @staticmethod
    def _visits_without_replacement(rng, k: int, n: int, stop_rows: int, budget: int):
        """The marked rows at a uniform k-subset of the positions, in a uniform order."""
        positions = np.sort(rng.choice(n, size=k, replace=False).astype(np.int64)) + 1
        rows = rng.permutation(k).astype(np.int64)
        keep = positions <= budget
        return positions[keep], rows[keep]


#: the largest mean gap (n_config / K) the exact law draws: its int64 sums stay exact
_GAP_LIMIT = 2**52


def _expected_distinct(n: int, stop_rows: int, end: int, *, stopped: bool) -> int:
    """The expected distinct count of ``end`` uniform draws with replacement, given how they
    ended: draws before the stopping one avoid the ``stop_rows`` configurations, so they are
    uniform over the other ``n - stop_rows`` (the stopping draw adds one)."""
    m = n - stop_rows
    before = end - 1 if stopped else end
    if m <= 0 or before <= 0:
        return int(stopped)
    seen = -m * np.expm1(before * np.log1p(-1.0 / m)) if m > 1 else 1.0
    return int(round(seen)) + int(stopped)


# how harness.testing (and `hillbench plugins --check`) exercises the options
RandomSearch.contract = {
    "cases": [
        {"options": {}},
        {"options": {"replacement": False, "batch": 3}, "exhaustive": True},
    ]
}


@hookimpl
def register_searchers(register):
    register("random", RandomSearch)
