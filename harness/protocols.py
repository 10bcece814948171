"""What a plugin object must provide: the searcher, heuristic, simulator and world protocols."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from harness.bounds import MAX_BATCH

#: Event kinds the recorder knows how to draw. Plugins may emit others; they show in the log.
EVENT_KINDS = ("restart", "sweep", "move", "level", "exhausted")


class Event(NamedTuple):
    """Something a searcher wants shown: a restart, a neighbour sweep, a move, a level.

    ``data`` holds small, JSON-able values, e.g. ``{"at": [3, 1, 4]}`` for a restart,
    ``{"src": [..], "dst": [..]}`` for a move, ``{"src": [..], "n": 6}`` for a sweep
    (the neighbours are the next ``n`` candidates asked), ``{"level": 3, "n": 98}``.
    The harness stamps each event with the cycle count at which it was collected.
    """

    kind: str
    data: dict[str, Any]


@dataclass
class Rollout:
    """A simulator's prediction for a batch of controls.

    ``controls`` is always present, shape ``(batch, ndim)``. Simulators that move a
    vehicle fill ``positions`` ``(batch, n_points, 2)``, ``headings`` ``(batch, n_points)``
    and ``travel`` ``(n_points,)`` or ``(batch, n_points)``, the distance travelled at each
    point. ``extras`` carries anything else a heuristic or the recorder may use.
    """

    controls: np.ndarray
    positions: np.ndarray | None = None
    headings: np.ndarray | None = None
    travel: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.controls)


@runtime_checkable
class Searcher(Protocol):
    """A search algorithm, driven by the harness through batched ask/tell.

    ``ask()`` returns the next batch of configurations to evaluate, an int64 array of
    shape ``(batch, ndim)`` inside the space; an empty batch (shape ``(0, ndim)``) means
    the searcher is exhausted. The harness evaluates the batch and calls
    ``tell(batch, costs)`` with the same batch and a float64 array ``(batch,)`` before the
    next ``ask()``. The harness may stop at any point (target reached, budget spent) and
    then calls nothing more. ``pop_events()`` returns and clears the events emitted since
    the last call; the harness calls it after every ``ask`` and every ``tell``.

    Optional warm start (closed-loop drives, harness/engine/drive.py): ``warm(plan)`` is called
    before the first ``ask`` of every control step but the first, with the previous step's
    best configuration shifted by the segments the robot executed (int64 ``(ndim,)``; the
    freed last entries repeat the old last one). A searcher may start from it or ignore it.

    Optional lookahead (harness/engine/trial.py's ``SearchLoop``): ``lookahead(oracle, budget)`` is
    called once before the first ``ask`` (after ``warm``) when the costs come without
    simulating (a table or separable terms) and nothing records the trial. ``oracle`` is a
    ``harness.engine.evaluation.CostOracle`` (the cost of any configuration, as the trial loop
    computes it, to the bit) and ``budget`` the most cycles the trial counts. A searcher may
    then return many rounds' proposals per ``ask``; they must be exactly the rows, in the
    same order, that stepping through ask/tell would propose (``harness.testing.
    check_lookahead``). The harness checks, costs and counts them as any batch.

    Optional exact run lengths (:class:`ExactRun`): a searcher whose first proposal of any
    configuration of a set is known without proposing anything (grid refinement's fixed
    order; random search's geometric first hit) offers ``exact_visits(marked, stop_rows,
    budget) -> ExactRun``. A scenario asks for it with ``run_length`` (docs/plugins.md).
    """

    def ask(self) -> np.ndarray: ...

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None: ...

    def pop_events(self) -> list[Event]: ...


@runtime_checkable
class Heuristic(Protocol):
    """A cost function on rollouts; lower is better.

    ``cost(rollout)`` returns a float64 array with one finite cost per rollout row.
    Optional methods the harness uses when present:

    - ``global_minimum() -> float | None``: the landscape's minimum over the grid, if known
      without search (Eq. 1 knows it analytically).
    - ``count_at_most(threshold: float) -> int | None``: how many configurations cost at
      most ``threshold`` (the ties ``K``), if it can be counted without a full table.
    - ``instance() -> dict``: the trial's drawn instance (Eq. 1: ``d`` as indices), JSON-able.
    - ``scene() -> harness.scene.Scene``: what a recording draws for it (Eq. 1: its landscape).
    - ``separable_terms() -> ndarray (ndim, 2**ndiv + 1)``: for a cost that depends only on
      the controls and is a sum of per-dimension terms, the term of every grid value along
      every dimension. The harness then costs batches by gathering terms and adding them
      left to right (dimension 0 first) without simulating, so ``cost`` must add them in
      that order too: the two agree to the bit (the contract kit checks it).
    """

    def cost(self, rollout: Rollout) -> np.ndarray: ...


@runtime_checkable
class Simulator(Protocol):
    """Predicts the motion for a batch of physical controls ``(batch, ndim)``.

    Optional: ``scene() -> harness.scene.Scene``, what a recording draws for it (a start pose).

    Closed-loop drives (harness/engine/drive.py) also need ``start``, the pose every rollout
    begins from (a tuple of floats the harness stores but never reads inside), and
    ``advance(control, segments) -> Rollout``: drive the first ``segments`` entries of one
    physical control ``(ndim,)`` from ``start``, make the pose reached the new ``start``, and
    return the driven path as a one-row Rollout with ``positions``.
    """

    def rollout(self, controls: np.ndarray) -> Rollout: ...


class World(Protocol):
    """One environment instance. Any object; ``describe() -> dict`` is used when present, and
    ``scene() -> harness.scene.Scene`` draws it in recordings, trials' and drives' alike
    (walls, ground, frame).

    Closed-loop drives also need ``end`` (the finish line, metres along the course from the
    start), ``progress(points) -> ndarray`` (metres along the course of each point ``(..., 2)``)
    and ``distance(points) -> ndarray`` (clearance to the nearest wall, 0 inside one).
    Optional: ``centreline``, the course as points ``(n, 2)`` from the start; a drive recording
    marks the finish at its first point ``end`` along the course (no marker without it).
    """


@dataclass
class ExactRun:
    """A search's run, computed instead of simulated: what ``exact_visits`` returns.

    ``exact_visits(marked, stop_rows, budget)`` receives ``marked``, int64 ``(K, ndim)``: the
    configurations that meet the loosest target, cheapest first (target ``i`` is met by
    ``marked[:K_i]``), and returns when the search would propose them:

    - ``cycles``, ``rows``: int64 arrays, ``cycles`` increasing (1-based, counted as the
      harness counts: every proposal, repeats included) and ``rows[j]`` the row of
      ``marked`` proposed at ``cycles[j]``. It must hold every first proposal of a row up to
      the end; repeats may be left out. It ends at the first proposal of a row below
      ``stop_rows`` (the tightest target: the trial is done), or earlier.
    - ``end``: the last cycle the search runs: that proposal's cycle, else ``budget``, or
      the cycle at which the searcher is exhausted if that comes first.
    - ``distinct``: the distinct configurations proposed in cycles ``1..end``; when they are
      random (random search with replacement), their expectation given ``end``, said so in
      the searcher's docs.
    - ``exhausted``: whether the searcher had nothing left to propose at ``end``.
    - ``law``: ``"trial"`` when the run equals the simulated one trial by trial (a fixed
      order), ``"distribution"`` when it equals it only in distribution (its random numbers
      are drawn differently). The contract kit checks each against simulation.
    """

    cycles: np.ndarray
    rows: np.ndarray
    end: int
    distinct: int
    exhausted: bool
    law: str = "trial"


class BaseSearcher:
    """Convenience base: keeps the space, the rng and the pending events.

    ``option_bounds`` (:mod:`harness.bounds`): a ``batch`` option above
    :data:`~harness.bounds.MAX_BATCH` is refused at validation; override to declare others.
    """

    option_bounds: dict[str, int] = {"batch": MAX_BATCH}

    def __init__(self, space, rng: np.random.Generator) -> None:
        self.space = space
        self.rng = rng
        self._events: list[Event] = []

    def emit(self, kind: str, **data: Any) -> None:
        self._events.append(Event(kind, data))

    def pop_events(self) -> list[Event]:
        events, self._events = self._events, []
        return events

    def empty(self) -> np.ndarray:
        return np.empty((0, self.space.ndim), dtype=np.int64)
