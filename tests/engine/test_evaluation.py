"""Separable heuristics cost from per-dimension terms, to the bit; small batches are
accounted for on Python lists and give the same trials as the vector path."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import bowl_cell
from hypothesis import given, settings
from hypothesis import strategies as st

import harness.engine.loop as loop_module
from harness import Component, ControlSpace, Rollout
from harness.engine.evaluation import Evaluation
from harness.engine.tables import Tables
from harness.engine.trial import build_parts, run_trial
from harness.specs import TrialSpec
from harness.testing import check_heuristic
from plugins.heuristics.bowl_cosine import BowlCosine


@settings(max_examples=60, deadline=None)
@given(
    ndim=st.integers(1, 12),
    ndiv=st.integers(0, 9),
    f=st.floats(0.25, 40.0),
    d=st.sampled_from(["grid", "continuous"]),
    low=st.floats(-3.0, 0.5),
    seed=st.integers(0, 2**32),
    n=st.integers(1, 300),
)
def test_gathered_terms_equal_eq1_elementwise_to_the_bit(ndim, ndiv, f, d, low, seed, n):
    space = ControlSpace(ndim, ndiv, low=low, high=low + 1.5)
    rng = np.random.default_rng(seed)
    h = BowlCosine(space, rng, f=f, d=d)
    batch = space.sample(rng, n)
    expected = h.cost(Rollout(controls=space.values(batch)))
    evaluation = Evaluation(space, h, None, ("bowl-cosine", "identity"))
    assert evaluation.mode == "separable"
    gathered, rollout = evaluation(batch)
    assert rollout is None
    assert gathered.view(np.uint64).tolist() == expected.view(np.uint64).tolist()


class Reversed(BowlCosine):
    """Adds the same terms last dimension first: equal as real numbers, not as floats."""

    def cost(self, rollout):
        terms = self._term(rollout.controls - self.d)
        total = terms[..., -1].copy()
        for j in range(terms.shape[-1] - 2, -1, -1):
            total += terms[..., j]
        return total


class WrongShape(BowlCosine):
    def separable_terms(self):
        return super().separable_terms()[:, :-1]


def test_the_contract_kit_accepts_bowl_cosine_and_refuses_a_different_order():
    check_heuristic(BowlCosine, {"f": 6}, space=ControlSpace(6, 3))
    with pytest.raises(AssertionError, match="must agree to the bit"):
        check_heuristic(Reversed, {"f": 7.3, "d": "continuous"}, space=ControlSpace(6, 3))
    with pytest.raises(AssertionError, match=r"expected \(2, 9\)"):
        check_heuristic(WrongShape, space=ControlSpace(2, 3))


def _cell(evaluation="auto", heuristic="bowl-cosine", ndim=3, ndiv=4):
    return bowl_cell(
        ndim, ndiv, heuristic=heuristic, bounds=False, targets=(0.0, 0.05, 1.0), budget=30_000,
        evaluation=evaluation,
    )  # fmt: skip


SEARCHERS = [
    Component("rrhc"),
    Component("random", {"batch": 3}),
    Component("random", {"batch": 40}),
    Component("first-improvement"),
    Component("grid-refinement", {"batch": 7}),
    Component("grid-refinement", {"order": "shuffled", "batch": 100}),
    Component("annealing"),
]


@pytest.mark.parametrize("searcher", SEARCHERS, ids=lambda c: c.label)
@pytest.mark.parametrize(
    "evaluation, heuristic",
    [("auto", "bowl-cosine"), ("direct", "counting-bowl"), ("table", "counting-bowl")],
    ids=["separable", "direct", "table"],
)
def test_small_and_vector_paths_give_the_same_trial(
    fake_registry, monkeypatch, searcher, evaluation, heuristic
):
    spec = TrialSpec(_cell(evaluation, heuristic), searcher, 2, 9)
    results = []
    for small in (0, 10**9):  # every batch through numpy, then every batch row by row
        monkeypatch.setattr(loop_module, "SMALL_BATCH", small)
        tables = Tables(cache_dir=False) if evaluation == "table" else None
        result = run_trial(spec, fake_registry, tables=tables).to_json()
        result.pop("wall_s")
        results.append(result)
    assert results[0] == results[1]
    assert results[0]["cycles"] > 0 and results[0]["trace"]


@pytest.mark.parametrize("ndim", [3, 9])  # under and over numpy's 8-way pairwise blocks
def test_separable_and_direct_evaluation_give_the_same_trial(fake_registry, monkeypatch, ndim):
    spec = TrialSpec(_cell("auto", "bowl-cosine", ndim=ndim, ndiv=3), Component("rrhc"), 1, 4)
    results = []
    for terms in (BowlCosine.separable_terms, None):  # None: simulate and call cost()
        monkeypatch.setattr(BowlCosine, "separable_terms", terms)
        mode = build_parts(spec, fake_registry).evaluation.mode
        assert mode == ("separable" if terms else "direct")
        result = run_trial(spec, fake_registry).to_json()
        result.pop("wall_s")
        results.append(result)
    assert results[0] == results[1]
