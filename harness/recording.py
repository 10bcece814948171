"""Rerun recordings of trials: the only module that imports ``rerun`` (lazily, on first use).

A :class:`RecordingPolicy` decides which trials are recorded (``--record none | first | all | N``)
and where the files go; it is small and picklable, so the suite runner sends it to process-pool
and Dask workers, and each worker asks it for a :class:`TrialRecorder` per trial. A trial that is
not recorded gets ``None`` and pays nothing: the trial loop skips every listener call.

What a recording holds (timeline ``cycle``; the user guide is ``docs/recordings.md``):

- ``world/**``: for robot scenarios the corridor walls extruded from the world's shapely polygons
  with trimesh, the ground, the centreline and the start pose (static), the predicted path of
  every candidate coloured by cost (one row per cycle) and the best path so far (one row per
  improvement). For Eq. 1 the "world" is the cost landscape: ``world/landscape`` (2 dimensions
  or fewer) or ``world/slice`` (the slice over c1, c2 with every other dimension at the global
  minimum ``d``; Eq. 1 is a sum of non-negative terms that vanish at ``d``, so the slice is also
  the lowest cost reachable at those two coordinates), a pin at ``d`` and a pin at the best.
- ``control/**``: the control space. Index vectors are normalised to ``u = index / 2**ndiv`` in
  ``[0, 1]``. With 3 dimensions the view is the unit cube; above 3, axis ``a`` shows the mean of
  ``u_j`` over the dimensions ``j = a, a+3, a+6, ...`` (a linear projection that keeps every
  grid step visible); with 1 or 2 dimensions the free axis is the cost (height). Candidates (one
  row per cycle), restarts and moves (shown for the whole history), the current neighbour
  sweep, the best configuration, the global minimum when it is known.
- ``cost/**``: the candidate cost and the best cost so far per cycle, one line per target, and
  a marker at the cycle each target was reached.
- ``events``: restarts, refinement levels, targets, exhaustion, the recording cap, the summary.
- properties ``hillbench`` (suite, scenario, cell, searcher, trial, seed, identity, plugin
  versions, ...) and ``result`` (cycles, recorded cycles, capped, best cost, targets, events).

Per-cycle data is buffered raw and turned into columns per chunk of CHUNK_ROWS cycles, sent with
``send_columns`` (never one call per cycle). After ``max_cycles`` recorded cycles the per-cycle
data and the search events stop; the best cost, the best path and the target markers stay exact
to the end, and the recording says it was capped (an ``events`` line and ``result.capped``).
"""

from __future__ import annotations

import contextlib
import functools
import importlib.metadata
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from harness.protocols import Rollout
from harness.specs import TrialSpec, canonical, digest
from harness.trial import TrialListener, TrialResult

APPLICATION_ID = "hillbench"
TIMELINE = "cycle"
DEFAULT_MAX_CYCLES = 20_000

#: Rows buffered before a chunk is sent; live streams also flush every LIVE_FLUSH_S seconds.
CHUNK_ROWS = 4096
LIVE_FLUSH_S = 0.25
#: Random configurations evaluated once per recording to fix the colour and height scales.
PROBE_SIZE = 256
#: Path points kept per control segment (plus the start): arcs of at most 2.1 rad/m over
#: 0.3/4 m chords deviate from their chords by at most kappa c^2 / 8 = 1.5 mm.
PATH_POINTS_PER_SEGMENT = 4
#: Path coordinates are rounded to this grid (metres) so the chunks compress well.
PATH_QUANTUM = 1.0 / 1024
#: The world view shows the paths of the last TRAIL cycles.
TRAIL = 40
#: Most vertices per side of the Eq. 1 landscape mesh.
LANDSCAPE_SIDE = 129

ON_SURFACE = np.array([235, 235, 235, 255], dtype=np.uint8)

#: Walls are a low relief, and paths run just above them, so no wall hides a path.
WALL_HEIGHT = 0.02
PATH_HEIGHT = 0.024

#: Wall outlines are simplified within this many metres before they are meshed.
WALL_TOLERANCE = 5e-4

#: For the world camera, when the simulator has no ``segment_length``: metres per segment.
PATH_REACH_PER_SEGMENT = 0.3

#: The best path is drawn a little above the candidates' paths.
_LIFT = np.array([0.0, 0.0, 0.008], dtype=np.float32)

_SAFE = re.compile(r"[^A-Za-z0-9._,=+-]+")


def safe_name(text: str, limit: int = 80) -> str:
    """A file-system-safe version of a name (``rrhc[memory=True]`` -> ``rrhc_memory=True``)."""
    out = _SAFE.sub("_", str(text)).strip("._") or "_"
    if len(out) > limit:
        out = f"{out[: limit - 9]}-{digest(text, 8)}"
    return out


def parse_mode(mode: str | int) -> int | None:
    """Trials recorded per cell and searcher: 0 for ``none``, None for ``all``, else N."""
    if isinstance(mode, bool):
        raise ValueError(f"--record: expected none, first, all or a number, got {mode!r}")
    if isinstance(mode, int):
        n = mode
    elif isinstance(mode, str) and mode.strip().lower() in ("none", "first", "all"):
        return {"none": 0, "first": 1, "all": None}[mode.strip().lower()]
    elif isinstance(mode, str) and mode.strip().isdigit():
        n = int(mode.strip())
    else:
        raise ValueError(f"--record: expected none, first, all or a number of trials, got {mode!r}")
    if n < 0:
        raise ValueError(f"--record: the number of trials must be >= 0, got {n}")
    return n


class RecordingPolicy:
    """Which trials are recorded, where the files go, and where live data streams to.

    ``mode``: ``"none"``, ``"first"`` (trial 0 of every cell and searcher), ``"all"``, or an
    int N (trials 0 … N-1). ``max_cycles``: per-cycle data is recorded for at most this many
    cycles per trial (0 = no cap). ``live``: :meth:`start` spawns a viewer bound to 127.0.0.1
    and every recorded trial also streams to it; ``connect``: stream to a running viewer at this
    ``rerun+http://HOST:PORT/proxy`` URL instead (implies live). Files are always written.
    """

    def __init__(
        self,
        mode: str | int = "first",
        max_cycles: int = DEFAULT_MAX_CYCLES,
        root: str | Path = "recordings",
        live: bool = False,
        connect: str | None = None,
    ) -> None:
        self.mode = mode
        self._limit = parse_mode(mode)
        if not isinstance(max_cycles, int) or isinstance(max_cycles, bool) or max_cycles < 0:
            raise ValueError(f"--record-cycles: expected an integer >= 0, got {max_cycles!r}")
        self.max_cycles = max_cycles
        self.root = Path(root)
        if connect is not None:
            check_url(connect)
        self.connect = connect
        self.live = bool(live) or connect is not None
        self.url: str | None = connect
        self._viewer: subprocess.Popen | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_viewer"] = None  # the viewer process belongs to the driver
        return state

    def __repr__(self) -> str:
        return (
            f"RecordingPolicy(mode={self.mode!r}, max_cycles={self.max_cycles}, "
            f"root={str(self.root)!r}, live={self.live}, url={self.url!r})"
        )

    @property
    def enabled(self) -> bool:
        return self._limit != 0

    def records(self, spec: TrialSpec) -> bool:
        """Whether this trial is recorded under the policy."""
        return self._limit is None or spec.trial < self._limit

    def path_for(self, spec: TrialSpec) -> Path:
        """``<root>/<suite>/<scenario>/<cell>/<searcher>/trial-<k>.rrd``, names made safe."""
        cell = spec.cell
        return (
            self.root
            / safe_name(cell.suite)
            / safe_name(cell.scenario)
            / safe_name(cell.label)
            / safe_name(spec.searcher.label)
            / f"trial-{spec.trial}.rrd"
        )

    def start(self) -> None:
        """Driver side, once before the trials: spawn the live viewer if one is wanted."""
        if not self.enabled or not self.live or self.url is not None:
            return
        self.url, self._viewer = spawn_viewer()
        print(f"hillbench: live viewer at {self.url} (pid {self._viewer.pid})", file=sys.stderr)

    def listener_for(self, spec: TrialSpec, identity: str) -> TrialRecorder | None:
        """The recorder for one trial (in the worker process), or None when it is not recorded."""
        if not self.records(spec):
            return None
        if self.live and self.url is None:
            raise RuntimeError(
                "RecordingPolicy(live=True): call start() in the driver before the trials, "
                "so the workers know the viewer's URL"
            )
        if spec.cell.closed_loop is not None:  # a receding-horizon drive has its own layout
            from harness.drive_recording import DriveRecorder

            return DriveRecorder(
                self.path_for(spec),
                identity,
                max_cycles=self.max_cycles,
                url=self.url if self.live else None,
            )
        return TrialRecorder(
            self.path_for(spec),
            identity,
            max_cycles=self.max_cycles,
            url=self.url if self.live else None,
        )

    def close(self) -> None:
        """Driver side, after the trials. A spawned viewer keeps running for the user."""
        self._viewer = None


def check_url(url: str) -> None:
    if not re.fullmatch(r"rerun(\+https?)?://[^/]+/proxy", url):
        raise ValueError(
            f"--connect: {url!r} is not a viewer URL; expected rerun+http://127.0.0.1:9876/proxy"
        )


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (next to the interpreter), else the one on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.exists():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise RuntimeError("the rerun viewer is not installed; pip install rerun-sdk")
    return found


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(
    port: int, timeout: float = 20.0, process: subprocess.Popen | None = None
) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            if process is not None and process.poll() is not None:
                raise RuntimeError(f"the viewer exited with code {process.returncode}") from None
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"nothing listens on 127.0.0.1:{port} after {timeout} s"
                ) from None
            time.sleep(0.1)


def spawn_viewer(
    port: int | None = None,
    headless: bool = False,
    extra: list[str] | None = None,
    log: Path | None = None,
    detach: bool = True,
) -> tuple[str, subprocess.Popen]:
    """Start ``rerun`` listening on 127.0.0.1 only; return its URL and process.

    ``rr.spawn`` binds 0.0.0.0, so the viewer is started here with ``--bind 127.0.0.1``.
    Its output goes to ``log`` (default: ``rerun-viewer-<port>.log`` in the temp directory),
    whose tail is quoted if the viewer does not come up.
    """
    import tempfile

    port = port or free_port()
    cmd = [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"]
    if headless:
        cmd.append("--headless")
    cmd.extend(extra or [])
    log = Path(log) if log is not None else Path(tempfile.gettempdir()) / f"rerun-viewer-{port}.log"
    with open(log, "ab") as out:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=detach,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        wait_for_port(port, process=proc)
    except RuntimeError as err:
        proc.kill()
        proc.wait()
        text = re.sub(r"\x1b\[[0-9;]*m", "", log.read_text(errors="replace"))
        lines = [ln for ln in text.splitlines() if ln.strip()]
        tail = "\n  ".join(lines[-6:])
        hint = (
            ""
            if headless
            else "; without a display, start a viewer where you can see it "
            "(rerun --bind 127.0.0.1) and pass --connect rerun+http://127.0.0.1:9876/proxy"
        )
        raise RuntimeError(
            f"cannot start the viewer ({' '.join(cmd)}): {err}{hint}\n  {tail}"
        ) from err
    return f"rerun+http://127.0.0.1:{port}/proxy", proc


# --- colours, scales, projections ------------------------------------------------------------

_VIRIDIS = np.array(
    [
        (68, 1, 84),
        (72, 40, 120),
        (62, 74, 137),
        (49, 104, 142),
        (38, 130, 142),
        (31, 158, 137),
        (53, 183, 121),
        (110, 206, 88),
        (181, 222, 43),
        (253, 231, 37),
    ],
    dtype=float,
)
#: 256 colours, index 0 = lowest cost (bright yellow), 255 = highest (dark purple).
COST_LUT = (
    np.concatenate(
        [
            np.stack(
                [
                    np.interp(
                        np.linspace(0, 1, 256), np.linspace(0, 1, len(_VIRIDIS)), _VIRIDIS[::-1, k]
                    )
                    for k in range(3)
                ],
                axis=1,
            ),
            np.full((256, 1), 255.0),
        ],
        axis=1,
    )
    .round()
    .astype(np.uint8)
)

BEST = (255, 55, 45, 255)
SWEEP = (90, 200, 255, 255)
MOVE = (240, 240, 240, 255)
RESTART = (230, 60, 200, 255)
TARGET = (80, 220, 120, 255)
WALL = (105, 110, 122, 255)
GROUND = (32, 34, 40, 255)


class CostScale:
    """Maps costs to colours and heights, fixed once per recording from a random probe.

    Colour: the share of the probe's random configurations that cost less (histogram
    equalisation), so the whole palette is used whatever the cost units are: yellow = cheaper
    than every random configuration, dark purple = dearer than all. Height (Eq. 1 surfaces and
    1-2-D control spaces): linear from ``lo`` (the lowest known cost) to ``z_hi``.
    """

    def __init__(self, probe: np.ndarray, lo: float, z_hi: float) -> None:
        values, counts = np.unique(np.asarray(probe, dtype=np.float64), return_counts=True)
        share = (np.cumsum(counts) - counts / 2) / counts.sum()
        if lo < values[0]:
            values, share = np.concatenate(([lo], values)), np.concatenate(([0.0], share))
        self._values, self._share = values, share
        self.lo = float(lo)
        self.z_hi = max(float(z_hi), self.lo + 1e-12)

    def unit(self, costs: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(costs, dtype=np.float64), self._values, self._share)

    def colours(self, costs: np.ndarray) -> np.ndarray:
        return COST_LUT[(self.unit(costs) * 255).astype(np.intp)]

    def height(self, costs: np.ndarray) -> np.ndarray:
        z = (np.asarray(costs, dtype=np.float64) - self.lo) / (self.z_hi - self.lo)
        return np.clip(z, 0.0, 1.2) * 0.35


@functools.lru_cache(maxsize=64)
def projection_matrix(ndim: int) -> np.ndarray:
    """(ndim, 3): column ``a`` averages the dimensions ``j = a, a + 3, a + 6, ...``."""
    m = np.zeros((ndim, 3))
    for j in range(ndim):
        m[j, j % 3] = 1.0
    return m / np.maximum(m.sum(axis=0), 1.0)


def project(u: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
    """Control-space points in 3D from normalised indices ``u`` (m, ndim); see the module doc."""
    m, ndim = u.shape
    if ndim >= 3:
        return (u @ projection_matrix(ndim)).astype(np.float32)
    out = np.zeros((m, 3), dtype=np.float32)
    out[:, :ndim] = u
    if z is not None:
        out[:, 2] = z
    return out


@functools.lru_cache(maxsize=1)
def _distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def plugin_versions(objects: list[Any]) -> dict[str, str]:
    """Distribution versions of the modules that built these plugin objects, plus rerun's."""
    out = {}
    for obj in objects:
        if obj is None:
            continue
        top = type(obj).__module__.split(".")[0]
        for dist in _distributions().get(top, []):
            with contextlib.suppress(importlib.metadata.PackageNotFoundError):
                out[dist] = importlib.metadata.version(dist)
    for dist in ("rerun-sdk", "numpy"):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out[dist] = importlib.metadata.version(dist)
    return dict(sorted(out.items()))


# --- the recorder -----------------------------------------------------------------------------


class _Columns:
    """Rows buffered for one entity until the next flush."""

    __slots__ = ("cycles", "parts", "rows")

    def __init__(self) -> None:
        self.cycles: list[np.ndarray] = []
        self.parts: dict[str, list] = {}
        self.rows = 0

    def add(self, cycles, **parts) -> None:
        cycles = np.asarray(cycles, dtype=np.int64).reshape(-1)
        self.cycles.append(cycles)
        self.rows += len(cycles)
        for key, value in parts.items():
            self.parts.setdefault(key, []).append(value)

    def __len__(self) -> int:
        return self.rows

    def take(self) -> tuple[np.ndarray, dict[str, list]]:
        cycles, parts = np.concatenate(self.cycles), self.parts
        self.cycles, self.parts, self.rows = [], {}, 0
        return cycles, parts


class TrialRecorder(TrialListener):
    """Writes one trial to ``path`` (and streams it to ``url`` when live).

    Never lets a recording problem fail the trial: the first exception inside the recorder is
    reported as a warning, kept in :attr:`error`, and recording stops.
    """

    def __init__(
        self,
        path: str | Path,
        identity: str,
        max_cycles: int = DEFAULT_MAX_CYCLES,
        url: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.identity = identity
        self.max_cycles = int(max_cycles)
        self.url = url
        self.error: str | None = None
        self.recorded = 0  # cycles with per-cycle data
        self.capped = False
        self.counts: dict[str, int] = {}  # events drawn, by kind
        self.skipped: dict[str, int] = {}  # events after the cap, by kind
        self._rec = None

    # -- listener hooks (each guarded) --

    def start(self, context: dict[str, Any]) -> None:
        self._guard(self._start, context)

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        if self._rec is not None:
            self._guard(self._batch, cycle, batch, costs, rollout)

    def events(self, cycle: int, events: list) -> None:
        if self._rec is not None:
            self._guard(self._events, cycle, events)

    def target(self, label: str, cycle: int, cost: float) -> None:
        if self._rec is not None:
            self._guard(self._target, label, cycle, cost)

    def end(self, result: TrialResult) -> None:
        if self._rec is not None:
            self._guard(self._end, result)

    def _guard(self, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as err:  # a recording problem must not fail the trial
            self.error = f"{type(err).__name__}: {err}"
            warnings.warn(
                f"recording {self.path} stopped: {self.error}", RuntimeWarning, stacklevel=3
            )
            self._close()

    # -- start: stream, properties, static scene, blueprint --

    def _start(self, context: dict[str, Any]) -> None:
        import rerun as rr

        self._rr = rr
        spec: TrialSpec = context["spec"]
        parts = context["parts"]
        self.spec, self.parts = spec, parts
        self.space = parts.space
        self.targets = context.get("targets", [])
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.identity)
        sinks = [rr.FileSink(str(self.path))]
        if self.url:
            sinks.append(rr.GrpcSink(self.url))
        rec.set_sinks(*sinks)
        self._rec = rec
        cell = spec.cell
        rec.send_recording_name(
            f"{cell.scenario} {cell.label} {spec.searcher.label} trial {spec.trial}"
        )
        self.versions = plugin_versions(
            [parts.searcher, parts.heuristic, parts.simulator, parts.world]
        )
        rec.send_property(
            "hillbench",
            rr.AnyValues(
                suite=cell.suite,
                scenario=cell.scenario,
                cell=cell.label,
                cell_values=canonical(cell.cell),
                searcher=spec.searcher.label,
                searcher_options=canonical(spec.searcher.options),
                trial=spec.trial,
                seed=str(spec.seed),
                suite_seed=spec.suite_seed,
                identity=self.identity,
                space=canonical(cell.space),
                heuristic=cell.heuristic.label,
                simulator=cell.simulator.label,
                world=cell.world.label if cell.world else "",
                budget=cell.budget,
                max_cycles=self.max_cycles,
                versions=canonical(self.versions),
            ),
        )

        self._max = max(self.space.max_index, 1)
        self._ndim = self.space.ndim
        self._probe()
        self.best = math.inf
        self._best_logged_cycle = 0
        self._current: tuple[tuple[int, ...], float] | None = None
        self._pending: list[tuple[int, Any]] = []
        self._keep: dict[int, np.ndarray] = {}
        self._raw: list[tuple] = []  # (first cycle, rows, costs, decimated points or None)
        self._raw_rows = 0
        self._series_best = math.inf  # the best so far, as far as the cost/best rows go
        self._batch_end = -1
        self._last_flush = time.perf_counter()
        self._buf = {
            name: _Columns()
            for name in (
                "candidates",
                "paths",
                "cost",
                "best",
                "best_path",
                "best_point",
                "sweep",
                "moves",
                "restarts",
                "text",
                "reached",
                "land_best",
            )
        }

        # candidates drawn on the coloured Eq. 1 surface are white, to stand out from it
        self._on_surface = self.landscape is not None and self._ndim <= 2
        self._log_static()
        rec.send_blueprint(self._blueprint())
        self._text(
            0,
            f"{cell.scenario} [{cell.label}] {spec.searcher.label} trial "
            f"{spec.trial}, seed {spec.seed}, {self.space.n_config} configurations, "
            f"budget {cell.budget}",
            "INFO",
        )

    def _probe(self) -> None:
        """Evaluate random configurations once: the cost scale, and whether there are paths."""
        rng = np.random.default_rng([int(self.spec.seed) % 2**63, 0x7265636F7264])
        probe = self.space.sample(rng, PROBE_SIZE)
        costs, rollout = self.parts.evaluate(probe)
        costs = np.asarray(costs, dtype=np.float64)
        if rollout is None:
            rollout = self.parts.simulate(probe[:1])
        self.has_paths = getattr(rollout, "positions", None) is not None
        self.world = self.parts.world if hasattr(self.parts.world, "walls") else None
        known = [t.value for t in self.targets if np.isfinite(t.value)]
        self.landscape = self._landscape_values()
        lo = min([float(costs.min()), *known])
        z_hi = float(np.quantile(costs, 0.9))
        if self.landscape is not None:
            lo = min(lo, float(self.landscape[2].min()))
            z_hi = float(self.landscape[2].max())
        self.scale = CostScale(costs, lo, z_hi)
        self._plot_range = (lo - 0.03 * (z_hi - lo), float(np.quantile(costs, 0.75)))

    def _landscape_values(self):
        """Eq. 1's surface over dims 0 and 1 (a slice through ``d`` above 2 dims), or None."""
        h = self.parts.heuristic
        d = getattr(h, "d", None)
        if self.has_paths or d is None or self._ndim > 64:
            return None
        d = np.asarray(d, dtype=np.float64).reshape(-1)
        if d.shape != (self._ndim,):
            return None
        side = np.unique(
            np.round(
                np.linspace(0, self.space.max_index, min(self.space.n_per_dim, LANDSCAPE_SIDE))
            )
        )
        side = side.astype(np.int64)
        k = min(self._ndim, 2)
        grids = np.meshgrid(*([side] * k), indexing="ij")
        idx = np.stack([g.reshape(-1) for g in grids], axis=1)
        controls = np.tile(d, (len(idx), 1))
        controls[:, :k] = self.space.values(
            np.concatenate([idx, np.zeros((len(idx), self._ndim - k), np.int64)], axis=1)
        )[:, :k]
        costs = np.asarray(h.cost(Rollout(controls=controls)), dtype=np.float64)
        return side, idx, costs

    def _log_static(self) -> None:
        rr, rec = self._rr, self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("control", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if self.world is not None:
            self._log_world()
        # control space furniture
        if self._ndim >= 3:
            rec.log(
                "control/bounds",
                rr.Boxes3D(
                    centers=[0.5, 0.5, 0.5],
                    half_sizes=[0.5] * 3,
                    colors=[(120, 120, 130, 255)],
                    radii=0.002,
                ),
                static=True,
            )
        elif self._ndim == 1:
            rec.log(
                "control/axis",
                rr.LineStrips3D(
                    [[[0, 0, 0], [1, 0, 0]]], colors=[(120, 120, 130, 255)], radii=0.002
                ),
                static=True,
            )
        if self.landscape is not None:
            self._log_landscape()
        rec.log("control/candidates", rr.Points3D.from_fields(radii=[0.005]), static=True)
        rec.log(
            "control/sweep", rr.LineStrips3D.from_fields(colors=[SWEEP], radii=[0.002]), static=True
        )
        rec.log(
            "control/moves", rr.Arrows3D.from_fields(colors=[MOVE], radii=[0.0025]), static=True
        )
        rec.log(
            "control/restarts",
            rr.Points3D.from_fields(colors=[RESTART], radii=[0.012]),
            static=True,
        )
        rec.log("control/best", rr.Points3D.from_fields(colors=[BEST], radii=[0.018]), static=True)
        # cost plot styling
        rec.log(
            "cost/candidate",
            rr.SeriesPoints(
                colors=[(110, 150, 220)],
                markers=["circle"],
                marker_sizes=[1.0],
                names=["candidate cost"],
            ),
            static=True,
        )
        rec.log(
            "cost/best",
            rr.SeriesLines(colors=[BEST[:3]], widths=[2.5], names=["best so far"]),
            static=True,
        )
        rec.log(
            "cost/reached",
            rr.SeriesPoints(
                colors=[TARGET[:3]],
                markers=["diamond"],
                marker_sizes=[7.0],
                names=["target reached"],
            ),
            static=True,
        )
        for t in self.targets:
            path = f"cost/target/{safe_name(t.label)}"
            rec.log(
                path,
                rr.SeriesLines(
                    colors=[TARGET[:3]], widths=[1.0], names=[f"target {t.label} = {t.value:.4g}"]
                ),
                static=True,
            )
            rec.send_columns(
                path, [rr.TimeColumn(TIMELINE, sequence=[1])], rr.Scalars.columns(scalars=[t.value])
            )

    def _log_world(self) -> None:
        rr, rec, world = self._rr, self._rec, self.world
        xmin, ymin, xmax, ymax = (float(v) for v in world.bounds)
        span = max(xmax - xmin, ymax - ymin)
        self._wall_h = wall_h = WALL_HEIGHT
        mesh = wall_mesh(world.walls, wall_h)
        if mesh is not None:
            rec.log(
                "world/walls",
                rr.Mesh3D(
                    vertex_positions=mesh.vertices.astype(np.float32),
                    triangle_indices=mesh.faces.astype(np.uint32),
                    vertex_normals=mesh.vertex_normals.astype(np.float32),
                    albedo_factor=WALL,
                ),
                static=True,
            )
        pad = 0.02 * span
        quad = np.array(
            [
                [xmin - pad, ymin - pad, 0],
                [xmax + pad, ymin - pad, 0],
                [xmax + pad, ymax + pad, 0],
                [xmin - pad, ymax + pad, 0],
            ],
            np.float32,
        )
        rec.log(
            "world/ground",
            rr.Mesh3D(
                vertex_positions=quad,
                triangle_indices=[[0, 1, 2], [0, 2, 3]],
                vertex_normals=[[0, 0, 1]] * 4,
                albedo_factor=GROUND,
            ),
            static=True,
        )
        centre = getattr(world, "centreline", None)
        if centre is not None and len(centre) > 1:
            import shapely

            line = shapely.LineString(np.asarray(centre, dtype=np.float64)[:, :2])
            c = np.asarray(line.simplify(WALL_TOLERANCE).coords, dtype=np.float32)
            line = np.concatenate([c, np.full((len(c), 1), 0.001, np.float32)], axis=1)
            rec.log(
                "world/centreline",
                rr.LineStrips3D([line], colors=[(90, 90, 100, 255)], radii=0.0015),
                static=True,
            )
        x, y, heading = (float(v) for v in world.start)
        rec.log(
            "world/start",
            rr.Arrows3D(
                origins=[[x, y, 0.012]],
                vectors=[[0.12 * math.cos(heading), 0.12 * math.sin(heading), 0]],
                colors=[(255, 255, 255, 255)],
                radii=0.006,
                labels=["start"],
            ),
            static=True,
        )
        rec.log("world/candidates", rr.LineStrips3D.from_fields(radii=[0.0025]), static=True)
        rec.log(
            "world/best", rr.LineStrips3D.from_fields(colors=[BEST], radii=[0.006]), static=True
        )
        self._world_box = (xmin, ymin, xmax, ymax)

    def _log_landscape(self) -> None:
        """Eq. 1 as the "world" of a control-space scenario: its surface (or slice) in 3D.

        Up to 2 dimensions ``world/landscape`` lives in control-space coordinates (the control
        view shows it under the candidates); above 2 it is ``world/slice`` over (c1, c2).
        """
        rr, rec = self._rr, self._rec
        side, idx, costs = self.landscape
        u = idx / self._max
        z = self.scale.height(costs)
        # the surface is coloured by its own cost distribution: a slice is far cheaper than
        # random configurations of the whole space, which would all be one colour
        colours = CostScale(costs, float(costs.min()), float(costs.max())).colours(costs)
        surface = "world/landscape" if self._ndim <= 2 else "world/slice"
        if self._ndim == 1:
            pts = np.stack([u[:, 0], np.zeros_like(z), z], axis=1).astype(np.float32)
            rec.log(
                surface,
                rr.LineStrips3D([pts], colors=[(200, 200, 210, 255)], radii=0.002),
                static=True,
            )
        else:
            n = len(side)
            verts = np.stack([u[:, 0], u[:, 1], z], axis=1).astype(np.float32)
            i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
            a = (i * n + j).reshape(-1)
            tris = np.concatenate(
                [np.stack([a, a + n, a + n + 1], 1), np.stack([a, a + n + 1, a + 1], 1)]
            ).astype(np.uint32)
            rec.log(
                surface,
                rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, vertex_colors=colours),
                static=True,
            )
        h = self.parts.heuristic
        d = np.asarray(h.d, dtype=np.float64)
        d_index = getattr(h, "d_index", None)
        if d_index is not None:
            du = np.asarray(d_index, dtype=np.float64) / self._max
        else:
            lo = self.space.values(np.zeros(self._ndim))
            hi = self.space.values(np.full(self._ndim, self.space.max_index))
            du = (d - lo) / (hi - lo)
        zmin = float(self.scale.height(np.asarray(h.cost(Rollout(controls=d[None, :]))))[0])
        label = ["global minimum d"]
        top = max(zmin + 0.1, 0.4)
        # a pin from the minimum up above the surface, which would otherwise hide it
        foot = [du[0], du[1] if self._ndim > 1 else 0.0]
        pin = np.array([[foot + [zmin + 0.004], foot + [top]]], np.float32)
        rec.log(
            "world/minimum",
            rr.LineStrips3D(pin, colors=[TARGET], radii=0.004, labels=label),
            static=True,
        )
        if self._ndim <= 2:
            rec.log(
                "control/minimum",
                rr.LineStrips3D(pin, colors=[TARGET], radii=0.004, labels=label),
                static=True,
            )
        else:
            rec.log(
                "control/minimum",
                rr.Points3D(project(du[None, :]), colors=[TARGET], radii=0.016, labels=label),
                static=True,
            )
        rec.log(
            "world/best", rr.LineStrips3D.from_fields(colors=[BEST], radii=[0.005]), static=True
        )

    def _blueprint(self):
        """The layout: World, Control space, Cost, Events; the same views for every scenario.

        The viewer matches blueprints by application id, so every hillbench recording opened in
        one viewer shares the first one's blueprint: the views and entity paths are therefore
        the same for every kind of scenario, and only names, cameras and the plot range differ.
        """
        import rerun.blueprint as rrb

        rr = self._rr
        history = rrb.VisibleTimeRanges(
            timeline=TIMELINE,
            start=rr.TimeRangeBoundary.infinite(),
            end=rr.TimeRangeBoundary.cursor_relative(),
        )
        trail = rrb.VisibleTimeRanges(
            timeline=TIMELINE,
            start=rr.TimeRangeBoundary.cursor_relative(seq=-TRAIL + 1),
            end=rr.TimeRangeBoundary.cursor_relative(),
        )
        # cameras on the unit square (with a cost height) and on the unit cube
        eye_low = rrb.EyeControls3D(
            position=(0.62, -0.5, 1.35), look_target=(0.5, 0.45, 0.05), eye_up=(0, 0, 1)
        )
        eye_cube = rrb.EyeControls3D(
            position=(1.95, -1.15, 1.6), look_target=(0.5, 0.5, 0.45), eye_up=(0, 0, 1)
        )
        nd = self._ndim
        if nd <= 2:
            axes = "axes " + ", ".join(f"c{j + 1}" for j in range(nd)) + ", height = cost"
        elif nd == 3:
            axes = "axes c1, c2, c3"
        else:
            axes = "x, y, z = mean of c1,c4,.. / c2,c5,.. / c3,c6,.."
        control = rrb.Spatial3DView(
            origin="/control",
            contents=["$origin/**", "/world/landscape"],
            name=f"Control space, {nd}-D ({axes})",
            overrides={
                "/control/candidates": history,
                "/control/moves": history,
                "/control/restarts": history,
            },
            eye_controls=eye_low if nd <= 2 else eye_cube,
            line_grid=rrb.LineGrid3D(visible=False),
        )
        if self.world is not None:
            # look at the stretch of corridor the robot can reach: half a horizon ahead
            x, y, heading = (float(v) for v in self.world.start)
            segment = getattr(self.parts.simulator, "segment_length", PATH_REACH_PER_SEGMENT)
            reach = float(segment) * nd
            fx, fy = x + 0.5 * reach * math.cos(heading), y + 0.5 * reach * math.sin(heading)
            world_name = f"World: predicted paths of the last {TRAIL} candidates, best in red"
            eye = rrb.EyeControls3D(
                position=(fx, fy - 0.45 * reach, 0.95 * reach),
                look_target=(fx, fy, 0),
                eye_up=(0, 0, 1),
            )
        else:
            world_name = (
                "Eq. 1 cost landscape"
                if nd <= 2
                else "Eq. 1 slice through the minimum d over (c1, c2)"
            ) + ", best in red"
            eye = eye_low
        world = rrb.Spatial3DView(
            origin="/world",
            name=world_name,
            overrides={"/world/candidates": trail},
            eye_controls=eye,
            line_grid=rrb.LineGrid3D(visible=False),
        )
        lo, hi = self._plot_range
        every = rr.TimeRange(
            start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.infinite()
        )
        cost = rrb.TimeSeriesView(
            origin="/cost",
            name="Cost per cycle",
            axis_x=rrb.TimeAxis(view_range=every),
            axis_y=rrb.ScalarAxis(range=(lo, hi)),
            plot_legend=rrb.PlotLegend(corner="RightTop"),
        )
        events = rrb.TextLogView(
            origin="/events",
            name="Events",
            columns=rrb.TextLogColumns(text_log_columns=["LogLevel", "Body"]),
        )
        layout = rrb.Horizontal(
            rrb.Vertical(world, cost, row_shares=[3, 2]),
            rrb.Vertical(control, events, row_shares=[3, 2]),
            column_shares=[3, 2],
        )
        return rrb.Blueprint(
            layout,
            rrb.TimePanel(timeline=TIMELINE, state="expanded"),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
        )

    # -- per batch --

    def _u(self, rows: np.ndarray) -> np.ndarray:
        return np.asarray(rows, dtype=np.float64) / self._max

    def _points(self, rows: np.ndarray, costs: np.ndarray | None) -> np.ndarray:
        z = None
        if self._ndim <= 2:
            z = self.scale.height(costs) + 0.004 if costs is not None else 0.0
        return project(self._u(rows), z)

    def _decimate(self, positions: np.ndarray) -> np.ndarray:
        """Keep PATH_POINTS_PER_SEGMENT points per control segment (plus the start)."""
        n = positions.shape[1]
        keep = self._keep.get(n)
        if keep is None:
            p = min(n, PATH_POINTS_PER_SEGMENT * self._ndim + 1)
            keep = self._keep[n] = np.unique(np.round(np.linspace(0, n - 1, p)).astype(np.intp))
        return positions[:, keep, :2]

    def _paths(self, points: np.ndarray) -> np.ndarray:
        """3D paths (m, P, 3) float32 from decimated (m, P, 2) points, quantised."""
        out = np.empty((len(points), points.shape[1], 3), dtype=np.float32)
        out[..., :2] = np.round(points / PATH_QUANTUM) * PATH_QUANTUM
        out[..., 2] = PATH_HEIGHT
        return out

    def _positions(self, rows: np.ndarray, rollout, start: int, stop: int) -> np.ndarray:
        pos = getattr(rollout, "positions", None) if rollout is not None else None
        if pos is None:
            return np.asarray(self.parts.simulate(rows[start:stop]).positions)
        return np.asarray(pos[start:stop])

    def _batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        # Per batch only the raw rows are kept (and the path points decimated); colours,
        # projections, the best-so-far series and table paths are computed per chunk.
        n = len(costs)
        costs = np.asarray(costs, dtype=np.float64)
        room = n if self.max_cycles <= 0 else max(0, min(n, self.max_cycles - self.recorded))
        if self._pending:
            pending, self._pending = self._pending, []
            for at, ev in pending:
                self._draw_event(at, ev, cycle, batch, costs, room)
        if room:
            c = costs[:room]
            pos = getattr(rollout, "positions", None) if self.has_paths else None
            if pos is not None:
                pos = self._decimate(pos[:room])
            self._raw.append((cycle + 1, np.array(batch[:room]), c, pos))
            self._raw_rows += room
            bmin = float(c.min())
            if bmin < self.best:
                self.best = bmin
            self.recorded += room
            if self.max_cycles > 0 and self.recorded >= self.max_cycles and not self.capped:
                self.capped = True
                self._text(
                    cycle + room,
                    f"recording capped at {self.max_cycles} cycles: "
                    "candidates and search events stop here; the best cost, best path "
                    "and targets continue to the end",
                    "WARN",
                )
        if room < n:
            rest = costs[room:]
            run = np.minimum.accumulate(np.concatenate(([self.best], rest)))
            better = np.flatnonzero(run[1:] < run[:-1])
            if len(better):
                self._process_raw()  # keep every entity's rows in cycle order
                k = room + int(better[-1])  # only the last improvement of the batch gets a path
                cyc = cycle + 1 + room + better
                self._buf["best"].add(cyc, scalars=run[1:][better])
                self._buf["best_point"].add(
                    [cycle + 1 + k], positions=self._points(batch[k : k + 1], costs[k : k + 1])
                )
                self._best_on_slice([cycle + 1 + k], batch[k : k + 1], costs[k : k + 1])
                if self.has_paths:
                    pos = self._positions(batch, rollout, k, k + 1)
                    self._buf["best_path"].add(
                        [cycle + 1 + k], strips=self._paths(self._decimate(pos)) + _LIFT
                    )
                self.best = float(run[-1])
                self._series_best = self.best
                self._best_logged_cycle = int(cyc[-1])
        self._batch_end = cycle + n
        if self._raw_rows >= CHUNK_ROWS or (
            self.url and time.perf_counter() - self._last_flush > LIVE_FLUSH_S
        ):
            self._flush()

    def _process_raw(self) -> None:
        """Turn the buffered raw rows into entity columns, vectorised over the whole chunk."""
        if not self._raw:
            return
        raw, self._raw, self._raw_rows = self._raw, [], 0
        lens = np.array([len(r[2]) for r in raw])
        starts = np.array([r[0] for r in raw])
        cyc = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
        rows = np.concatenate([r[1] for r in raw])
        c = np.concatenate([r[2] for r in raw])
        run = np.minimum.accumulate(np.concatenate(([self._series_best], c)))
        best_col = run[1:]
        better = np.flatnonzero(best_col < run[:-1])
        self._series_best = float(run[-1])
        colours = self.scale.colours(c)
        pts = self._points(rows, c)
        shown = np.broadcast_to(ON_SURFACE, colours.shape) if self._on_surface else colours
        self._buf["candidates"].add(cyc, positions=pts, colors=shown)
        self._buf["cost"].add(cyc, scalars=c)
        self._buf["best"].add(cyc, scalars=best_col)
        if self.has_paths:
            missing = [i for i, r in enumerate(raw) if r[3] is None]
            if missing:  # costs from a table: simulate the paths in one batch per chunk
                sim = self._decimate(
                    np.asarray(
                        self.parts.simulate(np.concatenate([raw[i][1] for i in missing])).positions
                    )
                )
                start = 0
                filled = list(raw)
                for i in missing:
                    m = len(raw[i][2])
                    filled[i] = (*raw[i][:3], sim[start : start + m])
                    start += m
                raw = filled
            paths = self._paths(np.concatenate([r[3] for r in raw]))
            self._buf["paths"].add(cyc, strips=paths, colors=colours)
            if len(better):
                self._buf["best_path"].add(cyc[better], strips=paths[better] + _LIFT)
        if len(better):
            self._buf["best_point"].add(cyc[better], positions=pts[better])
            self._best_on_slice(cyc[better], rows[better], best_col[better])
            self._best_logged_cycle = int(cyc[better[-1]])

    def _best_on_slice(self, cycles, rows: np.ndarray, costs: np.ndarray) -> None:
        """Eq. 1: a red pin at the best configuration on the landscape (over (c1, c2) above 2
        dims), tall enough to show above the hills around it."""
        if self.landscape is None:
            return
        if self._ndim <= 2:
            foot = self._points(rows, costs)
        else:
            u = self._u(rows)
            foot = np.stack([u[:, 0], u[:, 1], self.scale.height(costs) + 0.004], axis=1)
        top = foot.copy()
        top[:, 2] = np.maximum(foot[:, 2] + 0.08, 0.3)
        pins = np.stack([foot, top], axis=1).astype(np.float32)
        self._buf["land_best"].add(cycles, strips=pins)

    # -- events --

    def _events(self, at: int, events: list) -> None:
        # Events wait for the next batch: those collected after ask() announce it (a sweep
        # needs its rows), those collected after tell() (moves) are drawn at ``at``.
        self._pending.extend((at, ev) for ev in events)

    def _count(self, kind: str, drawn: bool) -> bool:
        bucket = self.counts if drawn else self.skipped
        bucket[kind] = bucket.get(kind, 0) + 1
        return drawn

    def _draw_event(self, at: int, ev, cycle: int | None, batch, costs, room: int) -> None:
        """Draw one event. ``batch`` is the batch the event announces (ask events), else None."""
        kind, data = ev.kind, ev.data
        capped = self.max_cycles > 0 and self.recorded >= self.max_cycles
        if kind == "exhausted":
            self._count(kind, True)
            self._text(at, "searcher exhausted: every configuration has been proposed", "INFO")
            return
        if capped and (batch is None or room == 0):
            self._count(kind, False)
            return
        # a move concludes the batch that ended at ``at``; the others announce the next one
        t = at if kind == "move" or batch is None else at + 1
        if kind == "restart":
            idx = np.asarray(data.get("at", []), dtype=np.int64).reshape(1, -1)
            cost = None
            if batch is not None and len(batch) and np.array_equal(batch[0], idx[0]):
                cost = float(costs[0])
            self._current = (tuple(idx[0].tolist()), cost if cost is not None else math.nan)
            pos = self._points(idx, np.array([cost]) if cost is not None else None)
            self._buf["restarts"].add([t], positions=pos)
            n = self.counts.get("restart", 0) + 1
            extra = f" (cost {cost:.4g})" if cost is not None else ""
            self._text(t, f"restart #{n} at {idx[0].tolist()}{extra}", "DEBUG")
        elif kind == "sweep":
            if batch is None:  # a sweep announced after tell(): nothing to draw it against
                self._count(kind, False)
                return
            src = np.asarray(data["src"], dtype=np.int64).reshape(1, -1)
            off, n = int(data.get("offset", 0)), int(data.get("n", 0))
            nb = batch[off : off + n]
            if len(nb) == 0:
                self._count(kind, False)
                return
            src_cost = None
            if self._current is not None and self._current[0] == tuple(src[0].tolist()):
                src_cost = self._current[1]
            a = self._points(
                src,
                np.array([src_cost]) if src_cost is not None and np.isfinite(src_cost) else None,
            )
            b = self._points(nb, costs[off : off + n])
            strips = np.stack([np.repeat(a, len(b), axis=0), b], axis=1)
            self._buf["sweep"].add([t + off], strips=strips, lengths=len(b))
        elif kind == "move":
            src = np.asarray(data["src"], dtype=np.int64).reshape(1, -1)
            dst = np.asarray(data["dst"], dtype=np.int64).reshape(1, -1)
            dcost = data.get("cost")
            scost = (
                self._current[1]
                if (self._current is not None and self._current[0] == tuple(src[0].tolist()))
                else None
            )
            a = self._points(
                src, np.array([scost]) if scost is not None and np.isfinite(scost) else None
            )
            b = self._points(dst, np.array([dcost]) if dcost is not None else None)
            self._buf["moves"].add([t], origins=a, vectors=b - a)
            self._current = (
                tuple(dst[0].tolist()),
                float(dcost) if dcost is not None else math.nan,
            )
        elif kind == "level":
            self._text(
                t,
                f"grid refinement level {data.get('level')}: "
                f"{data.get('divisions')} divisions, {data.get('points')} grid points",
                "INFO",
            )
        else:
            self._text(t, f"{kind}: {json.dumps(data, default=str)}", "DEBUG")
        self._count(kind, True)

    def _text(self, cycle: int, text: str, level: str) -> None:
        self._buf["text"].add([cycle], text=text, level=level)

    def _target(self, label: str, cycle: int, cost: float) -> None:
        self._buf["reached"].add([cycle], scalars=np.array([cost]))
        self._text(cycle, f"target {label} reached at cycle {cycle} (cost {cost:.6g})", "INFO")

    # -- the end --

    def _end(self, result: TrialResult) -> None:
        self._process_raw()
        if self._pending:
            pending, self._pending = self._pending, []
            for at, ev in pending:
                self._draw_event(at, ev, None, None, None, 0)
        rr, rec = self._rr, self._rec
        if (
            np.isfinite(result.best_cost)
            and result.cycles > self._best_logged_cycle
            and (self.capped or self.recorded < result.cycles)
        ):
            self._buf["best"].add([result.cycles], scalars=np.array([result.best_cost]))
        reached = ", ".join(
            f"{t.label} at {t.cycles}" if t.cycles is not None else f"{t.label} not reached"
            for t in result.targets.values()
        )
        self._text(
            result.cycles,
            f"finished after {result.cycles} cycles ({result.distinct} "
            f"distinct), best cost {result.best_cost:.6g}; targets: "
            f"{reached}",
            "INFO",
        )
        if self.skipped:
            skipped = ", ".join(f"{v} {k}" for k, v in sorted(self.skipped.items()))
            self._text(result.cycles, f"not drawn after the cap: {skipped}", "INFO")
        for t in self.targets:
            rec.send_columns(
                f"cost/target/{safe_name(t.label)}",
                [rr.TimeColumn(TIMELINE, sequence=[max(result.cycles, 1)])],
                rr.Scalars.columns(scalars=[t.value]),
            )
        self._flush()
        rec.send_property(
            "result",
            rr.AnyValues(
                cycles=result.cycles,
                recorded_cycles=self.recorded,
                capped=self.capped,
                best_cost=float(result.best_cost),
                distinct=result.distinct,
                exhausted=bool(result.exhausted),
                targets=canonical({k: [t.value, t.cycles] for k, t in result.targets.items()}),
                events=canonical(self.counts),
                events_after_cap=canonical(self.skipped),
            ),
        )
        self._close()

    def _close(self) -> None:
        rec, self._rec = self._rec, None
        if rec is not None:
            try:
                rec.flush()
                rec.disconnect()
            except Exception as err:  # noqa: BLE001 - closing must not fail a trial either
                self.error = self.error or f"{type(err).__name__}: {err}"

    # -- sending --

    def _flush(self) -> None:
        rr, rec = self._rr, self._rec
        self._last_flush = time.perf_counter()
        self._process_raw()

        def send(name: str, entity: str, make) -> None:
            buf = self._buf[name]
            if not len(buf):
                return
            cycles, parts = buf.take()
            rec.send_columns(entity, [rr.TimeColumn(TIMELINE, sequence=cycles)], make(parts))

        cat = np.concatenate
        send(
            "candidates",
            "control/candidates",
            lambda p: rr.Points3D.columns(positions=cat(p["positions"]), colors=cat(p["colors"])),
        )
        send("cost", "cost/candidate", lambda p: rr.Scalars.columns(scalars=cat(p["scalars"])))
        send("best", "cost/best", lambda p: rr.Scalars.columns(scalars=cat(p["scalars"])))
        send("reached", "cost/reached", lambda p: rr.Scalars.columns(scalars=cat(p["scalars"])))
        send(
            "paths",
            "world/candidates",
            lambda p: rr.LineStrips3D.columns(strips=cat(p["strips"]), colors=cat(p["colors"])),
        )
        send("best_path", "world/best", lambda p: rr.LineStrips3D.columns(strips=cat(p["strips"])))
        send(
            "best_point",
            "control/best",
            lambda p: rr.Points3D.columns(positions=cat(p["positions"])),
        )
        send(
            "land_best",
            "world/best",
            lambda p: rr.LineStrips3D.columns(strips=cat(p["strips"])),
        )
        send(
            "restarts",
            "control/restarts",
            lambda p: rr.Points3D.columns(positions=cat(p["positions"])),
        )
        send(
            "moves",
            "control/moves",
            lambda p: rr.Arrows3D.columns(origins=cat(p["origins"]), vectors=cat(p["vectors"])),
        )
        send(
            "sweep",
            "control/sweep",
            lambda p: rr.LineStrips3D.columns(strips=cat(p["strips"])).partition(
                np.asarray(p["lengths"])
            ),
        )
        send("text", "events", lambda p: rr.TextLog.columns(text=p["text"], level=p["level"]))


def wall_mesh(walls, height: float, tolerance: float = WALL_TOLERANCE):
    """A trimesh of the wall polygons extruded to ``height`` (None when there are no walls).

    The outlines are first simplified within ``tolerance`` metres (invisible at any sensible
    zoom, and it shrinks the mesh some twenty times); shapely then triangulates them
    (constrained Delaunay, so holes and concave outlines are respected) and trimesh extrudes
    the triangulation, with side walls along its boundary edges.
    """
    import shapely
    import trimesh

    polys = list(getattr(walls, "geoms", [walls]))
    meshes = []
    for poly in polys:
        if poly.is_empty or poly.area <= 0:
            continue
        if tolerance > 0:
            poly = poly.simplify(tolerance, preserve_topology=True)
        tris = shapely.constrained_delaunay_triangles(poly)
        coords = []
        for tri in getattr(tris, "geoms", []):
            ring = np.asarray(tri.exterior.coords)[:3]
            coords.append(ring)
        if not coords:
            continue
        pts = np.concatenate(coords)
        verts, inverse = np.unique(np.round(pts, 9), axis=0, return_inverse=True)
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
    return trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]


# --- reading recordings back (hillbench recordings / view) ------------------------------------


def read_properties(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording properties of an ``.rrd`` file: ``{"hillbench": {...}, "result": {...}}``.

    Values come back as plain Python scalars. A file without a footer (a trial that died while
    recording) is streamed instead of read through its manifest.
    """
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    try:
        stream = reader.store().stream()
    except Exception:  # no manifest: stream the file
        stream = rr.chunk.RrdReader(str(path)).stream()
    out: dict[str, dict[str, Any]] = {}
    for chunk in stream.filter(content="/__properties/**").to_chunks():
        name = chunk.entity_path.removeprefix("/__properties").strip("/") or "recording"
        batch = chunk.to_record_batch()
        props = out.setdefault(name, {})
        for i, field in enumerate(batch.schema):
            if field.name.startswith("rerun."):
                continue
            value = batch.column(i).to_pylist()[-1]
            if isinstance(value, list) and len(value) == 1:
                value = value[0]
            props[field.name.split(":")[-1]] = value
    return out


def find_recordings(root: str | Path) -> list[Path]:
    """Every ``.rrd`` below ``root``, newest first."""
    root = Path(root)
    if root.is_file():
        return [root]
    files = [p for p in root.rglob("*.rrd") if p.is_file()]
    return sorted(files, key=lambda p: (p.stat().st_mtime, str(p)), reverse=True)
