"""Rerun recordings of closed-loop drives (the trial recorder's sibling, recorder.py).

Design notes: docs/design-notes.md, `harness.recording.drive`.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np

from harness.recording import blueprint
from harness.recording.guard import GuardedRecording
from harness.recording.recorder import PATH_HEIGHT, PATH_POINTS_PER_SEGMENT
from harness.recording.scene import APPLICATION_ID, log_scene, open_stream, plugin_scene
from harness.specs import canonical

STEP = "step"
CYCLE = "cycle"
TRAJECTORY = (80, 200, 255, 255)
PLAN = (255, 200, 60, 255)


def _cost_colours(costs: np.ndarray) -> np.ndarray:
    """Low cost green, high red, on a log scale of the step's own range."""
    c = np.asarray(costs, dtype=np.float64)
    lo, hi = np.nanmin(c), np.nanmax(c)
    u = np.zeros_like(c) if hi <= lo else (np.log1p(c - lo) / np.log1p(hi - lo))
    u = np.clip(u, 0.0, 1.0)
    out = np.empty((len(c), 4), dtype=np.uint8)
    out[:, 0] = (60 + 195 * u).astype(np.uint8)
    out[:, 1] = (220 - 170 * u).astype(np.uint8)
    out[:, 2] = 70
    out[:, 3] = 160
    return out


class DriveRecorder(GuardedRecording):
    """Records one drive (a :class:`harness.engine.drive.DriveListener`). A recording problem
    never fails the drive: it is warned about once, kept in :attr:`error`, and recording stops.
    """

    def _guard(self, fn, *args, starting: bool = False) -> None:
        if self._rec is None and not starting:
            return  # not started, or stopped after a problem
        super()._guard(fn, *args)

    # the listener hooks
    def drive_start(self, context: dict[str, Any]) -> None:
        self._guard(self._start, context, starting=True)

    def step(self, step: int, pose: list[float], cycle: int) -> None:
        self._guard(self._step, step, pose, cycle)

    def batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        self._guard(self._batch, cycle, batch, costs, rollout)

    def events(self, cycle: int, events: list) -> None:
        pass  # searcher events are drawn by trial recordings; a drive shows its steps

    def executed(self, step: int, result, path) -> None:
        self._guard(self._executed, step, result, path)

    def end(self, result) -> None:
        self._guard(self._end, result)
        self._report(result)

    # the work
    def _start(self, context: dict[str, Any]) -> None:
        import rerun as rr

        self._rr = rr
        spec, world = context["spec"], context["world"]
        self.space, self.simulate = context["space"], context["simulate"]
        problems: list[str] = []
        self.scene = plugin_scene(SimpleNamespace(world=world), problems)
        cell = spec.cell
        rec = open_stream(
            self.path,
            self.identity,
            self.url,
            application_id=APPLICATION_ID,
            name=f"drive {cell.scenario} {cell.label} {spec.searcher.label} trial {spec.trial}",
        )
        self._opened(rec)
        rec.send_property(
            "hillbench",
            rr.AnyValues(
                **self._identity_properties(spec), closed_loop=canonical(cell.closed_loop)
            ),
        )
        self._log_world(world, float(context["end"]))
        if problems:  # a world whose scene() failed: said at the first step
            rec.set_time(STEP, sequence=0)
            for text in problems:
                rec.log("events", rr.TextLog(text, level="WARN"))
        self._driven: list[np.ndarray] = []
        self._pending: list[tuple] = []  # the step's candidates until they are drawn (_flush)
        self._step_no = 0
        self._send_layout()

    def _send_layout(self) -> None:
        """The drive's views; the camera by the trial recordings' rule, on the scene's frame."""
        import rerun.blueprint as rrb

        frame = self.scene.frame
        eye = None if frame is None else blueprint.frame_eye(rrb, frame)
        blueprint.send(
            self._rec,
            rrb.Blueprint(
                rrb.Vertical(  # a corridor is long: the Drive view as wide as the window
                    rrb.Spatial3DView(
                        name="Drive",
                        origin="/",
                        contents=["world/**", "drive/**"],
                        eye_controls=eye,
                    ),
                    rrb.Horizontal(
                        rrb.TimeSeriesView(name="Steps: cost, optimum, regret", origin="step"),
                        rrb.TimeSeriesView(name="Progress (m)", origin="progress"),
                        rrb.TimeSeriesView(name="Candidates", origin="cost"),
                        rrb.TextLogView(name="Events", origin="events"),
                        column_shares=[2, 2, 2, 3],
                    ),
                    row_shares=[3, 2],
                ),
                collapse_panels=True,
            ),
        )

    def _log_world(self, world, end: float) -> None:
        """Static: the world's ``scene()`` (walls, ground, course: what a trial recording
        draws of it), the finish, and an empty candidates entity."""
        rr, rec = self._rr, self._rec
        log_scene(rec, self.scene, "world")
        self._log_finish(world, end)
        rec.log(
            "world/candidates",
            rr.LineStrips3D.from_fields(radii=[0.0015]),
            static=True,
        )

    def _log_finish(self, world, end: float) -> None:
        """The finish: the first point of the world's ``centreline`` (optional, see
        :class:`harness.protocols.World`) ``end`` metres along the course; none without it."""
        centre = getattr(world, "centreline", None)
        if centre is None or len(centre) < 2:
            return
        centre = np.asarray(centre, dtype=np.float64)[:, :2]
        at = np.flatnonzero(np.asarray(world.progress(centre)) >= end)
        if not len(at):
            return
        p = centre[at[0]]
        self._rec.log(
            "world/finish",
            self._rr.Points3D(
                [[p[0], p[1], PATH_HEIGHT]],
                radii=0.02,
                colors=[(255, 255, 255, 255)],
                labels=[f"finish ({end:.2f} m)"],
            ),
            static=True,
        )

    def _path3(self, positions: np.ndarray, every: int) -> np.ndarray:
        pts = np.asarray(positions, dtype=np.float32)
        if every > 1:
            idx = np.unique(np.r_[np.arange(0, pts.shape[-2], every), pts.shape[-2] - 1])
            pts = pts[..., idx, :]
        z = np.full(pts.shape[:-1] + (1,), PATH_HEIGHT, np.float32)
        return np.concatenate([pts, z], axis=-1)

    def _step(self, step: int, pose: list[float], cycle: int) -> None:
        rr, rec = self._rr, self._rec
        self._flush()  # the last step's candidates, at their step
        self._step_no = step
        rec.set_time(STEP, sequence=step)
        rec.set_time(CYCLE, sequence=cycle)
        x, y = pose[0], pose[1]
        heading = pose[2] if len(pose) > 2 else 0.0
        rec.log(
            "drive/robot",
            rr.Arrows3D(
                origins=[[x, y, PATH_HEIGHT]],
                vectors=[[0.1 * math.cos(heading), 0.1 * math.sin(heading), 0]],
                colors=[TRAJECTORY],
                radii=0.006,
            ),
        )

    def _batch(self, cycle: int, batch: np.ndarray, costs: np.ndarray, rollout) -> None:
        """Keep the step's candidates (up to the cap) for :meth:`_flush`, which draws them once
        a step: a hill climber's step is dozens of batches of a few candidates, and each had
        cost a rollout call and two sends (hooke-jeeves at 1,000 cycles a step: 1.0 s a
        recorded step against 0.04 s unrecorded, benchmarks/bench_drive_recording.py)."""
        room = self.max_cycles - self.recorded if self.max_cycles else len(batch)
        if room <= 0:
            return
        batch, costs = np.asarray(batch)[:room], np.asarray(costs)[:room]
        known = rollout is not None and rollout.positions is not None
        pos = np.asarray(rollout.positions)[: len(batch)] if known else None
        self._pending.append((cycle, batch, costs, pos))
        self.recorded += len(batch)

    def _flush(self) -> None:
        """Draw the step's candidates kept by :meth:`_batch`: the paths the evaluation did not
        give simulated in one call (each configuration once), then one send per entity, each
        candidate at its own cycle."""
        pending, self._pending = self._pending, []
        if not pending:
            return
        todo = [b for _, b, _, pos in pending if pos is None]
        simulated = None
        if todo:
            rows, back = np.unique(np.concatenate(todo), axis=0, return_inverse=True)
            rollout = self.simulate(rows)
            if rollout.positions is not None:
                simulated = np.asarray(rollout.positions)[np.ravel(back)]
        parts, costs, cycles, at = [], [], [], 0
        for cycle, batch, c, pos in pending:
            if pos is None:
                pos, at = (
                    (None if simulated is None else simulated[at : at + len(batch)]),
                    at + len(batch),
                )
            if pos is None:  # a simulator without paths: nothing drawn, nothing counted
                self.recorded -= len(batch)
                continue
            parts.append(pos)
            costs.append(c)
            cycles.append(cycle + 1 + np.arange(len(batch)))
        if not parts:
            return
        m = max(p.shape[1] for p in parts)
        every = max(1, (m - 1) // (self.space.ndim * PATH_POINTS_PER_SEGMENT))
        paths = [self._path3(p, every) for p in parts]
        same = len({q.shape[1] for q in paths}) == 1
        strips = np.concatenate(paths) if same else [s for q in paths for s in q]
        cost = np.concatenate(costs).astype(np.float64)
        rr = self._rr
        cycle_col = np.concatenate(cycles)
        idx = [
            rr.TimeColumn(CYCLE, sequence=cycle_col),
            rr.TimeColumn(STEP, sequence=np.full(len(cycle_col), self._step_no)),
        ]
        self._rec.send_columns(
            "world/candidates",
            idx,
            rr.LineStrips3D.columns(strips=strips, colors=_cost_colours(cost)),
        )
        self._rec.send_columns("cost/candidate", idx, rr.Scalars.columns(scalars=cost))

    def _executed(self, step: int, result, path) -> None:
        rr, rec = self._rr, self._rec
        self._flush()
        rec.set_time(STEP, sequence=step)
        pts = np.asarray(path.positions)[0]
        self._driven.append(pts if not self._driven else pts[1:])
        driven = np.concatenate(self._driven)
        rec.log(
            "drive/trajectory",
            rr.LineStrips3D([self._path3(driven, 4)], colors=[TRAJECTORY], radii=0.004),
        )
        plan = self.simulate(np.asarray([result.plan], dtype=np.int64))
        if plan.positions is not None:
            rec.log(
                "drive/plan",
                rr.LineStrips3D(
                    [self._path3(np.asarray(plan.positions)[0], 4)], colors=[PLAN], radii=0.003
                ),
            )
        rec.log("step/best_cost", rr.Scalars(result.best_cost))
        if result.optimum is not None:
            rec.log("step/optimum", rr.Scalars(result.optimum))
            rec.log("step/regret", rr.Scalars(result.regret))
        rec.log("progress/centreline", rr.Scalars(result.progress))
        found = "" if result.found is None else (" optimum found" if result.found else "")
        rec.log(
            "events",
            rr.TextLog(
                f"step {step}: best {result.best_cost:.4g}"
                + ("" if result.optimum is None else f", optimum {result.optimum:.4g}")
                + f"{found}; progress {result.progress:.3f} m, clearance "
                f"{1000 * result.clearance:.1f} mm" + (" COLLISION" if result.collided else ""),
                level="WARN" if result.collided else "INFO",
            ),
        )

    def _end(self, result) -> None:
        rr, rec = self._rr, self._rec
        self._flush()  # a drive that ended inside a step
        d = result.drive
        rec.log(
            "events",
            rr.TextLog(
                f"drive ended ({d['stop']}): progress {d['progress']:.3f} of {d['end']:.3f} m "
                f"in {d['steps']} steps, {d['cycles']} cycles",
                level="INFO",
            ),
        )
        rec.send_property(
            "result",
            rr.AnyValues(
                stop=d["stop"],
                reached=bool(d["reached"]),
                progress=float(d["progress"]),
                end=float(d["end"]),
                steps=int(d["steps"]),
                cycles=int(d["cycles"]),
                recorded_cycles=int(self.recorded),
                mean_regret=float("nan") if d["mean_regret"] is None else d["mean_regret"],
            ),
        )
        self._close()
