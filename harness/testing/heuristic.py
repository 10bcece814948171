"""The heuristic checks: costs per row, determinism, the optional exact answers and
separable terms against a full enumeration."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from harness.engine.evaluation import Evaluation
from harness.protocols import Rollout
from harness.registry.registry import (
    PluginError,
)
from harness.space import ControlSpace
from harness.testing.common import _call, _fail, _jsonable, _label, _space_label
from harness.testing.simulator import _as_space
from harness.testing.world import _check_scene_of

# --------------------------------------------------------------------------- heuristics


def _identity_rollout(space: ControlSpace, batch: np.ndarray) -> Rollout:
    return Rollout(controls=space.values(batch))


def _costs(h: Any, rollout: Rollout, n: int, where: str) -> np.ndarray:
    out = _call(where, f"cost() of {n} rollouts", h.cost, rollout)
    arr = np.asarray(out)
    if arr.shape != (n,):
        raise _fail(where, f"cost() returned shape {arr.shape} for a batch of {n}; expected ({n},)")
    if arr.dtype != np.float64:
        raise _fail(where, f"cost() returned dtype {arr.dtype}; expected float64")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise _fail(
            where, f"cost() returned {float(arr[bad])!r} for row {bad}; costs must be finite"
        )
    return arr


def check_heuristic(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    space: ControlSpace | dict | None = None,
    world: Any = None,
    simulator: Any = None,
    seed: int = 0,
    enumerate_limit: int = 4096,
) -> None:
    """Check a heuristic factory ``factory(space, rng, world, **options)``.

    ``simulator`` is a built simulator object whose rollouts the heuristic scores (default:
    the identity, controls only); ``world`` the world instance both receive.
    """
    options = dict(options or {})
    space = _as_space(space)
    label = _label("heuristic", name or getattr(factory, "__name__", repr(factory)), options)
    where = f"{label} on {_space_label(space)}"

    def rollout(batch: np.ndarray) -> Rollout:
        if simulator is None:
            return _identity_rollout(space, batch)
        return _call(
            where, "the paired simulator's rollout()", simulator.rollout, space.values(batch)
        )

    # three more instances from the same seed: an unseeded heuristic that draws from K
    # possible instances then slips through one time in K**3, not one in K
    h1, *same_seed = (
        _call(where, "the factory", factory, space, np.random.default_rng(seed), world, **options)
        for _ in range(4)
    )
    if not callable(getattr(h1, "cost", None)):
        raise _fail(where, "the heuristic has no cost(rollout) method")
    probe = space.sample(np.random.default_rng([seed, 99]), 16)
    _check_batches(h1, same_seed, rollout, probe, where)
    if callable(getattr(h1, "instance", None)):
        _jsonable(_call(where, "instance()", h1.instance), "instance()", where)
    if callable(getattr(h1, "separable_terms", None)):
        _check_separable(h1, space, rollout, probe, enumerate_limit, where)
    _check_exact(h1, space, rollout, enumerate_limit, where)
    _check_scene_of(h1, where, space.ndim)


def _check_batches(h1, same_seed: list, rollout, probe: np.ndarray, where: str) -> None:
    """Batches of 1, 3 and 16: the same costs twice, from every same-seed instance, and
    each row's cost alone."""
    for n in (1, 3, 16):
        batch = probe[:n]
        ro = rollout(batch)
        c1 = _costs(h1, ro, n, where)
        again = _costs(h1, rollout(batch), n, where)
        if not np.array_equal(c1, again):
            raise _fail(where, "cost() of the same rollouts differs between two calls")
        if any(not np.array_equal(c1, _costs(h, rollout(batch), n, where)) for h in same_seed):
            raise _fail(
                where,
                "not deterministic: two instances built with the same seed give different "
                "costs; draw the instance from the rng the factory receives",
            )
        if n > 1:
            for k in range(n):
                alone = _costs(h1, rollout(batch[k : k + 1]), 1, where)[0]
                if not math.isclose(alone, c1[k], rel_tol=1e-9, abs_tol=1e-12):
                    raise _fail(
                        where,
                        f"row {k} of a batch of {n} costs {c1[k]!r}, alone it costs {alone!r}; "
                        f"each rollout must be scored independently",
                    )


def _check_exact(h1, space: ControlSpace, rollout, enumerate_limit: int, where: str) -> None:
    """``global_minimum()`` and ``count_at_most()`` against the grid, when it is small enough
    to enumerate."""
    has_min = callable(getattr(h1, "global_minimum", None))
    has_count = callable(getattr(h1, "count_at_most", None))
    if (has_min or has_count) and space.n_config <= enumerate_limit:
        every = space.unflat(np.arange(space.n_config))
        costs = np.concatenate(
            [
                _costs(h1, rollout(every[i : i + 512]), len(every[i : i + 512]), where)
                for i in range(0, len(every), 512)
            ]
        )
        low = float(costs.min())
        if has_min:
            gm = _call(where, "global_minimum()", h1.global_minimum)
            if gm is not None and not math.isclose(float(gm), low, rel_tol=1e-9, abs_tol=1e-9):
                raise _fail(where, f"global_minimum() = {gm!r}, but the grid's minimum is {low!r}")
        if has_count:
            for t in (low, low + 1e-9, float(np.quantile(costs, 0.1)), float(np.median(costs))):
                k = _call(where, f"count_at_most({t!r})", h1.count_at_most, t)
                true = int(np.count_nonzero(costs <= t))
                if k is not None and int(k) != true:
                    raise _fail(
                        where,
                        f"count_at_most({t!r}) = {k!r}, but {true} configurations cost "
                        f"at most that",
                    )


def _check_separable(h, space, rollout, probe, enumerate_limit: int, where: str) -> None:
    """The harness's gather-and-add over ``separable_terms()`` equals ``cost`` to the bit
    (checked through :class:`harness.engine.evaluation.Evaluation` itself, not a copy of it)."""
    try:
        evaluation = Evaluation(space, h, None, ("heuristic", "simulator"))
    except PluginError as err:
        raise _fail(where, str(err)) from None
    batches = [probe]
    if space.n_config <= enumerate_limit:
        batches.append(space.unflat(np.arange(space.n_config)))
    for batch in batches:
        got, _ = evaluation(batch)
        cost = _costs(h, rollout(batch), len(batch), where)
        differs = got.view(np.uint64) != cost.view(np.uint64)
        if differs.any():
            k = int(np.flatnonzero(differs)[0])
            raise _fail(
                where,
                f"separable_terms() summed left to right gives {got[k]!r} for "
                f"{batch[k].tolist()}, cost() gives {cost[k]!r}; the costs must agree to "
                f"the bit: add the terms in cost() in dimension order, as the harness does",
            )
