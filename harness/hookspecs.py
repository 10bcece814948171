"""The hooks a hillbench plugin implements: one per plugin kind.

Design notes: docs/design-notes.md, `harness.hookspecs`.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

hookspec = pluggy.HookspecMarker("hillbench")
hookimpl = pluggy.HookimplMarker("hillbench")

Register = Callable[[str, Callable[..., object]], None]


@hookspec
def register_searchers(register: Register) -> None:
    """Register search algorithms.

    ``register(name, factory)``: ``factory(space, rng, **options)`` returns an object
    with ``ask() -> ndarray (batch, ndim) int64``, ``tell(batch, costs) -> None`` and
    ``pop_events() -> list[Event]`` (see ``harness.protocols.Searcher``).
    """


@hookspec
def register_heuristics(register: Register) -> None:
    """Register cost functions.

    ``register(name, factory)``: ``factory(space, rng, world, **options)`` returns an
    object with ``cost(rollout) -> ndarray (batch,) float64`` (see
    ``harness.protocols.Heuristic``). ``rng`` draws the trial's instance (Eq. 1's ``d``).
    """


@hookspec
def register_simulators(register: Register) -> None:
    """Register motion models.

    ``register(name, factory)``: ``factory(space, world, **options)`` returns an object
    with ``rollout(controls: ndarray (batch, ndim) float64) -> Rollout`` (see
    ``harness.protocols.Simulator``).
    """


@hookspec
def register_worlds(register: Register) -> None:
    """Register environments.

    ``register(name, factory)``: ``factory(rng, **options)`` returns the trial's world
    instance (see ``harness.protocols.World``); ``rng`` is the trial's world stream, so
    the same seed gives the same world.
    """
