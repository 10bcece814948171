"""The trial loop: the harness owns the cycles, the budget, the targets and the trace.

One round: ``ask`` a batch, check it (an integer array inside the space), cost it
(:mod:`harness.engine.evaluation`), note the targets it reached and the best-so-far trace, count its
distinct configurations (:mod:`harness.engine.distinct`), then ``tell``. The check, the flat codes
and (from a table or separable terms) the costs are one compiled pass; the rest of a round
is vector operations over the batch, or, for batches of at most :data:`SMALL_BATCH` rows, the
same steps on Python lists, which give the same numbers (tested) without numpy's fixed cost
per call.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harness.engine.distinct import DistinctCounter
from harness.engine.evaluation import Evaluation, OutsideSpace
from harness.protocols import Event, Rollout
from harness.registry.registry import PluginError, Registry, build, plugin_call, plugin_error
from harness.results import TargetResult, TrialResult
from harness.space import ControlSpace

#: Batches of at most this many rows are accounted for on Python lists: below it, numpy's
#: fixed cost per call (about 1 us, several calls per round) outweighs the arithmetic.
SMALL_BATCH = 16
_SEARCHER_CALLS = ("lookahead", "ask", "tell", "pop_events")

#: ``evaluate(batch) -> (costs, rollout or None)``: None when costs came without simulating
Evaluate = Callable[[np.ndarray], tuple[np.ndarray, Rollout | None]]
#: ``simulate(batch) -> Rollout``: the simulator's prediction for a batch of index rows
Simulate = Callable[[np.ndarray], Rollout]


class TrialListener:
    """What a recorder implements; every method is optional. Called only when attached."""

    def start(self, context: dict[str, Any]) -> None: ...

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None: ...

    def events(self, cycle: int, events: list[Event]) -> None: ...

    def target(self, label: str, cycle: int, cost: float) -> None: ...

    def end(self, result: TrialResult) -> None: ...


def build_models(cell, registry: Registry, space: ControlSpace, world, heuristic_rng):
    """The cell's heuristic (its instance drawn from ``heuristic_rng``) and simulator, for the
    world given: what a trial and a closed-loop drive both build."""
    heuristic = build(
        registry.get("heuristic", cell.heuristic.name),
        space,
        heuristic_rng,
        world,
        **cell.heuristic.options,
    )
    simulator = build(
        registry.get("simulator", cell.simulator.name), space, world, **cell.simulator.options
    )
    return heuristic, simulator


class SearchLoop:
    """The rounds of one search: ask, check, cost, account, tell, until the budget is spent,
    the searcher is exhausted or (``stop_on_targets``) every target is reached.

    A trial is one search (:func:`run_trial`); a closed-loop drive runs one per control step
    (``harness.engine.drive``), its recorder's cycles shifted by ``offset``. After :meth:`run`:
    ``cycles``, ``best`` and ``best_row`` (the first configuration that cost ``best``),
    ``trace``, ``targets[i].cycles``, ``exhausted`` and ``seen.count()`` (distinct).
    """

    def __init__(
        self,
        space: ControlSpace,
        searcher: Any,
        evaluation: Evaluation,
        targets: list[TargetResult],
        budget: int,
        *,
        stop_on_targets: bool,
        names: tuple[str, str],
        listener: Any = None,
        offset: int = 0,
    ) -> None:
        self.space = space
        self.searcher = searcher
        self.evaluation = evaluation
        self.listener = listener
        self.offset = offset
        self._on_target = getattr(listener, "target", None)
        self.s_name, self.h_name = names
        # what the guard says of each searcher call, made once (a round calls three)
        self._calls = {m: f"searcher {self.s_name!r} {m}()" for m in _SEARCHER_CALLS}
        self.budget = int(budget)
        self.stop_on_targets = stop_on_targets
        self.targets = targets
        # the loosest target first: a batch that misses it misses every other
        self.pending = sorted(
            range(len(targets)), key=lambda i: -(targets[i].value + targets[i].tol)
        )
        self.thresholds = [t.value + t.tol for t in targets]
        self.best = np.inf
        self.best_row: np.ndarray | None = None
        self.trace: list[tuple[int, float]] = []
        self.cycles = 0
        self.exhausted = False
        self.seen = DistinctCounter(space)
        self.top = space.max_index
        self.ndim = space.ndim

    # ---- the rounds

    def run(self) -> None:
        self._offer_lookahead()
        while self.cycles < self.budget:
            batch = self._ask()
            if batch is None:
                self.exhausted = True
                return
            n = min(len(batch), self.budget - self.cycles)
            if n <= SMALL_BATCH:
                costs, done = self._take_small(batch[:n] if n < len(batch) else batch)
            else:
                costs, done = self._take(batch[:n] if n < len(batch) else batch)
            if done or self.cycles >= self.budget:  # nothing more will be asked: no tell
                return
            self._tell(batch, costs)

    def _offer_lookahead(self) -> None:
        """Hand a searcher that takes ``lookahead(oracle, budget)`` the costs as data, once,
        before its first ask: only when they come without simulating and nothing listens (a
        recorder gets every round as the searcher steps it). Its batches are then checked,
        costed and counted as any other."""
        look = getattr(self.searcher, "lookahead", None)
        if self.listener is not None or not callable(look):
            return
        oracle = self.evaluation.oracle()
        if oracle is None:
            return
        plugin_call(self._calls["lookahead"], look, oracle, self.budget, kind="searcher")

    def _ask(self) -> np.ndarray | None:
        """The searcher's next batch as int64 ``(n, ndim)``, or None when it is exhausted."""
        try:
            batch = self.searcher.ask()
        except PluginError:
            raise
        except Exception as err:
            raise plugin_error(self._calls["ask"], err, "searcher") from err
        if self.listener is not None:  # unrecorded trials drain once per round, after tell
            self._events()
        if not isinstance(batch, np.ndarray) or batch.dtype.kind not in "iu" or batch.ndim != 2:
            raise PluginError(
                f"searcher {self.s_name!r} asked {_describe_batch(batch)}; "
                f"expected an integer ndarray of shape (n, {self.ndim})"
            )
        if len(batch) == 0:
            return None
        if batch.shape[1] != self.ndim:
            raise PluginError(
                f"searcher {self.s_name!r} asked a batch of shape {batch.shape}; "
                f"expected (n, {self.ndim})"
            )
        return batch if batch.dtype == np.int64 else batch.astype(np.int64)

    def _tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        try:
            self.searcher.tell(batch, costs)
        except PluginError:
            raise
        except Exception as err:
            raise plugin_error(self._calls["tell"], err, "searcher") from err
        self._events()

    def _events(self) -> None:
        try:
            events = self.searcher.pop_events()
        except PluginError:
            raise
        except Exception as err:
            raise plugin_error(self._calls["pop_events"], err, "searcher") from err
        if events and self.listener is not None:
            self.listener.events(self.offset + self.cycles, events)

    def _outside(self, row: list[int]) -> PluginError:
        return PluginError(
            f"searcher {self.s_name!r} asked {row}, outside the space "
            f"(indices 0..{self.top} in each of {self.ndim} dimensions)"
        )

    def _wrong_count(self, got: int, n: int) -> PluginError:
        return PluginError(
            f"heuristic {self.h_name!r} returned {got} costs for a batch of {n} candidates"
        )

    def _bad_cost(self, value) -> PluginError:
        return PluginError(f"heuristic {self.h_name!r} returned {value} among its costs")

    # ---- one batch

    def _prepare(self, batch: np.ndarray):
        """Bounds, flat codes and costs of a batch (one compiled pass, or the simulator)."""
        try:
            codes, costs, rollout = self.evaluation.checked(batch)
        except OutsideSpace as err:
            raise self._outside(batch[err.row].tolist()) from None
        if costs.shape != (len(batch),):
            raise self._wrong_count(costs.size, len(batch))
        return codes, costs, rollout

    def _take(self, batch: np.ndarray) -> tuple[np.ndarray, bool]:
        """Cost one batch and account for it; returns its costs and whether the trial is done."""
        n = len(batch)
        codes, costs, rollout = self._prepare(batch)
        bmin = costs.min()
        if not -np.inf < bmin:  # NaN or -inf: no target could be judged honestly
            raise self._bad_cost(bmin)
        used, done = n, False
        if self.pending and bmin <= self.thresholds[self.pending[0]]:
            used, done = self._reached(lambda t: int(np.argmax(costs <= t)), bmin, costs, n)
        if bmin < self.best:
            run = np.minimum(np.minimum.accumulate(costs[:used]), self.best)
            prev = np.concatenate(([self.best], run[:-1]))
            start = self.cycles + 1
            better = np.flatnonzero(run < prev)
            self.trace.extend((start + k, float(run[k])) for k in better.tolist())
            if len(better):
                self.best_row = batch[better[-1]].copy()
            self.best = min(self.best, float(run[-1]))
        if used < n:
            batch = batch[:used]
            codes = None if codes is None else codes[:used]
        self.seen.add(batch if codes is None else codes)
        if self.listener is not None:
            self.listener.batch(self.offset + self.cycles, batch, costs[:used], rollout)
        self.cycles += used
        return costs, done

    def _reached(self, first_at, bmin: float, costs, n: int) -> tuple[int, bool]:
        """Mark the targets this batch reached (``first_at(threshold)`` is the index of the
        first cost meeting it); returns the cycles of the batch used and whether it is done."""
        while self.pending and bmin <= self.thresholds[self.pending[0]]:
            i = self.pending.pop(0)
            first = first_at(self.thresholds[i])
            target = self.targets[i]
            target.cycles = self.cycles + first + 1
            if self._on_target is not None:
                self._on_target(target.label, self.offset + target.cycles, float(costs[first]))
        if self.stop_on_targets and not self.pending:
            return max(t.cycles for t in self.targets) - self.cycles, True
        return n, False

    # ---- one small batch: the same steps on Python lists (the same numbers)

    def _take_small(self, batch: np.ndarray) -> tuple[np.ndarray, bool]:
        n = len(batch)
        codes, costs_array, rollout = self._prepare(batch)
        costs = costs_array.tolist()
        for c in costs:
            if not -np.inf < c:
                raise self._bad_cost(c)
        bmin = min(costs)
        used, done = n, False
        if self.pending and bmin <= self.thresholds[self.pending[0]]:
            used, done = self._reached(
                lambda t: next(k for k, c in enumerate(costs) if c <= t), bmin, costs, n
            )
        best = self.best
        if bmin < best:
            start = self.cycles + 1
            row = -1
            for k in range(used):
                if costs[k] < best:
                    best, row = costs[k], k
                    self.trace.append((start + k, best))
            if row >= 0:
                self.best_row = batch[row].copy()
            self.best = best
        if used < n:
            batch = batch[:used]
            codes = None if codes is None else codes[:used]
        if codes is None:
            self.seen.add(batch)
        else:  # as ints: a million tiny arrays would cost more than their codes
            self.seen.add_codes(codes.tolist())
        if self.listener is not None:
            self.listener.batch(self.offset + self.cycles, batch, costs_array[:used], rollout)
        self.cycles += used
        return costs_array, done


def _describe_batch(batch) -> str:
    if isinstance(batch, np.ndarray):
        return f"an array of dtype {batch.dtype} and shape {batch.shape}"
    return f"a {type(batch).__name__}"
