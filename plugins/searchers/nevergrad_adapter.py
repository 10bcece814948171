"""nevergrad's optimisers as hillbench searchers: the family ``nevergrad:<Optimizer>``."""

from __future__ import annotations

import warnings

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher, positive_int

INSTALL_HINT = "nevergrad is not installed; install it with: pip install 'hillbench[nevergrad]'"
_CHOICE_LIMIT = 4096  # values per dimension above which the categorical forms are refused


def _nevergrad():
    try:
        import nevergrad
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return nevergrad


class NevergradSearcher(SteppedSearcher):
    """nevergrad optimisers on the grid (nevergrad:<Optimizer>); every evaluation is a cycle.

    ``nevergrad:NGOpt``, ``nevergrad:TwoPointsDE``, ``nevergrad:DiscreteOnePlusOne``, ... name any
    optimiser in ``nevergrad.optimizers.registry`` (needs the extra:
    ``pip install 'hillbench[nevergrad]'``). The searcher asks the optimiser for
    ``batch`` candidates at a time (its ``num_workers``), maps them to grid indices, and
    tells it every cost; every candidate asked is evaluated and counted as a cycle,
    repeats included. nevergrad optimisers need a budget up front and many stop
    exploring when it is spent, so after ``budget`` evaluations the searcher restarts
    with a fresh optimiser (a ``restart`` event); the harness's own budget is separate
    and still decides when the trial ends.

    Options:
      budget: evaluations per optimiser run before a restart (default 10000). It is also
        the budget the optimiser is told, which NGOpt uses to choose its algorithm.
      batch: candidates per ask, the optimiser's ``num_workers`` (default 1).
      parametrization: how the grid is presented to nevergrad.
        "integer" (default): a continuous ``ng.p.Array`` bounded to [0, 2**ndiv] per
        dimension with ``set_integer_casting()``, so the optimiser works in a continuous
        box and each candidate is rounded to the nearest index (ordered: suits CMA, DE,
        NGOpt, ...).
        "transition": one ``ng.p.TransitionChoice`` per dimension (ordered discrete,
        suits the discrete (1+1) family); at most 4096 values per dimension.
        "choice": one ``ng.p.Choice`` per dimension (unordered categorical); at most
        4096 values per dimension.

    Seeds: the parametrization's random state is drawn from the searcher's generator at
    every (re)start, so a seed gives the same candidates.
    """

    def __init__(
        self,
        space,
        rng,
        *,
        member: str,
        budget: int = 10_000,
        batch: int = 1,
        parametrization: str = "integer",
    ) -> None:
        super().__init__(space, rng)
        ng = _nevergrad()
        if member not in ng.optimizers.registry:
            raise ValueError(f"nevergrad has no optimiser {member!r}")
        if parametrization not in ("integer", "transition", "choice"):
            raise ValueError(
                f"parametrization must be 'integer', 'transition' or 'choice', "
                f"got {parametrization!r}"
            )
        if parametrization != "integer" and space.n_per_dim > _CHOICE_LIMIT:
            raise ValueError(
                f"parametrization {parametrization!r} needs at most {_CHOICE_LIMIT} values per "
                f"dimension, this space has {space.n_per_dim}; use 'integer'"
            )
        self.member = member
        self.budget = positive_int("budget", budget)
        self.batch = positive_int("batch", batch)
        self.parametrization = parametrization
        self._ng = ng
        self._optimizer_class = ng.optimizers.registry[member]

    @classmethod
    def members(cls) -> list[str]:
        """Every optimiser name nevergrad registers (the family's members)."""
        return sorted(_nevergrad().optimizers.registry)

    def _param(self):
        p, ndim, top = self._ng.p, self.space.ndim, self.space.max_index
        if self.parametrization == "integer":
            return p.Array(shape=(ndim,), lower=0, upper=top).set_integer_casting()
        kind = p.TransitionChoice if self.parametrization == "transition" else p.Choice
        return p.Tuple(*(kind(list(range(top + 1))) for _ in range(ndim)))

    def _index(self, value) -> np.ndarray:
        idx = np.rint(np.asarray(value, dtype=float)).astype(np.int64).reshape(-1)
        return np.clip(idx, 0, self.space.max_index)

    def search(self) -> Search:
        while True:
            param = self._param()
            param.random_state = np.random.RandomState(int(self.rng.integers(2**32)))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                opt = self._optimizer_class(
                    parametrization=param, budget=self.budget, num_workers=self.batch
                )
            used, best, best_x = 0, np.inf, None
            while used < self.budget:
                n = min(self.batch, self.budget - used)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cands = [opt.ask() for _ in range(n)]
                batch = np.stack([self._index(c.value) for c in cands])
                if used == 0:
                    self.emit("restart", at=batch[0].tolist())
                costs = yield batch
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    for cand, cost in zip(cands, costs.tolist(), strict=True):
                        opt.tell(cand, cost)
                used += n
                k = int(np.argmin(costs))
                if costs[k] < best:
                    if best_x is not None:
                        self.moved(best_x, batch[k], costs[k])
                    best, best_x = float(costs[k]), batch[k].copy()
            # this optimiser's budget is spent: restart with a fresh one


#: members the contract kit checks (all of nevergrad's ~540 would take far too long)
NevergradSearcher.contract = {
    "members": ["NGOpt", "DiscreteOnePlusOne", "TwoPointsDE"],
    "cycles": 40,
    "spaces": [{"ndim": 2, "ndiv": 0}, {"ndim": 2, "ndiv": 2}, {"ndim": 3, "ndiv": 1}],
}


@hookimpl
def register_searchers(register):
    register("nevergrad:*", NevergradSearcher)
