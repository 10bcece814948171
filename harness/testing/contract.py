"""Which checks a registered plugin gets (:func:`run_contract`), with the parts it is paired
with, and a hypothesis strategy of small spaces."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from harness.registry.registry import (
    FAMILY_SUFFIX,
    KINDS,
    MEMBER_KEYWORD,
    PluginError,
    Registration,
    Registry,
    family_members,
)
from harness.space import ControlSpace
from harness.testing.common import (
    DEFAULT_CYCLES,
    LANDSCAPES,
    SMALL_SPACES,
    ContractIdentity,
    ContractLandscape,
    ContractSkipped,
    Landscape,
)
from harness.testing.heuristic import _identity_rollout, check_heuristic
from harness.testing.searcher import check_searcher
from harness.testing.simulator import _as_space, check_simulator
from harness.testing.world import check_world

# --------------------------------------------------------------------------- registrations


def contract_of(factory: Callable) -> dict[str, Any]:
    """The ``contract`` dict a plugin class declares (empty when it declares none)."""
    c = getattr(factory, "contract", None)
    return dict(c) if isinstance(c, dict) else {}


def _members(reg: Registration) -> list[Registration]:
    """The registrations to check: the name itself, or a family's sample members."""
    if not reg.is_family:
        return [reg]
    prefix = reg.name[: -len(FAMILY_SUFFIX)]
    try:
        wanted = contract_of(reg.factory).get("members")
        if wanted is None:
            members = family_members(reg)
            wanted = members[:1] if members else []
        else:
            family_members(reg)  # an optional dependency missing shows here
    except PluginError as err:
        if isinstance(err.__cause__, ImportError):
            raise ContractSkipped(str(err)) from err
        raise
    if not wanted:
        raise PluginError(
            f"{reg.kind} family {reg.name!r} names no member to check; "
            f"give its factory contract = {{'members': [...]}}"
        )
    return [dataclasses.replace(reg, name=f"{prefix}:{m}", member=m) for m in wanted]


def _bound(reg: Registration) -> Callable:
    if reg.member is None:
        return reg.factory
    return functools.partial(reg.factory, **{MEMBER_KEYWORD: reg.member})


def _component(value: Any) -> tuple[str, dict]:
    if isinstance(value, str):
        return value, {}
    value = dict(value)
    return value.pop("name"), value


def _pairings(reg: Registration, registry: Registry | None, contract: dict):
    """(world, simulator) pairs to try a heuristic or simulator with, best guess first."""
    worlds: list[tuple[str, dict] | None] = [None]
    sims: list[tuple[str, dict] | None] = [None]
    if "world" in contract:
        worlds = [_component(contract["world"])]
    elif registry is not None:
        worlds += [(n, {}) for n in registry.names("world")]
    if reg.kind == "heuristic":
        if "simulator" in contract:
            sims = [_component(contract["simulator"])]
        elif registry is not None:
            sims += [(n, {}) for n in registry.names("simulator")]
    for w in worlds:
        for s in sims:
            yield w, s


def _build_world(registry: Registry | None, comp: tuple[str, dict] | None, seed: int):
    if comp is None:
        return None
    name, opts = comp
    return registry.get("world", name).factory(np.random.default_rng(seed), **opts)


def run_contract(reg: Registration, registry: Registry | None = None) -> list[str]:
    """Run every check that applies to one registration; return the failures (empty: pass).

    ``registry`` supplies the worlds and simulators a heuristic or simulator is paired
    with. Raises :class:`ContractSkipped` when the plugin needs an optional dependency
    that is not installed.
    """
    failures: list[str] = []
    try:
        regs = _members(reg)
    except PluginError as err:
        return [str(err)]
    for r in regs:
        factory = _bound(r)
        contract = contract_of(r.factory)
        try:
            if r.kind == "searcher":
                cases = contract.get("cases") or [{"options": {}}]
                for case in cases:
                    try:
                        check_searcher(
                            factory,
                            case.get("options", {}),
                            name=r.name,
                            spaces=contract.get("spaces"),
                            cycles=int(contract.get("cycles", DEFAULT_CYCLES)),
                            exhaustive=case.get("exhaustive"),
                        )
                    except AssertionError as err:
                        failures.append(str(err))
            elif r.kind == "world":
                check_world(factory, contract.get("options", {}), name=r.name)
            else:
                failures.extend(_paired(r, factory, registry, contract))
        except ImportError as err:
            raise ContractSkipped(f"{r.kind} {r.name!r}: {err}") from err
        except AssertionError as err:
            failures.append(str(err))
    return failures


def _paired(
    reg: Registration, factory: Callable, registry: Registry | None, contract: dict
) -> list[str]:
    """Check a heuristic or simulator with the first world/simulator pairing that builds."""
    space = _as_space(contract.get("space"))
    options = contract.get("options", {})
    tried = []
    for world_c, sim_c in _pairings(reg, registry, contract):
        w_name = world_c[0] if world_c else None
        desc = f"world={w_name}, simulator={sim_c[0] if sim_c else 'identity'}"
        try:
            world = _build_world(registry, world_c, 0)
            sim = None
            if sim_c is not None:
                sim = registry.get("simulator", sim_c[0]).factory(space, world, **sim_c[1])
            if reg.kind == "heuristic":
                h = factory(space, np.random.default_rng(0), world, **options)
                ro = (
                    sim.rollout(space.values(space.sample(np.random.default_rng(0), 2)))
                    if sim
                    else _identity_rollout(space, space.sample(np.random.default_rng(0), 2))
                )
                h.cost(ro)
            else:
                s = factory(space, world, **options)
                s.rollout(space.values(space.sample(np.random.default_rng(0), 2)))
        except ImportError:
            raise
        except Exception as err:
            tried.append(f"{desc}: {type(err).__name__}: {err}")
            continue
        try:
            if reg.kind == "heuristic":
                check_heuristic(
                    factory, options, name=reg.name, space=space, world=world, simulator=sim
                )
            else:
                check_simulator(factory, options, name=reg.name, space=space, world=world)
        except AssertionError as err:
            return [f"{err} (paired with {desc})"]
        return []
    return [
        f"{reg.kind} {reg.name!r}: no pairing could build it and score a batch; tried "
        + "; ".join(tried)
    ]


def space_strategy(max_ndim: int = 4, max_ndiv: int = 3, max_configs: int = 4096):
    """A hypothesis strategy of small ``ControlSpace`` objects (needs ``hypothesis``)."""
    from hypothesis import strategies as st

    def ok(args: tuple[int, int]) -> bool:
        return (2 ** args[1] + 1) ** args[0] <= max_configs

    return (
        st.tuples(st.integers(1, max_ndim), st.integers(0, max_ndiv))
        .filter(ok)
        .map(lambda a: ControlSpace(a[0], a[1]))
    )


__all__ = [
    "KINDS",
    "LANDSCAPES",
    "SMALL_SPACES",
    "ContractIdentity",
    "ContractLandscape",
    "ContractSkipped",
    "Landscape",
    "check_heuristic",
    "check_searcher",
    "check_simulator",
    "check_world",
    "contract_of",
    "run_contract",
    "space_strategy",
]
