"""Pure random search (the paper's section 2.2)."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, hookimpl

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
