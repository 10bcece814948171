"""The hooks a hillbench plugin implements: one per plugin kind.

Every hook receives a single argument, ``register``, a callable
``register(name: str, factory: Callable[..., object]) -> None``. Call it once for each
plugin object your module provides. Register factories (usually classes), never
instances: the harness builds a fresh object for every trial, so no state leaks
between trials. A name registered twice (by you or by another plugin) is an error
that names both plugins; names are never renamed silently.

Hooks are called once per plugin module, when the harness first builds its registry
(``harness.registry.load_registry``), in no guaranteed order between modules. They
return nothing.

Factory signatures (keyword-only options are the scenario's options; an option the
factory does not accept is an error listing the accepted ones):

- searcher:  ``factory(space: ControlSpace, rng: numpy.random.Generator, **options) -> Searcher``
- heuristic: ``factory(space: ControlSpace, rng: numpy.random.Generator, world, **options)
  -> Heuristic``
- simulator: ``factory(space: ControlSpace, world, **options) -> Simulator``
- world:     ``factory(rng: numpy.random.Generator, **options) -> World``

The first line of a factory's docstring is the one-line description that
``hillbench plugins`` prints.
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
