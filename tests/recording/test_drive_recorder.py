"""The drive recorder (harness/recording/drive.py) draws a world from its ``scene()``, as the
trial recorder does: a third-party world that offers nothing else to draw with still gets its
walls. (Named apart from tests/engine/test_drive.py: test files are imported by basename.)"""

from __future__ import annotations

import warnings
from collections import defaultdict

import numpy as np
import pytest
import shapely

from harness import hookimpl
from harness.engine.trial import run_trial
from harness.recording import RecordingPolicy, blueprint
from harness.registry.registry import load_registry
from harness.scene import Scene, extrude, ground
from harness.specs import CellSpec, Component, Target, TrialSpec

HALF_WIDTH = 0.15  # the lane: y in (-0.15, 0.15), x from -0.3 to 3 m
FRAME = (-0.3, -HALF_WIDTH, 3.0, HALF_WIDTH)


class SceneOnlyLane:
    """A straight lane that a plugin author might write: what a drive needs (``end``,
    ``progress``, ``distance``) and a ``scene()``; no ``walls``, ``bounds`` or ``centreline``."""

    end = 1.0

    def __init__(self, rng=None) -> None:
        pass  # every lane is the same

    def progress(self, points):
        return np.asarray(points, dtype=np.float64)[..., 0]

    def distance(self, points):
        y = np.asarray(points, dtype=np.float64)[..., 1]
        return np.maximum(HALF_WIDTH - np.abs(y), 0.0)

    def scene(self) -> Scene:
        x0, y0, x1, y1 = FRAME
        walls = shapely.union(
            shapely.box(x0, y1, x1, y1 + 0.05), shapely.box(x0, y0 - 0.05, x1, y0)
        )
        return Scene(
            items={"ground": ground(FRAME), "walls": extrude(walls, 0.02)},
            frame=FRAME,
        )


class LaneWithCentreline(SceneOnlyLane):
    """The same lane with the optional ``centreline`` (harness.protocols.World)."""

    centreline = np.column_stack([np.linspace(0.0, 3.0, 301), np.zeros(301)])


class LaneWhoseSceneFails(SceneOnlyLane):
    def scene(self) -> Scene:
        raise RuntimeError("no paint")


@hookimpl
def register_worlds(register):
    register("scene-only-lane", SceneOnlyLane)
    register("lane-with-centreline", LaneWithCentreline)
    register("lane-whose-scene-fails", LaneWhoseSceneFails)


@pytest.fixture(scope="module")
def lanes():
    """The installed plugins and this module's worlds, as a third party's would load."""
    return load_registry([__name__])


def lane_spec(world: str) -> TrialSpec:
    cell = CellSpec(
        suite="lane",
        scenario="drive",
        cell={},
        space={"ndim": 4, "ndiv": 3, "low": -2.1, "high": 2.1},
        simulator=Component("diff-drive"),
        heuristic=Component("path-clearance"),
        world=Component(world),
        targets=(Target("global"),),
        budget=100,
        closed_loop={"cycles_per_step": 10, "max_steps": 2},
    )
    return TrialSpec(cell, Component("random"), 0, 7)


def record_drive(spec, registry, tmp_path):
    """Drive ``spec`` with its recorder; the recording's static components by entity."""
    policy = RecordingPolicy("first", max_cycles=20, root=tmp_path / "recordings")
    recorder = policy.listener_for(spec, spec.identity())
    result = run_trial(spec, registry, listener=recorder)
    assert result.error is None and result.drive is not None, result.error
    assert recorder.error is None, recorder.error
    import rerun as rr

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        reader = rr.chunk.RrdReader(str(policy.path_for(spec)))
    static: dict[str, dict[str, list]] = defaultdict(dict)
    texts: list[tuple[str, str]] = []
    for chunk in reader.stream().to_chunks():
        batch = chunk.to_record_batch()
        data = {n: batch.column(i).to_pylist() for i, n in enumerate(batch.schema.names)}
        entity = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            static[entity].update({k: v[-1] for k, v in data.items()})
        elif entity == "events":
            levels = [v[0] for v in data["TextLog:level"]]
            texts.extend(zip(levels, (v[0] for v in data["TextLog:text"]), strict=True))
    return static, texts


def test_a_world_with_only_scene_gets_a_drive_recording_with_its_walls(
    lanes, tmp_path, monkeypatch
):
    world = SceneOnlyLane()
    assert not any(hasattr(world, a) for a in ("walls", "bounds", "centreline", "start"))
    framed = []
    real_eye = blueprint.frame_eye
    monkeypatch.setattr(blueprint, "frame_eye", lambda rrb, f: framed.append(f) or real_eye(rrb, f))

    static, _ = record_drive(lane_spec("scene-only-lane"), lanes, tmp_path)
    drawn = world.scene().items
    assert {"world/walls", "world/ground"} <= set(static)
    for name in ("walls", "ground"):  # the scene's own meshes, as a trial recording draws them
        verts = np.array(static[f"world/{name}"]["Mesh3D:vertex_positions"])
        tris = np.array(static[f"world/{name}"]["Mesh3D:triangle_indices"])
        assert np.allclose(verts, drawn[name].vertices, atol=1e-6)
        assert np.array_equal(tris, drawn[name].triangles)
    assert "world/finish" not in static  # no centreline to put it on
    assert framed == [FRAME]  # the camera: the one rule (frame_eye) on the scene's frame


def test_a_world_with_a_centreline_gets_the_finish_on_it(lanes, tmp_path):
    static, _ = record_drive(lane_spec("lane-with-centreline"), lanes, tmp_path)
    assert "world/walls" in static
    finish = static["world/finish"]
    (x, y, _z) = finish["Points3D:positions"][0]
    assert x == pytest.approx(1.0) and y == 0.0  # the first centreline point 1 m along it
    assert finish["Points3D:labels"] == ["finish (1.00 m)"]


def test_a_world_whose_scene_fails_is_driven_and_said_in_the_events(lanes, tmp_path):
    with pytest.warns(RuntimeWarning, match=r"world LaneWhoseSceneFails.scene\(\) failed"):
        static, texts = record_drive(lane_spec("lane-whose-scene-fails"), lanes, tmp_path)
    assert not any(e.startswith("world/") and e != "world/candidates" for e in static)
    assert ("WARN", "world LaneWhoseSceneFails.scene() failed: RuntimeError: no paint") in texts
    assert any(level == "INFO" and text.startswith("drive ended") for level, text in texts)
