from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness import Rollout
from harness.api import Session

QUICK = Path(__file__).parents[1] / "scenarios" / "quick.toml"


def test_notebook_api_matches_the_runner():
    s = Session(QUICK, trials=2)
    cell = s.cell("bowl-cosine", **{"space.ndim": 2})
    trial = s.trial(cell, "rrhc", index=1)
    parts = s.build(trial)
    batch = parts.space.sample(np.random.default_rng(0), 8)
    costs, _ = s.evaluate(parts, batch)
    np.testing.assert_array_equal(
        costs, parts.heuristic.cost(Rollout(controls=parts.space.values(batch)))
    )
    a, b = s.run(trial), s.run(trial)
    assert a.cycles == b.cycles and a.trace == b.trace
    assert a.instance == {"d_index": parts.heuristic.d_index.tolist()}
    assert s.world(cell, 1) is None  # Eq. 1 has no world


def test_cell_lookup_explains_misses():
    s = Session(QUICK, trials=1)
    with pytest.raises(KeyError, match="0 cells match"):
        s.cell("bowl-cosine", **{"space.ndim": 99})
