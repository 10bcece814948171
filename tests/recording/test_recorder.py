"""Recordings read back with rerun's own reader: what the recorder promises is in the file."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import textwrap
import warnings
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from helpers import bowl, robot, space, stop_group, suite, wait_until

from harness import hookimpl
from harness.engine.trial import run_trial
from harness.recording import (
    RecordingPolicy,
    TrialRecorder,
    free_port,
    parse_mode,
    read_properties,
    rerun_executable,
    safe_name,
    wait_for_port,
)
from harness.scenario import load_suite

rr = pytest.importorskip("rerun")

ROBOT = suite(
    "rec test", 2, 11,
    robot(
        stop='"budget"', evaluation='"direct"',
        searchers='["rrhc", "grid-refinement", { name = "rrhc", memory = true }]',
    ),
)  # fmt: skip

BOWL = suite(
    "bowl", 1, 5,
    bowl("eq1", ndiv=5, f=6, targets="[0.0, 0.05]", budget=5000,
         searchers='["rrhc", "grid-refinement"]', sweep='{ "space.ndim" = [2, 3, 5] }'),
)  # fmt: skip


class Tee(TrialRecorder):
    """The recorder, also keeping every event the searcher reported and every target."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.seen: Counter = Counter()
        self.reached: dict[str, int] = {}

    def events(self, cycle, events) -> None:
        self.seen.update(e.kind for e in events)
        super().events(cycle, events)

    def target(self, label, cycle, cost) -> None:
        self.reached[label] = cycle
        super().target(label, cycle, cost)


def suite_from(text: str, tmp_path: Path, registry, name: str = "suite.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return load_suite(path, registry)


def record(spec, registry, tmp_path: Path, max_cycles: int = 20_000, url: str | None = None):
    policy = RecordingPolicy("first", max_cycles=max_cycles, root=tmp_path / "recordings")
    path = policy.path_for(spec)
    tee = Tee(path, spec.identity(), max_cycles=max_cycles, url=url)
    result = run_trial(spec, registry, listener=tee)
    assert tee.error is None, tee.error
    return result, tee, path


class Recording:
    """Everything in one .rrd file, by entity: static components and temporal rows."""

    def __init__(self, path: Path) -> None:
        with warnings.catch_warnings():  # a file still being written has no footer yet
            warnings.filterwarnings("ignore", message="RRD file has no footer")
            reader = rr.chunk.RrdReader(str(path))
        (entry,) = reader.recordings()
        self.application_id = entry.application_id
        self.recording_id = entry.recording_id
        self.static: dict[str, dict[str, list]] = defaultdict(dict)
        self.cycles: dict[str, list[int]] = defaultdict(list)
        self.columns: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        for chunk in reader.stream().to_chunks():
            batch = chunk.to_record_batch()
            names = batch.schema.names
            data = {
                n: batch.column(i).to_pylist()
                for i, n in enumerate(names)
                if not n.startswith("rerun.")
            }
            entity = chunk.entity_path.lstrip("/")
            if chunk.is_static:
                self.static[entity].update({k: v[-1] for k, v in data.items()})
                continue
            cycles = data.pop("cycle")
            self.cycles[entity].extend(cycles)
            for key, values in data.items():
                self.columns[entity][key].extend(values)
        for entity, cycles in self.cycles.items():  # chunks may come in any order
            order = np.argsort(cycles, kind="stable")
            self.cycles[entity] = [cycles[i] for i in order]
            for key, values in self.columns[entity].items():
                self.columns[entity][key] = [values[i] for i in order]

    def scalars(self, entity: str) -> list[float]:
        return [v[0] for v in self.columns[entity]["Scalars:scalars"]]

    def texts(self) -> list[str]:
        """The event lines without their leading ``<cycle>: ``, which must be the row's."""
        out = []
        for cycle, v in zip(
            self.cycles["events"], self.columns["events"]["TextLog:text"], strict=True
        ):
            head, _, text = v[0].partition(": ")
            assert head == str(cycle), (cycle, v[0])
            out.append(text)
        return out


def dedupe(cycles: list[int], values: list[float]) -> list[tuple[int, float]]:
    out: list[tuple[int, float]] = []
    for c, v in zip(cycles, values, strict=True):
        if not out or v < out[-1][1]:
            out.append((c, v))
    return out


def verify(path: Path) -> None:
    proc = subprocess.run(
        [rerun_executable(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


# --------------------------------------------------------------------------- policy


def test_modes_and_paths(registry, tmp_path):
    assert parse_mode("none") == 0 and parse_mode("first") == 1 and parse_mode("all") is None
    assert parse_mode(3) == 3 and parse_mode("4") == 4
    for bad in ("some", -1, "1.5", True):
        with pytest.raises(ValueError, match="--record"):
            parse_mode(bad)
    with pytest.raises(ValueError, match="--record-cycles"):
        RecordingPolicy(max_cycles=-5)
    with pytest.raises(ValueError, match="--connect"):
        RecordingPolicy(connect="http://example.org")
    suite = suite_from(ROBOT, tmp_path, registry)
    specs = suite.trial_specs()
    assert len(specs) == 6
    first = RecordingPolicy("first", root=tmp_path)
    assert [first.records(s) for s in specs] == [s.trial == 0 for s in specs]
    assert all(not RecordingPolicy("none").records(s) for s in specs)
    assert RecordingPolicy("none").listener_for(specs[0], "x") is None
    assert all(RecordingPolicy("all").records(s) for s in specs)
    assert [RecordingPolicy(2).records(s) for s in specs] == [True] * 6
    paths = {first.path_for(s) for s in specs}
    assert len(paths) == 6  # searcher options and trials never collide
    memo = next(s for s in specs if s.searcher.options)
    rel = first.path_for(memo).relative_to(tmp_path)
    assert rel.parts[0].startswith("rec_test") and rel.parts[1:3] == ("robot", "default")
    assert rel.parts[3].startswith("rrhc_memory=True-")  # cleaned, so hashed: never shared
    assert rel.parts[4] == f"trial-{memo.trial}.rrd"
    assert safe_name("a/b\\c d:e*?").startswith("a_b_c_d_e-")
    assert safe_name("a/b") != safe_name("a_b") == "a_b"
    long = safe_name("x" * 200)
    assert len(long) <= 80 and long != safe_name("x" * 199)
    # picklable, for process pools and Dask workers
    clone = pickle.loads(
        pickle.dumps(RecordingPolicy("all", 50, tmp_path, connect="rerun+http://127.0.0.1:1/proxy"))
    )
    assert clone.max_cycles == 50 and clone.url == "rerun+http://127.0.0.1:1/proxy" and clone.live


def test_importing_the_harness_does_not_import_rerun():
    code = (
        "import sys, harness.engine.trial, harness.suite.run, harness.recording\n"
        "from harness.recording import RecordingPolicy\n"
        "p = RecordingPolicy('none')\n"
        "assert 'rerun' not in sys.modules, 'rerun imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# --------------------------------------------------------------------------- the robot


@pytest.fixture(scope="module")
def robot_runs(registry, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robot")
    suite = suite_from(ROBOT, tmp, registry)
    out = {}
    for spec in suite.trial_specs():
        if spec.trial == 0 and spec.searcher.label in ("rrhc", "grid-refinement"):
            out[spec.searcher.label] = (spec, *record(spec, registry, tmp))
    return out


ROBOT_ENTITIES = [
    "world/walls",
    "world/ground",
    "world/start",
    "world/centreline",
    "world/candidates",
    "world/best",
    "control/candidates",
    "control/best",
    "cost/candidate",
    "cost/best",
    "events",
]


@pytest.mark.parametrize("searcher", ["rrhc", "grid-refinement"])
def test_robot_recording(robot_runs, searcher):
    spec, result, tee, path = robot_runs[searcher]
    rec = Recording(path)
    assert rec.application_id == "hillbench-world-parallel"  # its own layout in a viewer
    assert rec.recording_id == spec.identity()
    present = set(rec.static) | set(rec.cycles)
    missing = [e for e in ROBOT_ENTITIES if e not in present]
    assert not missing, f"missing entities {missing}"
    # one row per cycle, cycles 1..N, for every per-cycle entity
    n = result.cycles
    assert n == 700
    for entity in ("world/candidates", "control/candidates", "cost/candidate", "cost/best"):
        assert rec.cycles[entity] == list(range(1, n + 1)), entity
    # paths: decimated to 4 points per segment plus the start
    strips = rec.columns["world/candidates"]["LineStrips3D:strips"]
    assert all(len(row) == 1 and len(row[0]) == 4 * 4 + 1 for row in strips)
    # the best-cost series is the trial's trace
    trace = result.trace
    assert dedupe(rec.cycles["cost/best"], rec.scalars("cost/best")) == trace
    assert rec.scalars("cost/best")[-1] == result.best_cost
    assert rec.cycles["world/best"] == [c for c, _ in trace]
    # 4 dimensions: the control space in parallel coordinates, one polyline per candidate
    # through the axes c1..c4 at u = index / 8 (drawn upwards: y = 1 - u)
    lines = rec.columns["control/candidates"]["LineStrips2D:strips"]
    assert all(len(row) == 1 and len(row[0]) == 4 for row in lines)
    assert [p[0] for p in lines[0][0]] == pytest.approx([0.0, 1.6 / 3, 3.2 / 3, 1.6], abs=1e-6)
    ys = np.array([[p[1] for p in row[0]] for row in lines])
    assert np.allclose(ys * 8, np.round(ys * 8), atol=1e-5) and ys.min() >= 0 and ys.max() <= 1
    assert "control/axes" in rec.static and "control/bounds" not in rec.static
    # searcher events: one marker per restart and per move; the trail shows the sweeps
    assert len(rec.cycles.get("control/restarts", [])) == tee.seen["restart"]
    assert len(rec.cycles.get("control/moves", [])) == tee.seen["move"]
    assert "control/sweep" not in rec.cycles
    restart_lines = [t for t in rec.texts() if t.startswith("restart #")]
    assert len(restart_lines) == tee.seen["restart"]
    if searcher.startswith("rrhc"):
        assert tee.seen["restart"] > 0 and tee.seen["move"] > 0
    else:
        levels = [t for t in rec.texts() if t.startswith("grid refinement level")]
        assert len(levels) == tee.seen["level"] > 0
    # targets reached, at the cycle the trial says
    reached = dict(
        zip(rec.cycles.get("cost/reached", []), rec.scalars("cost/reached"), strict=True)
    )
    for label, target in result.targets.items():
        if target.cycles is None:
            assert not any(f"target {label} reached" in t for t in rec.texts())
        else:
            assert target.cycles in reached and reached[target.cycles] <= target.value + target.tol
    # the static world is the world's own scene: walls extruded from its polygons
    walls = rec.static["world/walls"]
    verts = np.array(walls["Mesh3D:vertex_positions"])
    tris = np.array(walls["Mesh3D:triangle_indices"])
    assert len(verts) > 8 and len(tris) > 8 and tris.max() < len(verts)
    drawn = tee.parts.world.scene().items["walls"]
    assert np.allclose(verts, drawn.vertices, atol=1e-6)
    assert np.array_equal(tris, drawn.triangles)
    assert set(np.round(verts[:, 2], 6)) == {0.0, 0.02}
    xmin, ymin, xmax, ymax = tee.parts.world.bounds
    assert verts[:, 0].min() >= xmin - 1e-6 and verts[:, 0].max() <= xmax + 1e-6
    assert verts[:, 1].min() >= ymin - 1e-6 and verts[:, 1].max() <= ymax + 1e-6
    # properties: scenario, seed, plugin versions; the result
    props = read_properties(path)
    meta, res = props["hillbench"], props["result"]
    assert meta["scenario"] == "robot" and meta["searcher"] == searcher
    assert int(meta["seed"]) == spec.seed and meta["identity"] == spec.identity()
    assert '"hillbench"' in meta["versions"] and '"rerun-sdk"' in meta["versions"]
    assert res["cycles"] == n and res["recorded_cycles"] == n and res["capped"] is False
    verify(path)


def test_same_trial_same_recording_content(registry, tmp_path):
    suite = suite_from(BOWL, tmp_path, registry)
    spec = next(s for s in suite.trial_specs() if s.searcher.name == "rrhc")
    first, _, path = record(spec, registry, tmp_path / "a")
    again, _, path2 = record(spec, registry, tmp_path / "b")
    a, b = Recording(path), Recording(path2)
    assert again.trace == first.trace
    for entity in ("control/candidates", "control/moves", "control/sweep", "events"):
        assert a.cycles[entity] == b.cycles[entity]
        assert a.columns[entity] == b.columns[entity]


def test_cap_keeps_best_and_targets_exact(registry, tmp_path):
    suite = suite_from(BOWL.replace("trials = 1", "trials = 8"), tmp_path, registry)

    def long_and_successful(s) -> bool:
        r = run_trial(s, registry)
        return r.cycles > 200 and all(t.cycles for t in r.targets.values())

    # a trial that reaches its targets well past the cap (found by running it unrecorded)
    spec = next(
        s
        for s in suite.trial_specs()
        if s.searcher.name == "grid-refinement" and long_and_successful(s)
    )
    result, tee, path = record(spec, registry, tmp_path, max_cycles=100)
    assert result.cycles > 200 and tee.capped
    rec = Recording(path)
    for entity in ("control/candidates", "cost/candidate"):
        assert rec.cycles[entity] == list(range(1, 101))
    # the best-cost series stays exact past the cap, up to the last cycle
    assert dedupe(rec.cycles["cost/best"], rec.scalars("cost/best")) == result.trace
    assert rec.cycles["cost/best"][-1] == result.cycles
    reached = rec.cycles["cost/reached"]
    assert sorted(reached) == sorted(t.cycles for t in result.targets.values())
    assert min(reached) > 100  # reached after the cap, and still marked
    assert any("recording capped at 100 cycles" in t for t in rec.texts())
    props = read_properties(path)["result"]
    assert props["capped"] is True and props["recorded_cycles"] == 100
    assert props["cycles"] == result.cycles
    verify(path)


@pytest.mark.parametrize("ndim", [2, 3, 5])
def test_bowl_landscape(registry, tmp_path, ndim):
    suite = suite_from(BOWL, tmp_path, registry)
    spec = next(
        s for s in suite.trial_specs() if s.searcher.name == "rrhc" and s.cell.space["ndim"] == ndim
    )
    result, tee, path = record(spec, registry, tmp_path)
    rec = Recording(path)
    surface = "world/landscape" if ndim <= 2 else "world/slice"
    mesh = rec.static[surface]
    verts = np.array(mesh["Mesh3D:vertex_positions"])
    assert len(verts) == 33 * 33 and len(mesh["Mesh3D:vertex_colors"]) == len(verts)
    # the lowest vertex is the minimum d (a grid point), and it is at height 0
    d_u = np.asarray(tee.parts.heuristic.d_index) / 32
    low = verts[np.argmin(verts[:, 2])]
    assert np.allclose(low[:2], d_u[:2], atol=1e-6) and abs(low[2]) < 1e-6
    assert "world/minimum" in rec.static and "control/minimum" in rec.static
    assert ("control/bounds" in rec.static) == (ndim == 3)
    assert ("control/axes" in rec.static) == (ndim > 3)
    kind = {2: "landscape-2d", 3: "landscape-3d", 5: "landscape-parallel"}[ndim]
    assert rec.application_id == f"hillbench-{kind}"
    if ndim <= 3:
        pts = np.array([p[0] for p in rec.columns["control/candidates"]["Points3D:positions"]])
        assert pts.min() >= -1e-6 and pts.max() <= 1 + 1e-6
    else:  # parallel coordinates: 5 points a candidate, y = 1 - u
        pts = np.array([r[0] for r in rec.columns["control/candidates"]["LineStrips2D:strips"]])
        assert pts.shape[1:] == (5, 2) and pts[..., 1].min() >= 0 and pts[..., 1].max() <= 1
    assert len(pts) == result.cycles
    trace = result.trace
    assert dedupe(rec.cycles["cost/best"], rec.scalars("cost/best")) == trace
    assert rec.cycles["world/best"] == rec.cycles["control/best"] == [c for c, _ in trace]
    assert len(rec.cycles.get("control/moves", [])) == tee.seen["move"] > 0


def test_a_broken_recorder_does_not_fail_the_trial(registry, tmp_path):
    suite = suite_from(BOWL, tmp_path, registry)
    spec = suite.trial_specs()[0]
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    recorder = TrialRecorder(blocker / "x" / "trial-0.rrd", spec.identity())
    with pytest.warns(RuntimeWarning, match="recording .* stopped"):
        result = run_trial(spec, registry, listener=recorder)
    plain = run_trial(spec, registry)
    assert recorder.error and result.trace == plain.trace and result.cycles == plain.cycles


# --------------------------------------------------------------------------- live


def _listening_addresses(pid: int) -> set[str]:
    import psutil

    out = set()
    for proc in [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]:
        try:
            conns = proc.net_connections(kind="tcp")
        except psutil.Error:
            continue
        out.update(c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN)
    return out


def test_live_stream_to_a_local_server(registry, tmp_path):
    """Stream a recorded trial to a rerun server on 127.0.0.1 that saves what it receives."""
    port = free_port()
    received = tmp_path / "received.rrd"
    server = subprocess.Popen(
        [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--save", str(received)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    try:
        wait_for_port(port, process=server)
        assert _listening_addresses(server.pid) <= {"127.0.0.1"}
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        policy = RecordingPolicy("first", root=tmp_path / "rec", connect=url)
        policy.start()
        assert policy.live and policy.url == url
        suite = suite_from(BOWL, tmp_path, registry)
        spec = suite.trial_specs()[0]
        listener = pickle.loads(pickle.dumps(policy)).listener_for(spec, spec.identity())
        assert listener.url == url
        result = run_trial(spec, registry, listener=listener)
        assert listener.error is None, listener.error

        # the server writes what it receives as it arrives; wait for the last rows
        def arrived() -> Recording | None:
            try:
                streamed = Recording(received) if received.exists() else None
            except RuntimeError:  # caught mid-write: the last frame is incomplete
                return None
            done = streamed and streamed.cycles["cost/candidate"][-1:] == [result.cycles]
            return streamed if done else None

        streamed = wait_until(arrived, 60, "last streamed row")
    finally:
        stop_group(server, signal.SIGINT)
    saved = Recording(policy.path_for(spec))
    assert streamed.recording_id == spec.identity()
    assert streamed.cycles["cost/candidate"] == list(range(1, result.cycles + 1))
    assert streamed.columns["cost/candidate"] == saved.columns["cost/candidate"]
    assert streamed.cycles["control/moves"] == saved.cycles["control/moves"]


# --------------------------------------------------------------------------- commands


def test_recordings_and_view_commands(robot_runs, capsys):
    from harness.cli import main

    _spec, result, _tee, path = robot_runs["rrhc"]
    root = path.parents[3]
    assert main(["recordings", str(root)]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("robot")]
    assert len(lines) == 2
    assert any("rrhc " in ln and f" {result.cycles} " in ln for ln in lines)
    assert "2 recordings" in out
    os.utime(path, None)  # the newest
    assert main(["view", "--print", "--root", str(root)]) == 0
    cmd = capsys.readouterr().out.strip().split()
    assert cmd[1:3] == ["--bind", "127.0.0.1"] and cmd[-1] == str(path)
    assert main(["view", "--print", str(path)]) == 0
    assert capsys.readouterr().out.strip().endswith(str(path))
    assert main(["view", "--print", str(root / "missing.rrd")]) == 2  # bad input, one line
    assert "no such file" in capsys.readouterr().err


def test_view_without_a_display_names_the_fix(robot_runs, capsys, monkeypatch):
    from harness.cli import main

    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr("harness.recording.viewers.sys.platform", "linux")
    _spec, _result, _tee, path = robot_runs["rrhc"]
    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no display" in err[0] and "--web" in err[0] and str(path) in err[0]
    # --live native cannot open a window either: one line, status 2, nothing stored as error
    policy = RecordingPolicy("first", live="native")
    from harness.recording import ViewerError

    with pytest.raises(ViewerError, match="--live web"):
        policy.start()


# --------------------------------------------------------------------------- plugins' scenes


class BeaconWorld:
    """A world only this test knows: a square arena with two beacons, drawn by itself."""

    def __init__(self, rng) -> None:
        self.start = (0.0, 0.0, 0.0)
        self.beacons = rng.uniform(0.2, 0.8, size=(2, 2))

    def scene(self):
        from harness.scene import LineStrips, Mesh, Points, Scene

        box = Mesh(
            np.array([[1, -0.5, 0], [1.1, -0.5, 0], [1.1, 0.5, 0], [1, 0.5, 0.0]]),
            np.array([[0, 1, 2], [0, 2, 3]]),
            colour=(10, 20, 30, 255),
        )
        return Scene(
            items={
                "arena": box,
                "beacons": Points(self.beacons, colour=(1, 2, 3, 255), labels=["a", "b"]),
                "fence": LineStrips([[[0, -0.5], [1, -0.5], [1, 0.5]]], width=0.01),
            },
            frame=(0.0, -0.5, 1.1, 0.5),
        )


class BrokenSceneWorld:
    def __init__(self, rng) -> None:
        self.start = (0.0, 0.0, 0.0)

    def scene(self):
        raise ValueError("no paint")


@hookimpl
def register_worlds(register):
    register("test-beacons", BeaconWorld)
    register("test-broken-scene", BrokenSceneWorld)


SCENE = suite(
    "scene", 1, 4,
    robot("beacons", space=space(2, 3, -2.1, 2.1), heuristic='{ name = "bowl-cosine", f = 6 }',
          world='"WORLD"', targets="[0.0]", budget=60, stop='"budget"', searchers='["random"]'),
)  # fmt: skip


def test_a_third_party_world_draws_itself(tmp_path):
    from harness import load_registry

    reg = load_registry([__name__])
    spec = suite_from(SCENE.replace("WORLD", "test-beacons"), tmp_path, reg).trial_specs()[0]
    result, tee, path = record(spec, reg, tmp_path)
    rec = Recording(path)
    beacons = rec.static["world/beacons"]
    drawn = np.array(beacons["Points3D:positions"])
    assert np.allclose(drawn[:, :2], tee.parts.world.beacons) and np.allclose(drawn[:, 2], 0)
    assert beacons["Points3D:labels"] == ["a", "b"]
    arena = rec.static["world/arena"]
    assert len(arena["Mesh3D:vertex_positions"]) == 4
    assert np.allclose(arena["Mesh3D:vertex_normals"], [[0, 0, 1]] * 4)
    assert "world/fence" in rec.static and "world/start" in rec.static  # the simulator's
    # the generic views need nothing from the plugins
    assert rec.cycles["cost/candidate"] == list(range(1, result.cycles + 1))
    assert len(rec.cycles["world/candidates"]) == result.cycles
    assert rec.application_id == "hillbench-world-2d"


def test_a_scene_that_raises_is_reported_not_fatal(tmp_path):
    from harness import load_registry

    reg = load_registry([__name__])
    spec = suite_from(SCENE.replace("WORLD", "test-broken-scene"), tmp_path, reg).trial_specs()[0]
    with pytest.warns(RuntimeWarning, match="no paint"):
        result, tee, path = record(spec, reg, tmp_path)
    rec = Recording(path)
    assert any("BrokenSceneWorld.scene() failed: ValueError: no paint" in t for t in rec.texts())
    assert rec.cycles["cost/candidate"] == list(range(1, result.cycles + 1))
    assert "world/start" in rec.static  # the simulator's scene still came through


def test_scene_items_are_checked():
    from harness.scene import Scene, check_scene

    with pytest.raises(TypeError, match="W.scene\\(\\) returned dict"):
        check_scene({}, "W")
    with pytest.raises(TypeError, match="item 'x' is a str"):
        check_scene(Scene(items={"x": "wall"}), "W")


def _no_display(monkeypatch) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr("harness.recording.viewers.sys.platform", "linux")


def test_live_without_a_display_serves_the_web_viewer(monkeypatch):
    from harness.recording.viewers import start_live_viewer

    _no_display(monkeypatch)
    said: list[str] = []
    viewer = start_live_viewer("auto", None, "127.0.0.1", said.append)
    try:
        assert viewer.kind == "web" and viewer.web_url.startswith("http://127.0.0.1:")
        assert "serving the web viewer instead" in said[0]
        assert any(viewer.web_url in s for s in said)
        assert _listening_addresses(viewer.pid) == {"127.0.0.1"}
    finally:
        viewer.stop()


def test_a_live_viewer_that_cannot_start_is_bad_input_not_a_failed_run(tmp_path, monkeypatch):
    import sqlite3

    from harness.cli import main

    _no_display(monkeypatch)
    (tmp_path / "s.toml").write_text(textwrap.dedent(BOWL))
    out = tmp_path / "out"
    code = main(["run", str(tmp_path / "s.toml"), "--live", "native", "--out", str(out)])
    assert code == 2
    with sqlite3.connect(out / "results.sqlite") as db:
        assert db.execute("SELECT count(*) FROM runs").fetchone()[0] == 0  # nothing begun
    assert not (out / "recordings").exists()


@pytest.mark.parametrize(
    ("ndim", "ndiv", "start", "segment_length", "spacing"),
    [
        (4, 5, (0.0, 0.0, 0.0), 0.3, 0.005),
        (2, 3, (1.5, -0.7, 2.4), 0.3, 0.005),
        (3, 4, (-3.0, 2.0, -1.1), 0.45, 0.02),
        (1, 2, (0.2, 0.1, 0.5), 0.3, 0.3),
    ],
)
def test_arc_points_are_the_rollouts_points(ndim, ndiv, start, segment_length, spacing):
    """A table trial's drawn paths come from the simulator's declared arcs, only at the drawn
    points: they must be the rollout's points there, to the bit, for any batch."""
    from types import SimpleNamespace

    from harness.recording.drawn_paths import arc_points, exact_arcs, kept_points
    from harness.space import ControlSpace
    from plugins.simulators.diff_drive import DiffDrive

    space = ControlSpace(ndim, ndiv, -2.1, 2.1)
    sim = DiffDrive(
        space, SimpleNamespace(start=start), segment_length=segment_length, spacing=spacing
    )
    arcs = exact_arcs(sim, ndim)
    assert arcs is not None and exact_arcs(sim, ndim + 1) is None
    rng = np.random.default_rng(ndim)
    for size in (1, 5, 777):
        rows = space.sample(rng, size)
        positions = sim.rollout(space.values(rows)).positions
        for keep in (kept_points(sim.n_points, ndim), np.arange(sim.n_points)):
            got = arc_points(arcs, space.values(rows), keep)
            assert got.shape == (size, len(keep), 2)
            assert np.array_equal(got, positions[:, keep]), (size, len(keep))


def test_a_simulator_without_arcs_has_its_paths_simulated():
    from types import SimpleNamespace

    from harness.arcs import ArcPaths
    from harness.recording.drawn_paths import exact_arcs

    assert exact_arcs(SimpleNamespace(), 4) is None
    assert exact_arcs(SimpleNamespace(arcs="arcs"), 4) is None  # not the declared protocol
    arcs = ArcPaths(4, (0.0, 0.0, 0.0), 0.3, np.linspace(0.1, 0.3, 3), np.linspace(0, 1.2, 13))
    assert exact_arcs(SimpleNamespace(arcs=arcs), 4) is arcs


@pytest.mark.parametrize(
    ("archetype", "field", "values", "lengths"),
    [
        ("Scalars", "scalars", np.array([0.5, -1.0, np.inf, 3.25]), None),
        ("LineStrips3D", "colors", np.array([0x11223344, 0xFFFFFFFF, 0], np.uint32), None),
        ("LineStrips2D", "colors", np.array([7, 8], np.uint32), None),
        ("Points3D", "colors", np.array([1, 2, 3], np.uint32), None),
        ("Points3D", "positions", np.arange(12, dtype=np.float32).reshape(4, 3) / 7, None),
        ("Arrows3D", "origins", np.arange(6, dtype=np.float32).reshape(2, 3), None),
        ("Arrows3D", "vectors", -np.arange(6, dtype=np.float32).reshape(2, 3), None),
        ("LineStrips3D", "strips", np.arange(30, dtype=np.float32).reshape(2, 5, 3) / 3, None),
        ("LineStrips2D", "strips", np.arange(24, dtype=np.float32).reshape(3, 4, 2), None),
        ("LineStrips3D", "strips", np.arange(36, dtype=np.float32).reshape(6, 2, 3), [2, 1, 3]),
        ("TextLog", "text", ["12: restart #1 at [3,1,4]", "é", ""], None),
        ("TextLog", "level", ["INFO", "DEBUG", "WARN"], None),
    ],
)
def test_columns_are_built_as_rerun_builds_them(archetype, field, values, lengths):
    """columns.column builds a recording's per-cycle columns in Arrow itself: the same
    descriptor, type and values as rerun's own ``<archetype>.columns(...)``."""
    from harness.recording.columns import column

    (ours,) = [column(rr, archetype, field, values, lengths)]
    (theirs,) = getattr(rr, archetype).columns(**{field: values})
    if lengths is not None:
        theirs = theirs.partition(lengths)
    assert str(ours.component_descriptor()) == str(theirs.component_descriptor())
    a, b = ours.as_arrow_array(), theirs.as_arrow_array()
    assert a.type == b.type
    assert a.to_pylist() == b.to_pylist()


@pytest.mark.parametrize(
    ("ndim", "ndiv", "start", "segment_length", "spacing"),
    [
        (4, 5, (0.0, 0.0, 0.0), 0.3, 0.005),
        (2, 3, (1.5, -0.7, 2.4), 0.3, 0.005),
        (1, 2, (0.2, 0.1, 0.5), 0.3, 0.3),
    ],
)
def test_the_arc_grid_draws_what_quantised_arc_points_draw(
    ndim, ndiv, start, segment_length, spacing
):
    """ArcGrid (the arcs of every control value made once, quantised in the compiled pass)
    gives a chunk's drawn paths to the bit as quantised(arc_points(...)) does, for any rows."""
    from types import SimpleNamespace

    from harness.recording.drawn_paths import ArcGrid, arc_points, kept_points, quantised
    from harness.space import ControlSpace
    from plugins.simulators.diff_drive import DiffDrive

    space = ControlSpace(ndim, ndiv, -2.1, 2.1)
    sim = DiffDrive(
        space, SimpleNamespace(start=start), segment_length=segment_length, spacing=spacing
    )
    keep = kept_points(sim.n_points, ndim)
    grid = ArcGrid(sim.arcs, space, keep)
    rng = np.random.default_rng(ndim + 10)
    for size in (1, 7, 4096):
        rows = space.sample(rng, size)
        want = quantised(arc_points(sim.arcs, space.values(rows), keep))
        got = grid.paths(rows)
        assert got.dtype == np.float32 and got.shape == want.shape
        assert np.array_equal(got, want), size


def test_the_memo_keys_a_scene_by_what_makes_it(registry, tmp_path):
    """A recording's scene, static entities and blueprint are reused only for the same world
    (options and seed), instance, space and plugin code."""
    from types import SimpleNamespace

    from harness.recording import memo

    specs = suite_from(ROBOT, tmp_path, registry).trial_specs()
    a, b = specs[0], next(s for s in specs if s.trial != specs[0].trial)
    same = next(s for s in specs if s.trial == a.trial and s.searcher != a.searcher)

    class World:
        def scene(self):
            return None

    class Other:
        def scene(self):
            return None

    parts = SimpleNamespace(world=World(), simulator=None, heuristic=None)
    key = memo.scene_key(a, parts)
    assert memo.scene_key(same, parts) == key  # another searcher: the same scene
    assert memo.scene_key(b, parts) != key  # another trial index: another corridor
    assert memo.scene_key(a, SimpleNamespace(world=Other(), simulator=None, heuristic=None)) != key
    patched = World()
    patched.scene = lambda: None  # a scene() patched on the object is other code
    assert memo.scene_key(a, SimpleNamespace(world=patched, simulator=None, heuristic=None)) != key


def test_a_recording_made_from_the_memo_is_the_one_made_anew(registry, tmp_path):
    """The second recording of a trial reuses the first one's scene, static entities and
    blueprint: it holds what a recording made with nothing kept holds."""
    from harness.recording import memo

    spec = suite_from(ROBOT, tmp_path, registry).trial_specs()[0]
    for store in (memo.SCENES, memo.STATICS, memo.BLUEPRINTS):
        store.clear()
    _, _, fresh = record(spec, registry, tmp_path / "a")
    assert len(memo.STATICS._items) == 1 and len(memo.BLUEPRINTS._items) == 1
    _, _, kept = record(spec, registry, tmp_path / "b")
    a, b = Recording(fresh), Recording(kept)
    for rec in (a, b):  # when each was made
        rec.static["__properties"].pop("RecordingInfo:start_time")
    assert a.static == b.static and set(a.static) > {"world/walls", "control/axes"}
    assert a.cycles == b.cycles and a.columns == b.columns

    def blueprint_rows(path):
        reader = rr.chunk.RrdReader(str(path))
        (entry,) = reader.blueprints()
        return sorted(
            (c.entity_path.split("/")[1], n)
            for c in reader.stream(store=entry).to_chunks()
            for n in c.to_record_batch().schema.names
        )

    assert blueprint_rows(fresh) == blueprint_rows(kept)


def test_columns_are_sent_one_row_per_cycle():
    from harness.recording.columns import Columns, column, send

    buf = Columns()
    buf.add([1, 2, 3])
    with pytest.raises(ValueError, match="3 cycles but 2 rows"):
        send(None, "cycle", "cost/x", buf, lambda p: [column(rr, "Scalars", "scalars", [1.0, 2.0])])


def test_calls_send_what_rerun_sends(tmp_path):
    """memo.Calls keeps what ``log`` and ``send_columns`` calls would send and sends it again
    through rerun's native logger: the file holds what the calls made on the stream itself
    write, static and temporal rows alike."""
    from harness.recording import memo

    def calls(rec) -> None:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/mesh",
            rr.Mesh3D(
                vertex_positions=[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                triangle_indices=[[0, 1, 2]],
                albedo_factor=0x336699FF,
            ),
            static=True,
        )
        rec.log("world/paths", rr.LineStrips3D.from_fields(radii=[0.0025]), static=True)
        rec.log("control/points", rr.Points3D([[0.5, 0.5, 0.5]], colors=[0xFF0000FF], labels=["x"]))
        rec.send_columns(
            "cost/target", [rr.TimeColumn("cycle", sequence=[1])], rr.Scalars.columns(scalars=[2.5])
        )

    def rows(path) -> list:
        reader = rr.chunk.RrdReader(str(path))
        out = []
        for chunk in reader.stream().to_chunks():
            batch = chunk.to_record_batch()
            for i, field in enumerate(batch.schema):
                when = field.name in (
                    "rerun.controls.RowId",
                    "log_time",
                    "RecordingInfo:start_time",
                )
                values = None if when else batch.column(i).to_pylist()  # only its presence
                out.append((chunk.entity_path, chunk.is_static, field.name, str(field.type),
                            values))  # fmt: skip
        return sorted(out, key=repr)

    paths = []
    for how in ("direct", "replayed"):
        path = tmp_path / f"{how}.rrd"
        rec = rr.RecordingStream("hillbench-test", recording_id=how)
        rec.save(str(path))
        if how == "direct":
            calls(rec)
        else:
            kept = memo.Calls()
            calls(kept)
            kept.replay(rec)
        rec.flush()
        rec.disconnect()
        paths.append(path)
    direct, replayed = (rows(p) for p in paths)
    assert len(direct) >= 10
    assert replayed == direct
