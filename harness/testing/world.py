"""The world checks: ``describe()`` and ``scene()``."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from harness.testing.common import _call, _fail, _jsonable, _label


def _check_scene_of(obj: Any, where: str, ndim: int | None = None) -> None:
    """A plugin's ``scene()``, when it has one: a :class:`harness.scene.Scene` the recorder
    can draw (items of the harness's types with finite arrays of the documented shapes,
    labels matching, colours of 0-255 ints, a frame with positive extent, a landscape over
    existing dimensions)."""
    method = getattr(obj, "scene", None)
    if not callable(method):
        return
    from harness import scene as sc

    got = _call(where, "scene()", method)
    try:
        sc.check_scene(got, type(obj).__name__)
    except (TypeError, ValueError) as err:
        raise _fail(where, str(err)) from None
    for key, item in got.items.items():
        _check_item(sc, key, item, where)
    _check_frame_and_landscape(got, where, ndim)


def _scene_array(value, name: str, cols: tuple[int, ...], where: str) -> np.ndarray:
    """A scene array as float64, checked finite and of shape (n, one of cols)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in cols or not np.isfinite(arr).all():
        raise _fail(
            where,
            f"scene() {name} has shape {arr.shape} (or non-finite values); "
            f"expected finite (n, {' or '.join(map(str, cols))})",
        )
    return arr


def _check_item(sc, key, item, where: str) -> None:
    """One scene item: its colour, its arrays' shapes, as many labels as elements."""
    name = f"item {key!r}"
    colour = tuple(item.colour)
    if len(colour) not in (3, 4) or not all(
        isinstance(c, int | np.integer) and 0 <= c <= 255 for c in colour
    ):
        raise _fail(where, f"scene() {name} colour {colour!r} is not RGB(A) 0-255 ints")
    if isinstance(item, sc.Mesh):
        v = _scene_array(item.vertices, f"{name} vertices", (3,), where)
        t = np.asarray(item.triangles)
        if (
            t.ndim != 2
            or t.shape[1] != 3
            or t.dtype.kind not in "iu"
            or (t.size and (t.min() < 0 or t.max() >= len(v)))
        ):
            raise _fail(
                where,
                f"scene() {name} triangles must be (m, 3) indices into its {len(v)} vertices",
            )
        n = None
    elif isinstance(item, sc.LineStrips):
        for i, strip in enumerate(item.strips):
            if len(_scene_array(strip, f"{name} strip {i}", (2, 3), where)) < 2:
                raise _fail(where, f"scene() {name} strip {i} has fewer than 2 points")
        n = len(item.strips)
    elif isinstance(item, sc.Points):
        n = len(_scene_array(item.positions, f"{name} positions", (2, 3), where))
    else:
        o = _scene_array(item.origins, f"{name} origins", (2, 3), where)
        if _scene_array(item.vectors, f"{name} vectors", (2, 3), where).shape != o.shape:
            raise _fail(where, f"scene() {name} origins and vectors differ in shape")
        n = len(o)
    labels = getattr(item, "labels", ())
    if n is not None and len(labels) not in (0, n):
        raise _fail(where, f"scene() {name} has {len(labels)} labels for {n} elements")


def _check_frame_and_landscape(got, where: str, ndim: int | None) -> None:
    """The scene's frame has positive extent; its landscape lies over existing dimensions."""
    if got.frame is not None:
        x0, y0, x1, y1 = (float(v) for v in got.frame)
        if not (math.isfinite(x0 + y0 + x1 + y1) and x1 > x0 and y1 > y0):
            raise _fail(
                where,
                f"scene() frame {got.frame!r} is not (xmin, ymin, xmax, ymax) "
                f"with xmax > xmin and ymax > ymin",
            )
    land = got.landscape
    if land is not None and ndim is not None:
        through = np.asarray(land.through, dtype=np.float64)
        axes = tuple(land.axes)
        if (
            through.shape != (ndim,)
            or not 1 <= len(axes) <= 2
            or any(not 0 <= a < ndim for a in axes)
        ):
            raise _fail(
                where,
                f"scene() landscape: through has shape {through.shape} and axes "
                f"{axes!r}; expected ({ndim},) and one or two of 0..{ndim - 1}",
            )


# --------------------------------------------------------------------------- worlds


def check_world(
    factory: Callable, options: dict | None = None, *, name: str | None = None, seed: int = 0
) -> None:
    """Check a world factory ``factory(rng, **options)``: deterministic per seed, JSON-able."""
    options = dict(options or {})
    label = _label("world", name or getattr(factory, "__name__", repr(factory)), options)
    w1 = _call(label, "the factory", factory, np.random.default_rng(seed), **options)
    w2 = _call(label, "the factory", factory, np.random.default_rng(seed), **options)
    if callable(getattr(w1, "describe", None)):
        d1 = _call(label, "describe()", w1.describe)
        d2 = _call(label, "describe()", w2.describe)
        _jsonable(d1, "describe()", label)
        if json.dumps(d1, sort_keys=True) != json.dumps(d2, sort_keys=True):
            raise _fail(
                label,
                "not deterministic: two worlds built with the same seed describe() differently",
            )
    if callable(getattr(w1, "distance", None)):
        pts = np.zeros((3, 2))
        if hasattr(w1, "start"):
            pts[:] = np.asarray(w1.start, dtype=float)[:2]
        d = np.asarray(_call(label, "distance(points)", w1.distance, pts))
        if d.shape != (3,):
            raise _fail(label, f"distance() of 3 points returned shape {d.shape}; expected (3,)")
        d2 = np.asarray(_call(label, "distance(points)", w2.distance, pts))
        if not np.array_equal(d, d2):
            raise _fail(
                label, "not deterministic: distance() differs between two worlds of one seed"
            )
    _check_scene_of(w1, label)
