"""Pure random search (the paper's section 2.2)."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, hookimpl

_PERMUTE_LIMIT = 2**24


class RandomSearch(BaseSearcher):
    """Pure random search: uniformly random configurations.

    Options:
      replacement: true (the paper) draws with replacement; false never proposes a
        configuration twice and is exhausted after n_config proposals.
      batch: configurations per ask (default 256); counting is per configuration.
    """

    def __init__(self, space, rng, *, replacement: bool = True, batch: int = 256) -> None:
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
        if not self.replacement:
            if space.flat_fits and space.n_config <= _PERMUTE_LIMIT:
                self._order = rng.permutation(space.n_config)
            else:
                self._seen = set()

    def ask(self) -> np.ndarray:
        if self.replacement:
            return self.space.sample(self.rng, self.batch)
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
