"""The closed-loop world cache is keyed by what made the world: its plugin's code (the
fingerprint trial identities use), its options and the trial's world seed."""

from __future__ import annotations

import dataclasses

from helpers import robot_cell

from harness.engine import drive as closed_loop
from harness.registry.registry import load_registry
from harness.specs import Component, TrialSpec


def drive_spec(trial: int = 0, **world) -> TrialSpec:
    options = {"preset": "wide", "length": 3.5, "resolution": 0.002, **world}
    cell = robot_cell(
        world=options, suite="w", scenario="drive",
        closed_loop={"cycles_per_step": 5, "max_steps": 2},
    )  # fmt: skip
    return TrialSpec(cell, Component("random"), trial, 3)


def world_of(spec, registry):
    return closed_loop._world(spec, registry, spec.rngs()[0])


def test_the_same_world_is_built_once_per_process(registry):
    closed_loop._WORLDS.clear()
    spec = drive_spec()
    other_searcher = dataclasses.replace(spec, searcher=Component("rrhc"))
    assert world_of(spec, registry) is world_of(other_searcher, registry)
    assert len(closed_loop._WORLDS) == 1


def test_a_change_to_the_world_code_options_or_seed_builds_a_new_world(registry, monkeypatch):
    closed_loop._WORLDS.clear()
    spec = drive_spec()
    first = world_of(spec, registry)
    assert world_of(drive_spec(preset="thin"), registry) is not first  # options
    assert world_of(drive_spec(trial=1), registry) is not first  # the world seed
    # what does not make the world leaves its key alone: the searcher, the budget per step
    other = TrialSpec(spec.cell, Component("rrhc"), spec.trial, spec.suite_seed)
    assert closed_loop.world_key(other, registry) == closed_loop.world_key(spec, registry)
    budget = dict(spec.cell.closed_loop, cycles_per_step=999)
    richer = dataclasses.replace(spec, cell=dataclasses.replace(spec.cell, closed_loop=budget))
    assert richer.cell != spec.cell
    assert closed_loop.world_key(richer, registry) == closed_loop.world_key(spec, registry)

    code = registry.fingerprint

    def edited(kind, name):  # the world plugin's source edited; every version the same
        return "edited" if kind == "world" else code(kind, name)

    monkeypatch.setattr(registry, "fingerprint", edited)
    assert registry.versions() == load_registry().versions()
    assert world_of(spec, registry) is not first


def test_the_cache_holds_a_few_worlds(registry):
    closed_loop._WORLDS.clear()
    for trial in range(closed_loop._WORLD_CACHE_SIZE + 2):
        world_of(drive_spec(trial=trial), registry)
    assert len(closed_loop._WORLDS) == closed_loop._WORLD_CACHE_SIZE
