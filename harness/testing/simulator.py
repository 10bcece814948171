"""The simulator checks: rollout shapes and finiteness, independent rows, determinism, and
``advance`` for closed loops."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from harness.protocols import Rollout
from harness.space import ControlSpace
from harness.testing.common import _call, _fail, _label, _space_label
from harness.testing.world import _check_scene_of


def _as_space(space: ControlSpace | dict | None) -> ControlSpace:
    if space is None:
        return ControlSpace(3, 2)
    return space if isinstance(space, ControlSpace) else ControlSpace(**space)


# --------------------------------------------------------------------------- simulators


def _rollout_arrays(ro: Any, n: int, ndim: int, where: str) -> dict[str, np.ndarray]:
    if not isinstance(ro, Rollout):
        raise _fail(where, f"rollout() returned {type(ro).__name__}; expected harness.Rollout")
    out = {}
    controls = np.asarray(ro.controls)
    if controls.shape != (n, ndim):
        raise _fail(where, f"Rollout.controls has shape {controls.shape}; expected ({n}, {ndim})")
    out["controls"] = controls
    if ro.positions is not None:
        pos = np.asarray(ro.positions)
        if pos.ndim != 3 or pos.shape[0] != n or pos.shape[2] != 2:
            raise _fail(
                where, f"Rollout.positions has shape {pos.shape}; expected ({n}, points, 2)"
            )
        out["positions"] = pos
    points = out["positions"].shape[1] if "positions" in out else None
    if ro.headings is not None:
        hd = np.asarray(ro.headings)
        if hd.ndim != 2 or hd.shape[0] != n or (points is not None and hd.shape[1] != points):
            raise _fail(
                where,
                f"Rollout.headings has shape {hd.shape}; expected ({n}, {points or 'points'})",
            )
        out["headings"] = hd
    if ro.travel is not None:
        tr = np.asarray(ro.travel)
        ok = tr.ndim == 1 or (tr.ndim == 2 and tr.shape[0] == n)
        if ok and points is not None:
            ok = tr.shape[-1] == points
        if not ok:
            raise _fail(
                where, f"Rollout.travel has shape {tr.shape}; expected (points,) or ({n}, points)"
            )
        out["travel"] = tr
    for key, arr in out.items():
        if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            raise _fail(where, f"Rollout.{key} holds non-finite values")
    return out


def check_simulator(
    factory: Callable,
    options: dict | None = None,
    *,
    name: str | None = None,
    space: ControlSpace | dict | None = None,
    world: Any = None,
) -> None:
    """Check a simulator factory ``factory(space, world, **options)``."""
    options = dict(options or {})
    space = _as_space(space)
    label = _label("simulator", name or getattr(factory, "__name__", repr(factory)), options)
    where = f"{label} on {_space_label(space)}"
    s1 = _call(where, "the factory", factory, space, world, **options)
    s2 = _call(where, "the factory", factory, space, world, **options)
    if not callable(getattr(s1, "rollout", None)):
        raise _fail(where, "the simulator has no rollout(controls) method")
    batch = space.sample(np.random.default_rng(7), 6)
    controls = space.values(batch)
    for n in (1, 6):
        a = _rollout_arrays(
            _call(where, "rollout()", s1.rollout, controls[:n].copy()), n, space.ndim, where
        )
        b = _rollout_arrays(
            _call(where, "rollout()", s2.rollout, controls[:n].copy()), n, space.ndim, where
        )
        for key in a:
            if not np.array_equal(a[key], b[key]):
                raise _fail(
                    where, f"not deterministic: Rollout.{key} differs for the same controls"
                )
    full = _rollout_arrays(
        _call(where, "rollout()", s1.rollout, controls.copy()), 6, space.ndim, where
    )
    for k in range(6):
        one = _rollout_arrays(
            _call(where, "rollout()", s1.rollout, controls[k : k + 1].copy()), 1, space.ndim, where
        )
        for key in ("controls", "positions", "headings"):
            if key in full and not np.allclose(full[key][k], one[key][0], rtol=1e-9, atol=1e-12):
                raise _fail(
                    where,
                    f"Rollout.{key} of row {k} differs between a batch of 6 and alone; rows "
                    f"must be simulated independently",
                )
    _check_scene_of(s1, where)
    if callable(getattr(s1, "advance", None)) and hasattr(s1, "start"):
        _check_advance(factory, options, space, world, where)


def _advance_path(sim, control: np.ndarray, segments: int, where: str) -> np.ndarray:
    """The path ``advance(control, segments)`` drove, checked: a finite one-row Rollout."""
    got = _call(where, f"advance(control, {segments})", sim.advance, control.copy(), segments)
    positions = getattr(got, "positions", None)
    pts = None if positions is None else np.asarray(positions, dtype=np.float64)
    if pts is None or pts.ndim != 3 or pts.shape[0] != 1 or pts.shape[2] != 2 or not len(pts[0]):
        shape = type(got).__name__ if pts is None else f"positions of shape {pts.shape}"
        raise _fail(
            where,
            f"advance(control, {segments}) returned {shape}; expected a one-row Rollout "
            f"with positions (1, points, 2)",
        )
    if not np.isfinite(pts).all():
        raise _fail(where, f"advance(control, {segments}) returned non-finite positions")
    return pts[0]


def _check_advance(factory: Callable, options: dict, space: ControlSpace, world, where: str):
    """A closed-loop simulator's ``advance(control, segments)``: a one-row Rollout with
    positions, the same for the same control from the same start, consistent with
    ``rollout()`` (all segments end where the rollout ends; one segment ends on its path),
    and the pose reached is the next ``start`` (the next rollout begins there)."""
    control = space.values(space.sample(np.random.default_rng(11), 1))[0]

    def fresh():
        return _call(where, "the factory", factory, space, world, **options)

    a, b = fresh(), fresh()
    planned = _rollout_arrays(
        _call(where, "rollout()", a.rollout, control[None].copy()), 1, space.ndim, where
    )
    if "positions" not in planned:
        raise _fail(where, "advance() needs rollout() to fill positions (the planned paths)")
    plan = planned["positions"][0]
    whole_a = _advance_path(a, control, space.ndim, where)
    whole_b = _advance_path(b, control, space.ndim, where)
    if not np.array_equal(whole_a, whole_b) or list(a.start) != list(b.start):
        raise _fail(
            where,
            "not deterministic: advance() of the same control from the same "
            "start drove different paths or reached different poses",
        )
    scale = max(1e-9, float(np.ptp(plan, axis=0).max()))
    for label, got, want in (("first", whole_a[0], plan[0]), ("last", whole_a[-1], plan[-1])):
        if not np.allclose(got, want, atol=1e-6 * scale + 1e-9):
            raise _fail(
                where,
                f"advance(control, ndim)'s {label} point {got.tolist()} is not the {label} point "
                f"of rollout(control) from the same start, {want.tolist()}",
            )
    after = _rollout_arrays(
        _call(where, "rollout()", a.rollout, control[None].copy()), 1, space.ndim, where
    )["positions"][0]
    if not np.allclose(after[0], whole_a[-1], atol=1e-6 * scale + 1e-9):
        raise _fail(
            where,
            "after advance(), rollout() does not start where the robot got to: "
            "advance() must make the pose reached the new start",
        )
    one = _advance_path(fresh(), control, 1, where)
    step = float(np.linalg.norm(np.diff(plan, axis=0), axis=1).max()) if len(plan) > 1 else 0.0
    gap = float(np.linalg.norm(plan - one[-1], axis=1).min())
    if gap > 0.51 * step + 1e-6 * scale:
        raise _fail(
            where,
            f"advance(control, 1) ended {gap:.3g} m off the path rollout(control) "
            f"plans: it must drive the plan's first segment",
        )
