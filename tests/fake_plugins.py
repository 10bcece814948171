"""Plugins for the harness's own tests (loaded with ``load_registry(["fake_plugins"])``)."""

from __future__ import annotations

import numpy as np

from harness import BaseSearcher, hookimpl
from plugins.heuristics.bowl_cosine import BowlCosine

#: every configuration the counting heuristic evaluated, in order, per instance id
EVALUATED: dict[int, list[np.ndarray]] = {}


class CountingBowl(BowlCosine):
    """Eq. 1 that logs every row it scores (for cycle-count tests): no separable terms, so
    every batch goes through ``cost``."""

    separable_terms = None

    def __init__(self, space, rng, world=None, **options):
        super().__init__(space, rng, world, **options)
        EVALUATED[id(self)] = self.log = []

    def cost(self, rollout):
        self.log.append(np.array(rollout.controls))
        return super().cost(rollout)


class WrongShape:
    """Returns one cost too few."""

    def __init__(self, space, rng, world=None):
        pass

    def cost(self, rollout):
        return np.zeros(len(rollout) - 1)


class Scripted(BaseSearcher):
    """Asks the batches given in ``script`` (lists of index rows), then is exhausted."""

    def __init__(self, space, rng, *, script=()):
        super().__init__(space, rng)
        self.script = [np.array(b, dtype=np.int64) for b in script]
        self.told = []

    def ask(self):
        return self.script.pop(0) if self.script else self.empty()

    def tell(self, batch, costs):
        self.told.append((batch, costs))


class Explodes(BaseSearcher):
    """Raises on its first tell."""

    def ask(self):
        return self.space.sample(self.rng, 4)

    def tell(self, batch, costs):
        raise RuntimeError("boom")


class Misbehaves(BaseSearcher):
    """Asks whatever ``batch`` says (a list, floats, out-of-bounds rows), to test the checks."""

    def __init__(self, space, rng, *, batch=None, as_list=False, dtype="int64"):
        super().__init__(space, rng)
        self.batch = batch
        self.as_list = as_list
        self.dtype = dtype

    def ask(self):
        return self.batch if self.as_list else np.array(self.batch, dtype=self.dtype)

    def tell(self, batch, costs):
        pass


class MinusInfinity:
    """Costs -inf for every configuration."""

    def __init__(self, space, rng, world=None):
        pass

    def cost(self, rollout):
        return np.full(len(rollout), -np.inf)


@hookimpl
def register_heuristics(register):
    register("counting-bowl", CountingBowl)
    register("wrong-shape", WrongShape)
    register("minus-infinity", MinusInfinity)


@hookimpl
def register_searchers(register):
    register("scripted", Scripted)
    register("explodes", Explodes)
    register("misbehaves", Misbehaves)
