"""The trial recorder: a :class:`~harness.engine.loop.TrialListener` writing a trial to ``.rrd``.

Per-cycle data is buffered raw and turned into columns per chunk of CHUNK_ROWS cycles, sent with
``send_columns`` (never one call per cycle). After ``max_cycles`` recorded cycles the per-cycle
data and the search events stop; the best cost, the best path and the target markers stay exact
to the end, and the recording says it was capped (an ``events`` line and ``result.capped``).
What the world looks like comes from the plugins' ``scene()`` (``harness.scene``); the recorder
reads no other attribute of a plugin.
"""

from __future__ import annotations

import functools
import importlib.metadata
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from harness.engine.loop import TrialListener
from harness.recording import blueprint, memo
from harness.recording.columns import CHUNK_ROWS, LIVE_FLUSH_S, Columns, Rows, column, send
from harness.recording.drawn_paths import (  # the path constants are re-exported (drive.py)
    PATH_HEIGHT,  # noqa: F401
    PATH_POINTS_PER_SEGMENT,  # noqa: F401
    ArcGrid,
    arc_points,
    exact_arcs,
    kept_points,
    quantised,
)
from harness.recording.guard import DEFAULT_MAX_CYCLES, GuardedRecording
from harness.recording.scene import TIMELINE, log_scene, open_stream, plugin_scene
from harness.recording.style import (
    AXIS,
    BEST,
    CANDIDATE,
    MINIMUM,
    MOVE,
    PARALLEL_LIMIT,
    REACHED,
    RESTART,
    SWEEP,
    CostScale,
    parallel_x,
    polylines,
    project,
    target_colour,
)
from harness.results import TrialResult
from harness.scene import Scene
from harness.specs import TrialSpec, canonical, path_stem

#: Random configurations evaluated once per recording to fix the colour and height scales.
PROBE_SIZE = 256
#: Most vertices per side of a landscape mesh.
LANDSCAPE_SIDE = 129
ON_SURFACE = 0xEBEBEBFF  # (235, 235, 235, 255)
#: Walls are a low relief (``harness.scene`` users choose), paths run just above them.
WALL_HEIGHT = 0.02
#: The best path is drawn a little above the candidates' paths.
_LIFT = np.array([0.0, 0.0, 0.008], dtype=np.float32)


@functools.lru_cache(maxsize=1)
def _distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


@functools.lru_cache(maxsize=256)
def _version(dist: str) -> str | None:
    """A distribution's version, read once per process (it reads the metadata files)."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def plugin_versions(objects: list[Any]) -> dict[str, str]:
    """Distribution versions of the modules that built these plugin objects, plus rerun's."""
    dists = [
        dist
        for obj in objects
        if obj is not None
        for dist in _distributions().get(type(obj).__module__.split(".")[0], [])
    ]
    out = {d: v for d in [*dists, "rerun-sdk", "numpy"] if (v := _version(d)) is not None}
    return dict(sorted(out.items()))


# --- the recorder -----------------------------------------------------------------------------

_BUFFERS = (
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


class TrialRecorder(GuardedRecording, TrialListener):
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
        super().__init__(path, identity, max_cycles, url)
        self.capped = False
        self.counts: dict[str, int] = {}  # events drawn, by kind
        self.skipped: dict[str, int] = {}  # events after the cap, by kind

    # -- listener hooks (each guarded) --

    def start(self, context: dict[str, Any]) -> None:
        self._guard(self._start, context)

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        if self._rec is not None:
            try:  # _guard inlined: this is called once per batch
                self._batch(cycle, batch, costs, rollout)
            except Exception as err:  # noqa: BLE001 - a recording problem must not fail a trial
                self._stop(err)

    def events(self, cycle: int, events: list) -> None:
        # Events wait for the next batch: those collected after ask() announce it (a sweep
        # needs its rows), those collected after tell() (moves) are drawn at ``cycle``.
        # ``pop_events()`` hands over its list (it starts a new one), so it is kept as is.
        if self._rec is not None:
            self._pending.append((cycle, events))

    def target(self, label: str, cycle: int, cost: float) -> None:
        if self._rec is not None:
            self._guard(self._target, label, cycle, cost)

    def end(self, result: TrialResult) -> None:
        if self._rec is not None:
            self._guard(self._end, result)
        self._report(result)  # closed, checked; a failure noted on the result

    # -- start: stream, properties, static scene, blueprint --

    def _start(self, context: dict[str, Any]) -> None:
        import rerun as rr

        self._rr = rr
        spec: TrialSpec = context["spec"]
        parts = context["parts"]
        self.spec, self.parts = spec, parts
        self.space = parts.space
        self.targets = context.get("targets", [])
        self._max = max(self.space.max_index, 1)
        self._ndim = self.space.ndim
        self._parallel = self._ndim > PARALLEL_LIMIT
        self._scene_key = memo.scene_key(spec, parts)
        self.scene, found = memo.SCENES.get(self._scene_key, lambda: _new_scene(parts))
        problems = list(found)
        self._probe()
        self.kind = blueprint.layout_kind(
            bool(self.scene.items), self.landscape is not None, self._ndim
        )
        cell = spec.cell
        rec = open_stream(
            self.path,
            self.identity,
            self.url,
            application_id=blueprint.application_id(self.kind),
            name=f"{cell.scenario} {cell.label} {spec.searcher.label} trial {spec.trial}",
        )
        self._opened(rec)
        self.versions = plugin_versions(
            [parts.searcher, parts.heuristic, parts.simulator, parts.world]
        )
        self._send_properties(rec, spec)
        self._reset_state()
        # candidates drawn on the coloured Eq. 1 surface are white, to stand out from it
        self._on_surface = self.landscape is not None and self._ndim <= 2
        self._log_static()
        self._send_blueprint(rec)
        self._text(
            0,
            f"{spec.searcher.label} trial {spec.trial}, seed {spec.seed}: "
            f"{self.space.n_config} configurations, budget {cell.budget}",
            "INFO",
        )
        for text in problems:
            self._text(0, text, "WARN")

    def _send_properties(self, rec, spec: TrialSpec) -> None:
        """The trial's identity as the recording's ``hillbench`` property."""
        rr, cell = self._rr, spec.cell
        rec.send_property(
            "hillbench",
            rr.AnyValues(
                **self._identity_properties(spec),
                cell_values=canonical(cell.cell),
                searcher_options=canonical(spec.searcher.options),
                suite_seed=spec.suite_seed,
                space=canonical(cell.space),
                heuristic=cell.heuristic.label,
                simulator=cell.simulator.label,
                world=cell.world.label if cell.world else "",
                budget=cell.budget,
                layout=self.kind,
                versions=canonical(self.versions),
            ),
        )

    def _reset_state(self) -> None:
        """The per-trial drawing state: best so far, pending events, buffers, cap."""
        self.best = math.inf
        self._best_logged_cycle = 0
        self._current: tuple[list[int] | None, float] = (None, math.nan)  # the climber's
        self._pending: list[tuple[int, Any]] = []
        self._keep: dict[int, np.ndarray] = {}
        # the chunk's batches, as parallel lists (few objects for the garbage collector: a
        # recording keeps a chunk alive, and one tuple a row or an event made Python's collector
        # run through the whole heap every few trials): first cycles, rows, costs, decimated
        # points (None: to be made)
        self._raw_start: list[int] = []
        self._raw_batch: list[np.ndarray] = []
        self._raw_costs: list[np.ndarray] = []
        self._raw_pos: list[np.ndarray | None] = []
        self._raw_rows = 0
        self._series_best = math.inf  # the best so far, as far as the cost/best rows go
        self._left = self.max_cycles if self.max_cycles > 0 else math.inf  # cycles to the cap
        self._last_flush = time.perf_counter()
        self._buf = {name: Rows() if name == "text" else Columns() for name in _BUFFERS}
        self._drawn: dict[str, list] = {"restart": [], "sweep": []}
        # moves, flat: their cycles, source and destination index vectors end to end, costs
        self._moves: tuple[list, list, list, list, list] = ([], [], [], [], [])
        self._later: list[tuple[int, str, str]] = []  # event lines, sent with their markers

    def _send_blueprint(self, rec) -> None:
        layout = {
            "ndim": self._ndim,
            "world_name": self._world_name(),
            "frame": self.scene.frame,
            "plot_range": self._plot_range,
            "has_landscape": self.landscape is not None,
        }
        key = canonical(layout)
        blueprint.send(
            rec, memo.BLUEPRINTS.get(key, lambda: blueprint.logged(blueprint.build(**layout)))
        )

    def _world_name(self) -> str:
        if self.scene.items:
            return (
                f"World: predicted paths of the last {blueprint.TRAIL} candidates, best in red"
                if self.has_paths
                else "World"
            )
        if self.landscape is not None:
            title = self.scene.landscape.title
            if len(self._land_axes) == self._ndim:
                return f"{title}, best in red"
            names = ", ".join(f"c{a + 1}" for a in self._land_axes)
            through = self.scene.landscape.label or "a point"
            return f"{title}: slice through {through} over ({names}), best in red"
        return "World (nothing to draw: no plugin describes a scene)"

    def _probe(self) -> None:
        """Evaluate random configurations once: the cost scale, and whether there are paths."""
        rng = np.random.default_rng([int(self.spec.seed) % 2**63, 0x7265636F7264])
        probe = self.space.sample(rng, PROBE_SIZE)
        costs, rollout = self.parts.evaluate(probe)
        costs = np.asarray(costs, dtype=np.float64)
        if rollout is None:
            rollout = self.parts.simulate(probe[:1])
        self.has_paths = getattr(rollout, "positions", None) is not None
        self._arcs = exact_arcs(self.parts.simulator, self._ndim) if self.has_paths else None
        self._grid = None
        if self._arcs is not None and ArcGrid.fits(self.space):
            self._grid = ArcGrid(
                self._arcs, self.space, kept_points(len(self._arcs.travel), self._ndim)
            )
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
        """The heuristic's landscape (``Scene.landscape``) on the grid: its axes' index
        values, the index rows, the costs; None when there is none to draw."""
        land = self.scene.landscape
        if land is None or self._ndim > 64:
            return None
        through = np.asarray(land.through, dtype=np.float64).reshape(-1)
        axes = tuple(a for a in land.axes if 0 <= a < self._ndim)[:2]
        if through.shape != (self._ndim,) or not axes:
            return None
        self._land_axes = axes
        side = np.unique(
            np.round(
                np.linspace(0, self.space.max_index, min(self.space.n_per_dim, LANDSCAPE_SIDE))
            )
        ).astype(np.int64)
        grids = np.meshgrid(*([side] * len(axes)), indexing="ij")
        idx = np.stack([g.reshape(-1) for g in grids], axis=1)
        full = np.zeros((len(idx), self._ndim), np.int64)
        full[:, list(axes)] = idx
        controls = np.tile(through, (len(idx), 1))
        controls[:, list(axes)] = self.space.values(full)[:, list(axes)]
        costs = self._cost_of(controls)
        lo = self.space.values(np.zeros((1, self._ndim), np.int64))[0]
        hi = self.space.values(np.full((1, self._ndim), self.space.max_index, np.int64))[0]
        span = np.where(hi != lo, hi - lo, 1.0)
        self._through_u = (through - lo) / span
        self._through_cost = float(self._cost_of(through[None, :])[0])
        return side, idx, costs

    def _cost_of(self, controls: np.ndarray) -> np.ndarray:
        """Costs of physical controls, through the trial's simulator and heuristic."""
        rollout = self.parts.simulator.rollout(controls)
        return np.asarray(self.parts.heuristic.cost(rollout), dtype=np.float64)

    def _log_static(self) -> None:
        """The static entities, as the last recording of the same scene, instance and
        targets sent them (:data:`memo.STATICS`), else made here."""
        key = (
            self._scene_key,
            self.parts.evaluation.mode if self.parts.evaluation is not None else None,
            canonical([[t.label, t.value] for t in self.targets]),
        )
        memo.STATICS.get(key, self._static_calls).replay(self._rec)

    def _static_calls(self) -> memo.Calls:
        rec, self._rec = self._rec, memo.Calls()
        try:
            self._draw_static()
            return self._rec
        finally:
            self._rec = rec

    def _draw_static(self) -> None:
        rr, rec = self._rr, self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_scene(rec, self.scene, "world")
        if self.has_paths:
            rec.log("world/candidates", rr.LineStrips3D.from_fields(radii=[0.0025]), static=True)
            rec.log(
                "world/best",
                rr.LineStrips3D.from_fields(colors=[BEST], radii=[0.006]),
                static=True,
            )
        if self._parallel:
            self._log_parallel_axes()
        else:
            self._log_control_space()
        if self.landscape is not None:
            self._log_landscape()
        self._log_cost_styles()

    def _log_control_space(self) -> None:
        """The control space as a 1-3D box: its bounds, and the styles of what is drawn in it."""
        rr, rec = self._rr, self._rec
        rec.log("control", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if self._ndim == 3:
            rec.log(
                "control/bounds",
                rr.Boxes3D(
                    centers=[0.5, 0.5, 0.5], half_sizes=[0.5] * 3, colors=[AXIS], radii=0.002
                ),
                static=True,
            )
        elif self._ndim == 1:
            rec.log(
                "control/axis",
                rr.LineStrips3D([[[0, 0, 0], [1, 0, 0]]], colors=[AXIS], radii=0.002),
                static=True,
            )
        rec.log("control/candidates", rr.Points3D.from_fields(radii=[0.005]), static=True)
        rec.log(
            "control/sweep",
            rr.LineStrips3D.from_fields(colors=[SWEEP], radii=[0.002]),
            static=True,
        )
        rec.log(
            "control/moves",
            rr.Arrows3D.from_fields(colors=[MOVE], radii=[0.0025]),
            static=True,
        )
        rec.log(
            "control/restarts",
            rr.Points3D.from_fields(colors=[RESTART], radii=[0.012]),
            static=True,
        )
        rec.log("control/best", rr.Points3D.from_fields(colors=[BEST], radii=[0.018]), static=True)

    def _log_cost_styles(self) -> None:
        """The cost plot's series styles, and one line per target."""
        rr, rec = self._rr, self._rec
        rec.log(
            "cost/candidate",
            rr.SeriesPoints(
                colors=[CANDIDATE[:3]],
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
                colors=[REACHED[:3]],
                markers=["diamond"],
                marker_sizes=[6.0],
                names=["target reached"],
            ),
            static=True,
        )
        for k, t in enumerate(self.targets):
            path = f"cost/target/{path_stem(t.label)}"
            rec.log(
                path,
                rr.SeriesLines(
                    colors=[target_colour(k)[:3]],
                    widths=[1.2],
                    names=[f"target {t.label} = {t.value:.4g}"],
                ),
                static=True,
            )
            rec.send_columns(
                path, [rr.TimeColumn(TIMELINE, sequence=[1])], rr.Scalars.columns(scalars=[t.value])
            )

    def _log_parallel_axes(self) -> None:
        """Parallel coordinates: one vertical axis per dimension, labelled c1, c2, ..."""
        rr, rec = self._rr, self._rec
        xs = parallel_x(self._ndim)
        axes = [[[x, 0.0], [x, 1.0]] for x in xs]
        rec.log("control/axes", rr.LineStrips2D(axes, colors=[AXIS], radii=0.003), static=True)
        rec.log(
            "control/axis_labels",
            rr.Points2D(
                [[x, 1.07] for x in xs],
                radii=0.001,
                colors=[AXIS],
                labels=[f"c{j + 1}" for j in range(self._ndim)],
                show_labels=True,
            ),
            static=True,
        )
        rec.log("control/candidates", rr.LineStrips2D.from_fields(radii=[0.004]), static=True)
        rec.log(
            "control/restarts",
            rr.LineStrips2D.from_fields(colors=[RESTART], radii=[0.006]),
            static=True,
        )
        rec.log(
            "control/moves",
            rr.LineStrips2D.from_fields(colors=[MOVE], radii=[0.007]),
            static=True,
        )
        rec.log(
            "control/best", rr.LineStrips2D.from_fields(colors=[BEST], radii=[0.012]), static=True
        )

    def _log_landscape(self) -> None:
        """The heuristic's landscape as the "world" of a scenario without one: its surface
        over one or two dimensions (``world/landscape`` when those are all the dimensions, in
        control-space coordinates, shown under the candidates too; else ``world/slice``)."""
        rr, rec = self._rr, self._rec
        side, idx, costs = self.landscape
        u = idx / self._max
        z = self.scale.height(costs)
        # the surface is coloured by its own cost distribution: a slice is far cheaper than
        # random configurations of the whole space, which would all be one colour
        colours = CostScale(costs, float(costs.min()), float(costs.max())).colours(costs)
        surface = "world/landscape" if self._ndim <= 2 else "world/slice"
        if u.shape[1] == 1:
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
        self._log_landscape_point()

    def _log_landscape_point(self) -> None:
        """The landscape's marked point (``Scene.landscape.through``): a labelled pin on the
        surface, and its marker in the control view."""
        rr, rec = self._rr, self._rec
        du = self._through_u
        zmin = float(self.scale.height(np.array([self._through_cost]))[0])
        label = [self.scene.landscape.label] if self.scene.landscape.label else None
        top = max(zmin + 0.1, 0.4)
        # a pin from the marked point up above the surface, which would otherwise hide it
        axes = self._land_axes
        foot = [du[axes[0]], du[axes[1]] if len(axes) > 1 else 0.0]
        pin = np.array([[foot + [zmin + 0.004], foot + [top]]], np.float32)
        # the label above the pin's top, never over the pins (the red best one may share d)
        above = [[*foot, top + 0.05]]

        def labelled_pin(entity: str) -> None:
            rec.log(entity, rr.LineStrips3D(pin, colors=[MINIMUM], radii=0.004), static=True)
            if label:
                rec.log(
                    f"{entity}/label",
                    rr.Points3D(
                        above, colors=[MINIMUM], radii=0.001, labels=label, show_labels=True
                    ),
                    static=True,
                )

        labelled_pin("world/minimum")
        if self._ndim <= 2:
            labelled_pin("control/minimum")
        elif self._parallel:
            rec.log(
                "control/minimum",
                rr.LineStrips2D(
                    polylines(du[None, :]), colors=[MINIMUM], radii=0.006, labels=label
                ),
                static=True,
            )
        else:  # the cube: the marker under the best point's (smaller), its label above it
            at = project(du[None, :])
            rec.log("control/minimum", rr.Points3D(at, colors=[MINIMUM], radii=0.011), static=True)
            if label:
                rec.log(
                    "control/minimum/label",
                    rr.Points3D(
                        at + np.float32([0.0, 0.0, 0.09]),
                        colors=[MINIMUM],
                        radii=0.001,
                        labels=label,
                        show_labels=True,
                    ),
                    static=True,
                )
        # the best pin is thicker than the minimum's: a trial that ends at d still shows red
        rec.log(
            "world/best", rr.LineStrips3D.from_fields(colors=[BEST], radii=[0.008]), static=True
        )

    # -- per batch --

    def _u(self, rows: np.ndarray) -> np.ndarray:
        return np.asarray(rows, dtype=np.float64) / self._max

    def _points(self, rows: np.ndarray, costs: np.ndarray | None) -> np.ndarray:
        """Where configurations are drawn in the control view: 3-D points (up to 3 dims) or
        parallel-coordinate polylines (m, ndim, 2)."""
        if self._parallel:
            return polylines(self._u(rows))
        z = None
        if self._ndim <= 2:
            z = self.scale.height(costs) + 0.004 if costs is not None else 0.0
        return project(self._u(rows), z)

    def _simulate_paths(self, rows: np.ndarray) -> np.ndarray:
        """Drawn paths (:meth:`_paths`) of rows the trial did not simulate (table or separable
        costs): each distinct configuration of the chunk once (a hill climber revisits many),
        placed by the simulator's exact arcs when it declares them, else simulated."""
        if self._grid is not None:
            return self._grid.paths(rows)
        if self.space.flat_fits:
            _, first, inverse = np.unique(
                self.space.flat(rows), return_index=True, return_inverse=True
            )
            distinct = rows[first]
        else:
            distinct, inverse = np.unique(rows, axis=0, return_inverse=True)
        if self._arcs is not None:
            return self._arc_paths(distinct)[inverse.reshape(-1)]
        points = self._decimate(np.asarray(self.parts.simulate(distinct).positions))
        return self._paths(points)[inverse.reshape(-1)]

    def _arc_paths(self, rows: np.ndarray) -> np.ndarray:
        """Drawn paths of distinct ``rows``, placed by the simulator's exact arcs."""
        keep = self._kept(len(self._arcs.travel))
        return self._paths(arc_points(self._arcs, self.space.values(rows), keep))

    def _kept(self, n: int) -> np.ndarray:
        """The drawn points of a rollout of ``n`` points (:func:`paths.kept_points`)."""
        keep = self._keep.get(n)
        if keep is None:
            keep = self._keep[n] = kept_points(n, self._ndim)
        return keep

    def _decimate(self, positions: np.ndarray) -> np.ndarray:
        """Keep PATH_POINTS_PER_SEGMENT points per control segment (plus the start)."""
        return positions[:, self._kept(positions.shape[1]), :2]

    def _paths(self, points: np.ndarray) -> np.ndarray:
        """3D paths (m, P, 3) float32 from decimated (m, P, 2) points, quantised."""
        return quantised(points)

    def _positions(self, rows: np.ndarray, rollout, start: int, stop: int) -> np.ndarray:
        pos = getattr(rollout, "positions", None) if rollout is not None else None
        if pos is None:
            return np.asarray(self.parts.simulate(rows[start:stop]).positions)
        return np.asarray(pos[start:stop])

    def _batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        # Per batch the raw rows are kept (and the path points decimated), and the events that
        # announced them collected as plain numbers; colours, projections, the best-so-far
        # series, the events' markers and table paths are computed per chunk, vectorised.
        n = len(costs)
        left = self._left
        room = n if n <= left else max(0, int(left))
        groups = self._pending
        if groups:
            self._pending = []
        if room:
            pos = None
            if rollout is not None and self.has_paths:
                pos = getattr(rollout, "positions", None)
                if pos is not None:
                    pos = self._decimate(pos[:room] if room < n else pos)
            if groups:  # drawn now, from the rows of the chunk as they will be
                whole = np.asarray(costs, dtype=np.float64)
                self._draw_groups(groups, batch, whole, room, self._raw_rows, capped=False)
            # the searcher may reuse its array; the costs are the loop's own
            self._raw_start.append(cycle + 1)
            self._raw_batch.append(batch.copy() if room == n else batch[:room].copy())
            self._raw_costs.append(costs if room == n else costs[:room])
            self._raw_pos.append(pos)
            self._raw_rows += room
            self.recorded += room
            self._left = left - room
            if self._left <= 0 and not self.capped:
                self.capped = True
                self._text(
                    cycle + room,
                    f"recording capped at {self.max_cycles} cycles (best and targets go on)",
                    "WARN",
                )
        elif groups:  # after the cap: counted, not drawn (an exhausted searcher is still said)
            self._process_raw()
            self._draw_groups(groups, batch, costs, 0, -1, capped=True)
            self._emit_drawn(None)
        if room < n:
            self._best_past_cap(cycle, batch, costs, rollout, room)
        if self._raw_rows >= CHUNK_ROWS or (
            self.url and time.perf_counter() - self._last_flush > LIVE_FLUSH_S
        ):
            self._flush()

    def _best_past_cap(self, cycle: int, batch: np.ndarray, costs, rollout, room: int) -> None:
        """The rows of a batch past the cap: not drawn, but the best so far goes on."""
        self._process_raw()  # keep every entity's rows in cycle order; the best so far
        costs = np.asarray(costs, dtype=np.float64)
        rest = costs[room:]
        run = np.minimum.accumulate(np.concatenate(([self._series_best], rest)))
        better = np.flatnonzero(run[1:] < run[:-1])
        if len(better):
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
            self._series_best = float(run[-1])
            self._best_logged_cycle = int(cyc[-1])

    def _process_raw(self) -> None:
        """Turn the buffered raw rows into entity columns, vectorised over the whole chunk,
        with the markers of the events that announced them."""
        if not self._raw_start:
            return
        batches, costs, given = self._raw_batch, self._raw_costs, self._raw_pos
        starts = np.array(self._raw_start)
        self._raw_start, self._raw_batch, self._raw_costs, self._raw_pos = [], [], [], []
        self._raw_rows = 0
        lens = np.array([len(b) for b in costs])
        first = np.cumsum(lens) - lens  # each batch's first row in the chunk
        cyc = np.repeat(starts - first, lens) + np.arange(int(lens.sum()))
        rows = np.concatenate(batches)
        c = np.concatenate(costs, dtype=np.float64)
        run = np.minimum.accumulate(np.concatenate(([self._series_best], c)))
        best_col = run[1:]
        better = np.flatnonzero(best_col < run[:-1])
        self._series_best = float(run[-1])
        colours = self.scale.packed(c)
        pts = self._points(rows, c)
        shown = np.full(len(c), ON_SURFACE, np.uint32) if self._on_surface else colours
        self._buf["candidates"].add(cyc, positions=pts, colors=shown)
        self._buf["cost"].add(cyc, scalars=c)
        self._buf["best"].add(cyc, scalars=best_col)
        if self.has_paths:
            missing = [i for i, pos in enumerate(given) if pos is None]
            if len(missing) == len(given):  # costs from a table: the paths are made here
                paths = self._simulate_paths(rows)
            elif not missing:
                paths = self._paths(np.concatenate(given))
            else:
                sim = self._simulate_paths(np.concatenate([batches[i] for i in missing]))
                at = np.cumsum([0] + [len(costs[i]) for i in missing])
                filled = dict(zip(missing, np.split(sim, at[1:-1]), strict=True))
                paths = np.concatenate(
                    [filled[i] if pos is None else self._paths(pos) for i, pos in enumerate(given)]
                )
            self._buf["paths"].add(cyc, strips=paths, colors=colours)
            if len(better):
                self._buf["best_path"].add(cyc[better], strips=paths[better] + _LIFT)
        if len(better):
            self._buf["best_point"].add(cyc[better], positions=pts[better])
            self._best_on_slice(cyc[better], rows[better], best_col[better])
            self._best_logged_cycle = int(cyc[better[-1]])
        self._emit_drawn(pts)

    def _best_on_slice(self, cycles, rows: np.ndarray, costs: np.ndarray) -> None:
        """Eq. 1: a red pin at the best configuration on the landscape (over (c1, c2) above 2
        dims), tall enough to show above the hills around it."""
        if self.landscape is None:
            return
        u = self._u(rows)[:, list(self._land_axes)]
        if u.shape[1] == 1:
            u = np.concatenate([u, np.zeros_like(u)], axis=1)
        foot = np.stack([u[:, 0], u[:, 1], self.scale.height(costs) + 0.004], axis=1)
        top = foot.copy()
        top[:, 2] = np.maximum(foot[:, 2] + 0.08, 0.3)
        pins = np.stack([foot, top], axis=1).astype(np.float32)
        self._buf["land_best"].add(cycles, strips=pins)

    # -- events --

    def _count(self, kind: str, drawn: bool) -> bool:
        bucket = self.counts if drawn else self.skipped
        bucket[kind] = bucket.get(kind, 0) + 1
        return drawn

    def _draw_groups(self, groups, batch, costs, room: int, row0: int, capped: bool) -> None:
        """Collect the markers of events, group by group as the searcher reported them;
        :meth:`_emit_drawn` then computes their positions for all of them at once.

        ``batch`` and ``costs``: the batch the events announce (None: no batch follows, the
        trial ended), ``room`` of its rows recorded from row ``row0`` of the chunk (-1: not in
        it); ``capped``: the recording was capped before that batch.

        The two events a hill climber reports every round are handled here, in the loop: a
        sweep drawn in parallel coordinates (only counted: the trail of candidates shows it)
        and a move (an arrow, or the climber's configuration); the others one by one
        (:meth:`_draw_event`).
        """
        cur, cur_cost = self._current  # the climber's configuration and its cost
        count_sweeps = self._parallel
        draw_moves = not (capped and (batch is None or room == 0))
        m_at, m_src, m_scost, m_dst, m_dcost = self._moves
        ndim, nan = self._ndim, math.nan
        swept = moved = 0
        for at, events in groups:
            for ev in events:
                kind = ev.kind
                if kind == "sweep" and count_sweeps:
                    swept += 1
                elif kind == "move" and draw_moves:  # it concludes the batch that ended at ``at``
                    data = ev.data
                    src, dst, dcost = _index(data["src"]), _index(data["dst"]), data.get("cost")
                    if len(src) != ndim or len(dst) != ndim:
                        raise ValueError(f"a move from {src} to {dst} in a {ndim}-D space")
                    dcost = nan if dcost is None else float(dcost)
                    m_at.append(at)
                    m_src += src
                    m_scost.append(cur_cost if cur == src else nan)
                    m_dst += dst
                    m_dcost.append(dcost)
                    cur, cur_cost = dst, dcost
                    moved += 1
                else:
                    cur, cur_cost = self._draw_event(
                        at, ev, batch, costs, room, row0, capped, (cur, cur_cost)
                    )
        self._current = (cur, cur_cost)
        counts = self.counts
        if swept:
            counts["sweep"] = counts.get("sweep", 0) + swept
        if moved:
            counts["move"] = counts.get("move", 0) + moved

    def _draw_event(self, at: int, ev, batch, costs, room: int, row0: int, capped: bool, state):
        """Collect one event's marker or text (see :meth:`_draw_groups`, which draws moves);
        ``state`` is the climber's (index, cost) before it, returned as it is after it."""
        counts, text = self.counts, self._later.append  # lines in the order of the markers
        cur, cur_cost = state
        kind, data = ev.kind, ev.data
        if kind == "exhausted":
            counts[kind] = counts.get(kind, 0) + 1
            text((at, "searcher exhausted: every configuration proposed", "INFO"))
            return state
        if capped and (batch is None or room == 0):
            self._count(kind, False)
            return state
        # the others announce the next batch
        t = at if batch is None else at + 1
        if kind == "restart":
            cur, cur_cost = _index(data.get("at", [])), math.nan
            if batch is not None and len(batch) and batch[0].tolist() == cur:
                cur_cost = float(costs[0])
            self._drawn["restart"].append((t, cur, cur_cost))
            extra = f", cost {cur_cost:.4g}" if cur_cost == cur_cost else ""
            n = counts.get("restart", 0) + 1
            text((t, f"restart #{n} at {_short(cur)}{extra}", "DEBUG"))
        elif kind == "sweep":
            off, n = int(data.get("offset", 0)), int(data.get("n", 0))
            stop = min(off + n, len(batch)) if batch is not None else 0
            if stop <= off:
                self._count(kind, False)  # announced after tell(), or no rows
                return state
            src = _index(data["src"])
            if row0 >= 0 and stop <= room:  # its rows' points are the chunk's
                rows = (row0 + off, row0 + stop)
            else:
                rows = (batch[off:stop], costs[off:stop])
            cost = cur_cost if cur == src else math.nan
            self._drawn["sweep"].append((t + off, src, cost, rows))
        elif kind == "level":
            text(
                (
                    t,
                    f"grid refinement level {data.get('level')}: "
                    f"{data.get('divisions')} divisions, {data.get('points')} points",
                    "INFO",
                )
            )
        else:
            text((t, f"{kind}: {json.dumps(data, default=str)}", "DEBUG"))
        counts[kind] = counts.get(kind, 0) + 1
        return cur, cur_cost

    def _marks(self, rows: list, costs: list) -> np.ndarray:
        """Control-view positions of configurations given as lists, costs NaN where unknown
        (drawn at height 0 in 1-2 dimensions)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(len(rows), self._ndim)
        if self._parallel or self._ndim == 3:
            return self._points(rows, None)
        c = np.asarray(costs, dtype=np.float64)
        known = np.isfinite(c)
        z = np.where(known, self.scale.height(np.where(known, c, self.scale.lo)) + 0.004, 0.0)
        return project(self._u(rows), z)

    def _emit_drawn(self, pts: np.ndarray | None) -> None:
        """The markers and lines :meth:`_draw_groups` collected, into their columns
        (``pts``: the chunk's candidate points, which sweeps reuse)."""
        for cycle, text, level in self._later:
            self._text(cycle, text, level)
        self._later.clear()
        drawn = self._drawn
        restarts, sweeps = drawn["restart"], drawn["sweep"]
        if restarts:
            t, idx, cost = zip(*restarts, strict=True)
            self._buf["restarts"].add(t, positions=self._marks(idx, cost))
            restarts.clear()
        if sweeps:
            t, src, src_cost, rows = zip(*sweeps, strict=True)
            a = self._marks(src, src_cost)
            b = [
                pts[r[0] : r[1]] if isinstance(r[0], int) else self._points(r[0], r[1])
                for r in rows
            ]
            lens = np.array([len(x) for x in b])
            strips = np.stack([np.repeat(a, lens, axis=0), np.concatenate(b)], axis=1)
            self._buf["sweep"].add(t, strips=strips, lengths=lens)
            sweeps.clear()
        t, src, scost, dst, dcost = self._moves
        if t:
            shape = (len(t), self._ndim)
            b = self._marks(np.reshape(dst, shape), dcost)
            if self._parallel:  # the climber's current configuration
                self._buf["moves"].add(t, strips=b)
            else:
                a = self._marks(np.reshape(src, shape), scost)
                self._buf["moves"].add(t, origins=a, vectors=b - a)
            for part in self._moves:
                part.clear()

    def _text(self, cycle: int, text: str, level: str) -> None:
        # the cycle leads the message: the viewer's own cycle column is too narrow to read
        self._buf["text"].add(cycle, text=f"{cycle}: {text}", level=level)

    def _target(self, label: str, cycle: int, cost: float) -> None:
        self._buf["reached"].add([cycle], scalars=np.array([cost]))
        self._text(cycle, f"target {label} reached, cost {cost:.6g}", "INFO")

    # -- the end --

    def _end(self, result: TrialResult) -> None:
        self._process_raw()
        if self._pending:
            pending, self._pending = self._pending, []
            capped = self.max_cycles > 0 and self.recorded >= self.max_cycles
            self._draw_groups(pending, None, None, 0, -1, capped=capped)
            self._emit_drawn(None)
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
            f"finished: {result.distinct} distinct, best {result.best_cost:.6g}",
            "INFO",
        )
        if reached:
            self._text(result.cycles, f"targets: {reached}", "INFO")
        if self.skipped:
            skipped = ", ".join(f"{v} {k}" for k, v in sorted(self.skipped.items()))
            self._text(result.cycles, f"not drawn after the cap: {skipped}", "INFO")
        for t in self.targets:
            rec.send_columns(
                f"cost/target/{path_stem(t.label)}",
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

    # -- sending --

    def _flush(self) -> None:
        self._last_flush = time.perf_counter()
        self._process_raw()
        cat, out, col = np.concatenate, self._out, self._column
        if self._parallel:  # control-space rows are polylines (parallel coordinates)
            self._flush_parallel()
        else:
            self._flush_cube()
        for name, entity in (("cost", "cost/candidate"), ("best", "cost/best")):
            out(name, entity, lambda p: [col("Scalars", "scalars", cat(p["scalars"]))])
        out("reached", "cost/reached", lambda p: [col("Scalars", "scalars", cat(p["scalars"]))])
        out(
            "paths",
            "world/candidates",
            lambda p: [
                col("LineStrips3D", "strips", cat(p["strips"])),
                col("LineStrips3D", "colors", cat(p["colors"])),
            ],
        )

        def lines(p):
            return [col("LineStrips3D", "strips", cat(p["strips"]))]

        out("best_path", "world/best", lines)
        out("land_best", "world/best", lines)
        out(
            "text",
            "events",
            lambda p: [col("TextLog", "text", p["text"]), col("TextLog", "level", p["level"])],
        )

    def _column(self, archetype: str, field: str, values, lengths=None):
        return column(self._rr, archetype, field, values, lengths)

    def _out(self, name: str, entity: str, make) -> None:
        """Send buffer ``name`` to ``entity``, its columns made by ``make``."""
        send(self._rec, TIMELINE, entity, self._buf[name], make)

    def _flush_parallel(self) -> None:
        """The control-space buffers as parallel-coordinate polylines."""
        cat, out, col = np.concatenate, self._out, self._column

        def control(p, colours: bool = False):
            strips = [col("LineStrips2D", "strips", cat(p["positions"]))]
            if colours:
                strips.append(col("LineStrips2D", "colors", cat(p["colors"])))
            return strips

        out("candidates", "control/candidates", lambda p: control(p, True))
        out("best_point", "control/best", control)
        out("restarts", "control/restarts", control)
        out("moves", "control/moves", lambda p: [col("LineStrips2D", "strips", cat(p["strips"]))])

    def _flush_cube(self) -> None:
        """The control-space buffers as points, arrows and strips in the unit cube."""
        cat, out, col = np.concatenate, self._out, self._column

        def points(p, colours: bool = False):
            cols = [col("Points3D", "positions", cat(p["positions"]))]
            if colours:
                cols.append(col("Points3D", "colors", cat(p["colors"])))
            return cols

        out("candidates", "control/candidates", lambda p: points(p, True))
        out("best_point", "control/best", points)
        out("restarts", "control/restarts", points)
        out(
            "moves",
            "control/moves",
            lambda p: [
                col("Arrows3D", "origins", cat(p["origins"])),
                col("Arrows3D", "vectors", cat(p["vectors"])),
            ],
        )
        out(
            "sweep",
            "control/sweep",
            lambda p: [col("LineStrips3D", "strips", cat(p["strips"]), lengths=cat(p["lengths"]))],
        )


def _new_scene(parts) -> tuple[Scene, tuple[str, ...]]:
    """The trial's plugin scene, and the problems its ``scene()`` calls had."""
    problems: list[str] = []
    return plugin_scene(parts, problems), tuple(problems)


def _index(value) -> list[int]:
    """An event's configuration as a list of ints (searchers send ``ndarray.tolist()``)."""
    if type(value) is list:
        return value
    return np.asarray(value, dtype=np.int64).reshape(-1).tolist()


def _short(index) -> str:
    """An index vector as ``[3,1,4]`` (no spaces), for event lines that fit their column."""
    return "[" + ",".join(str(int(v)) for v in index) + "]"
