"""What a plugin draws in a recording: a small scene description, free of any viewer library.

A world, a simulator or a heuristic may define ``scene() -> Scene``; the recorder
(``harness.recording``) calls it once per recorded trial and turns each item into the
viewer's archetypes. A plugin without ``scene()`` is still recorded: the generic views (cost
per cycle, control space, events) and the predicted paths (``Rollout.positions``) need
nothing from it.

Design notes: docs/design-notes.md, `harness.scene`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Union

import numpy as np

Colour = tuple[int, ...]


@dataclass(frozen=True)
class Mesh:
    """Triangles: ``vertices`` (n, 3) metres, ``triangles`` (m, 3) vertex indices."""

    vertices: np.ndarray
    triangles: np.ndarray
    colour: Colour = (105, 110, 122, 255)


@dataclass(frozen=True)
class LineStrips:
    """Polylines, each (n, 2) or (n, 3); ``width`` in metres; one label per strip, optional."""

    strips: Sequence[np.ndarray]
    colour: Colour = (90, 90, 100, 255)
    width: float = 0.003
    labels: Sequence[str] = ()


@dataclass(frozen=True)
class Points:
    """Points (n, 2) or (n, 3); ``radius`` in metres; one label per point, optional."""

    positions: np.ndarray
    colour: Colour = (255, 255, 255, 255)
    radius: float = 0.01
    labels: Sequence[str] = ()


@dataclass(frozen=True)
class Arrows:
    """Arrows from ``origins`` (n, 2|3) along ``vectors`` (n, 2|3); ``width`` in metres."""

    origins: np.ndarray
    vectors: np.ndarray
    colour: Colour = (255, 255, 255, 255)
    width: float = 0.006
    labels: Sequence[str] = ()


@dataclass(frozen=True)
class Landscape:
    """A cost surface over the control dimensions ``axes`` (one or two of them), every other
    dimension held at ``through`` (physical controls, shape ``(ndim,)``).

    ``through`` is also marked, with ``label`` (for Eq. 1: the global minimum ``d``, and the
    surface is then the slice through it). ``title`` names the surface in the World view.
    """

    through: np.ndarray
    axes: tuple[int, ...] = (0, 1)
    label: str = ""
    title: str = "cost landscape"


Item = Union[Mesh, LineStrips, Points, Arrows]  # noqa: UP007 - a runtime alias


@dataclass
class Scene:
    """Everything a plugin draws: named items, the frame of the World view, a landscape."""

    items: dict[str, Item] = field(default_factory=dict)
    frame: tuple[float, float, float, float] | None = None
    landscape: Landscape | None = None

    def merge(self, other: Scene | None) -> Scene:
        """Both scenes' items (``other`` wins a name), frames joined, the first landscape."""
        if other is None:
            return self
        frame = self.frame
        if other.frame is not None:
            frame = other.frame if frame is None else _join(frame, other.frame)
        return Scene(
            items={**self.items, **other.items},
            frame=frame,
            landscape=self.landscape if self.landscape is not None else other.landscape,
        )


def _join(a, b) -> tuple[float, float, float, float]:
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def check_scene(scene: object, owner: str) -> Scene:
    """The scene a plugin returned, checked; a one-line error naming the plugin otherwise."""
    if not isinstance(scene, Scene):
        raise TypeError(f"{owner}.scene() returned {type(scene).__name__}, expected a Scene")
    for name, item in scene.items.items():
        if not isinstance(item, (Mesh, LineStrips, Points, Arrows)):
            raise TypeError(
                f"{owner}.scene() item {name!r} is a {type(item).__name__}; expected Mesh, "
                f"LineStrips, Points or Arrows from harness.scene"
            )
    if scene.frame is not None and len(scene.frame) != 4:
        raise ValueError(f"{owner}.scene() frame must be (xmin, ymin, xmax, ymax)")
    return scene


def extrude(geometry, height: float, colour: Colour = Mesh.colour, tolerance: float = 5e-4):
    """A :class:`Mesh` of shapely polygons extruded from z = 0 to ``height`` (None if empty).

    Outlines are first simplified within ``tolerance`` metres (invisible at any sensible zoom,
    and it shrinks a corridor's mesh some twenty times); shapely triangulates them (constrained
    Delaunay, so holes and concave outlines are respected) and trimesh extrudes the
    triangulation, with side walls along its boundary edges.
    """
    import shapely
    import trimesh

    meshes = []
    for poly in getattr(geometry, "geoms", [geometry]):
        if poly.is_empty or poly.area <= 0:
            continue
        if tolerance > 0:
            poly = poly.simplify(tolerance, preserve_topology=True)
        tris = shapely.constrained_delaunay_triangles(poly)
        coords = [np.asarray(t.exterior.coords)[:3] for t in getattr(tris, "geoms", [])]
        if not coords:
            continue
        verts, inverse = np.unique(np.round(np.concatenate(coords), 9), axis=0, return_inverse=True)
        faces = inverse.reshape(-1).reshape(-1, 3)
        # consistent counter-clockwise winding so the extrusion's normals face outwards
        a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
        cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (
            c[:, 0] - a[:, 0]
        )
        faces[cross < 0] = faces[cross < 0][:, ::-1]
        faces = faces[np.abs(cross) > 1e-15]
        meshes.append(trimesh.creation.extrude_triangulation(verts, faces, height))
    if not meshes:
        return None
    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), colour)


def ground(frame: tuple[float, float, float, float], colour: Colour = (32, 34, 40, 255)) -> Mesh:
    """A flat rectangle under ``frame`` (padded by 2 %)."""
    xmin, ymin, xmax, ymax = frame
    pad = 0.02 * max(xmax - xmin, ymax - ymin)
    quad = np.array(
        [
            [xmin - pad, ymin - pad, 0.0],
            [xmax + pad, ymin - pad, 0.0],
            [xmax + pad, ymax + pad, 0.0],
            [xmin - pad, ymax + pad, 0.0],
        ]
    )
    return Mesh(quad, np.array([[0, 1, 2], [0, 2, 3]]), colour)
