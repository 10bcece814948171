"""Plugins' scenes (``harness.scene``) as Rerun archetypes, and the stream they are sent on."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from harness.scene import Arrows, LineStrips, Mesh, Points, Scene, check_scene

APPLICATION_ID = "hillbench"
TIMELINE = "cycle"


def plugin_scene(parts: Any, problems: list[str] | None = None) -> Scene:
    """The merged ``scene()`` of the trial's world, simulator and heuristic (in that order).

    A plugin without ``scene()`` adds nothing. One whose ``scene()`` raises or returns
    something else adds nothing either; the problem is appended to ``problems`` (the
    recording's event log shows it) and warned about, and the trial goes on.
    """
    scene = Scene()
    for kind in ("world", "simulator", "heuristic"):
        obj = getattr(parts, kind, None)
        method = getattr(obj, "scene", None) if obj is not None else None
        if not callable(method):
            continue
        owner = type(obj).__name__
        try:
            scene = scene.merge(check_scene(method(), owner))
        except Exception as err:  # noqa: BLE001 - a plugin's drawing must not stop the trial
            text = f"{kind} {owner}.scene() failed: {type(err).__name__}: {err}"
            warnings.warn(text, RuntimeWarning, stacklevel=2)
            if problems is not None:
                problems.append(text)
    return scene


def open_stream(
    path: str | Path,
    identity: str,
    url: str | None = None,
    application_id: str = APPLICATION_ID,
    name: str | None = None,
):
    """A ``rerun.RecordingStream`` writing ``path`` (and streaming to ``url`` when given).

    The recording id is ``identity`` (the trial's, as in the results store), so a file can
    be traced to its result. Any recorder (a trial's, a closed-loop drive's) starts here.
    The file is written through a :mod:`~harness.recording.relay` (see there why).
    """
    import rerun as rr

    from harness.recording import relay

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id, recording_id=identity)
    sinks = [rr.FileSink(relay.sink_path(rec, path))]
    if url:
        sinks.append(rr.GrpcSink(url))
    try:
        rec.set_sinks(*sinks)
    finally:
        relay.opened(rec)
    if name:
        rec.send_recording_name(name)
    return rec


def _xyz(a, z: float = 0.0) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.shape[-1] == 2:
        a = np.concatenate([a, np.full((*a.shape[:-1], 1), z, np.float32)], axis=-1)
    return a


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (the viewer shades a mesh with them)."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    face = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, t[:, k], face)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)
    out[norm[:, 0] == 0] = (0.0, 0.0, 1.0)
    return out.astype(np.float32)


def archetype(rr, item):
    """One scene item as a Rerun archetype."""
    if isinstance(item, Mesh):
        verts = _xyz(item.vertices)
        tris = np.asarray(item.triangles, dtype=np.uint32)
        return rr.Mesh3D(
            vertex_positions=verts,
            triangle_indices=tris,
            vertex_normals=vertex_normals(verts, tris),
            albedo_factor=item.colour,
        )
    labels = list(item.labels) or None
    if isinstance(item, LineStrips):
        return rr.LineStrips3D(
            [_xyz(s, 0.001) for s in item.strips],
            colors=[item.colour],
            radii=item.width / 2,
            labels=labels,
        )
    if isinstance(item, Points):
        return rr.Points3D(
            _xyz(item.positions), colors=[item.colour], radii=item.radius, labels=labels
        )
    if isinstance(item, Arrows):
        return rr.Arrows3D(
            origins=_xyz(item.origins),
            vectors=_xyz(item.vectors),
            colors=[item.colour],
            radii=item.width / 2,
            labels=labels,
        )
    raise TypeError(f"not a scene item: {type(item).__name__}")


def scene_archetypes(scene: Scene, prefix: str = "world") -> list[tuple[str, Any]]:
    """A scene's items as ``(prefix/<name>, archetype)``, in order."""
    import rerun as rr

    return [
        (f"{prefix}/{name}", archetype(rr, item))
        for name, item in scene.items.items()
        if item is not None
    ]


def log_scene(rec, scene: Scene, prefix: str = "world") -> list[str]:
    """Send a scene's items as static data under ``prefix/<name>``; return the entity paths."""
    out = []
    for entity, arch in scene_archetypes(scene, prefix):
        rec.log(entity, arch, static=True)
        out.append(entity)
    return out
