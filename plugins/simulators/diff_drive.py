"""The paper's differential-drive robot (section 4): a sequence of constant-curvature arcs.

A control is ``ndim`` curvatures (rad/m), each held for ``segment_length`` metres of travel.
A point robot moving at unit speed along an arc of curvature k from pose (x, y, th) is, after
travelling s, at

    x + cos(th) dx - sin(th) dy,   y + sin(th) dx + cos(th) dy,   heading th + k s,

with the local displacement dx = sin(k s) / k = s sinc(k s / pi) and
dy = (1 - cos(k s)) / k = (k s^2 / 2) sinc(k s / 2pi)^2. Both forms are exact and smooth
through k = 0 (np.sinc handles the limit), so a straight line needs no special case and
there is no integration error at all: the closed form is evaluated at every sample point.

Sample spacing. Points lie ``spacing`` apart at most (default 5 mm: each segment is cut into
``ceil(segment_length / spacing)`` equal steps; 0.3 m gives 60 steps of exactly 5 mm, and
241 points for ndim 4 including the start). Two consequences, because the wall distance is
1-Lipschitz along the path:
  * nothing 1 cm long along the path is skipped: any stretch of 1 cm holds at least one
    sample, in fact two, so a 1 cm gap or a wall crossing of 1 cm is always seen;
  * the sampled minimum clearance exceeds the true (continuous) one by at most spacing / 2
    = 2.5 mm, and only where the path grazes a wall corner between two samples.

Batching: the local displacements are computed once per distinct curvature in the batch
(a grid has few), then a compiled kernel rotates them into place for every configuration.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from harness import Rollout, check_size, hookimpl
from harness.arcs import ArcPaths, local_arcs

VERSION = "1"


#: the most sample points one rollout may have (``1 + ndim * segment_length / spacing``): a
#: batch of rollouts holds this many per candidate
MAX_POINTS = 100_000


class DiffDrive:
    """Differential drive: ndim curvatures, each held for segment_length metres (exact arcs).

    Options:
      segment_length (0.3): metres of travel per control dimension (the paper's 0.3 m).
      spacing (0.005): largest distance (m) between sample points along the path; see the
        module docstring for why 5 mm (no 1 cm stretch is skipped).

    The start pose is ``world.start`` (x, y, heading), or (0, 0, 0) with no world; the
    closed loop (harness/engine/drive.py) moves it with :meth:`advance`, so every rollout
    after that starts from the robot's current pose.
    Rollout: ``positions`` (b, m, 2), ``headings`` (b, m), ``travel`` (m,) with
    m = 1 + ndim * ceil(segment_length / spacing); point 0 is the start.
    """

    version = VERSION

    def __init__(
        self, space, world=None, *, segment_length: float = 0.3, spacing: float = 0.005
    ) -> None:
        if not segment_length > 0:
            raise ValueError(f"segment_length must be > 0, got {segment_length!r}")
        if not 0 < spacing <= segment_length:
            raise ValueError(f"spacing must be in (0, segment_length], got {spacing!r}")
        steps = math.ceil(float(segment_length) / float(spacing) - 1e-9)
        check_size(
            "spacing",
            spacing,
            1 + space.ndim * steps,  # sample points of one rollout, each batch holds many
            f"raise spacing to at least {space.ndim * segment_length / MAX_POINTS:.3g}",
            most=MAX_POINTS,
        )
        self.space = space
        self.ndim = space.ndim
        self.segment_length = float(segment_length)
        self.steps = int(steps)
        self.spacing = self.segment_length / self.steps
        # linspace ends exactly at segment_length, so a segment's last point is its end pose
        self.s_local = np.linspace(0.0, self.segment_length, self.steps + 1)[1:]
        per_seg = [j * self.segment_length + self.s_local for j in range(self.ndim)]
        self.travel = np.concatenate([[0.0], *per_seg])
        self.n_points = len(self.travel)
        start = getattr(world, "start", None) if world is not None else None
        self.start = tuple(float(v) for v in (start if start is not None else (0.0, 0.0, 0.0)))
        if len(self.start) != 3:
            raise ValueError(f"world.start must be (x, y, heading), got {start!r}")

    @property
    def arcs(self) -> ArcPaths:
        """These rollouts are exact arcs (see :mod:`harness.arcs`), from the current start."""
        return ArcPaths(self.ndim, self.start, self.segment_length, self.s_local, self.travel)

    @property
    def length(self) -> float:
        """Total path length: ndim * segment_length."""
        return self.ndim * self.segment_length

    def rollout(self, controls: np.ndarray) -> Rollout:
        controls = np.ascontiguousarray(controls, dtype=np.float64)
        if controls.ndim != 2 or controls.shape[1] != self.ndim:
            raise ValueError(f"controls must have shape (batch, {self.ndim}), got {controls.shape}")
        kappas, inverse = np.unique(controls, return_inverse=True)
        inverse = np.ascontiguousarray(inverse.reshape(controls.shape), dtype=np.int64)
        dx, dy = local_arcs(kappas, self.s_local)
        b = len(controls)
        pos = np.empty((b, self.n_points, 2))
        head = np.empty((b, self.n_points))
        x0, y0, th0 = self.start
        seg = self.segment_length
        _arcs_nb(x0, y0, th0, controls, inverse, dx, dy, self.s_local, seg, pos, head)
        return Rollout(controls=controls, positions=pos, headings=head, travel=self.travel)

    def scene(self):
        """What a recording draws (``harness.scene``): the start pose, where every path begins."""
        from harness.scene import Arrows, Scene

        x, y, heading = self.start
        arrow = [[0.12 * math.cos(heading), 0.12 * math.sin(heading), 0.0]]
        return Scene(items={"start": Arrows([[x, y, 0.012]], arrow, width=0.012, labels=["start"])})

    def advance(self, control: np.ndarray, segments: int) -> Rollout:
        """Drive the first ``segments`` curvatures of ``control`` (ndim,) from ``start`` and
        make the pose reached the new ``start``. Returns the driven path as a one-row
        Rollout (point 0 is the old start, the last point the new one), exact like
        :meth:`rollout`."""
        if not 1 <= segments <= self.ndim:
            raise ValueError(f"segments must be in 1..{self.ndim}, got {segments!r}")
        full = self.rollout(np.asarray(control, dtype=np.float64).reshape(1, self.ndim))
        stop = 1 + segments * self.steps
        pos, head = full.positions[:, :stop], full.headings[:, :stop]
        self.start = (float(pos[0, -1, 0]), float(pos[0, -1, 1]), float(head[0, -1]))
        return Rollout(
            controls=full.controls, positions=pos, headings=head, travel=self.travel[:stop]
        )

    def describe(self) -> dict:
        return {
            "segment_length": self.segment_length,
            "spacing": self.spacing,
            "n_points": self.n_points,
            "start": list(self.start),
        }


def arcs_numpy(x0, y0, th0, controls, inverse, dx, dy, s_local, seg, pos, head) -> None:
    """Reference implementation of the kernel (vectorised over the batch); the tests hold
    the compiled kernel to it."""
    b, ndim = controls.shape
    m = len(s_local)
    x = np.full(b, x0)
    y = np.full(b, y0)
    th = np.full(b, th0)
    pos[:, 0, 0], pos[:, 0, 1], head[:, 0] = x0, y0, th0
    for j in range(ndim):
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        ddx, ddy = dx[inverse[:, j]], dy[inverse[:, j]]
        sl = slice(1 + j * m, 1 + (j + 1) * m)
        pos[:, sl, 0] = x[:, None] + (c * ddx - s * ddy)
        pos[:, sl, 1] = y[:, None] + (s * ddx + c * ddy)
        head[:, sl] = th[:, None] + controls[:, j, None] * s_local
        x, y = pos[:, sl.stop - 1, 0], pos[:, sl.stop - 1, 1]
        th = th + controls[:, j] * seg


@numba.njit(cache=True)
def _arcs_nb(x0, y0, th0, controls, inverse, dx, dy, s_local, seg, pos, head):
    b, ndim = controls.shape
    m = s_local.shape[0]
    for r in range(b):
        x, y, th = x0, y0, th0
        pos[r, 0, 0] = x
        pos[r, 0, 1] = y
        head[r, 0] = th
        p = 1
        for j in range(ndim):
            k = controls[r, j]
            u = inverse[r, j]
            c = math.cos(th)
            s = math.sin(th)
            px, py = x, y
            for i in range(m):
                px = x + (c * dx[u, i] - s * dy[u, i])
                py = y + (s * dx[u, i] + c * dy[u, i])
                pos[r, p, 0] = px
                pos[r, p, 1] = py
                head[r, p] = th + k * s_local[i]
                p += 1
            x, y = px, py
            th = th + k * seg


@hookimpl
def register_simulators(register):
    register("diff-drive", DiffDrive)
