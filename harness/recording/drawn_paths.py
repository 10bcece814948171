"""The predicted paths a trial recording draws: a few points per control segment, quantised.

A trial evaluated from a table (or separable terms) simulates nothing, so the recorder makes
the paths it draws: one ``rollout`` of the distinct configurations, or, for a simulator that
declares exact arcs (``simulator.arcs``, :class:`harness.arcs.ArcPaths`), :func:`arc_points`
at the drawn points only, with the diff-drive kernel's arithmetic in the same order: equal to
the rollout's points to the bit (tests/recording/test_recorder.py), 17 of 241 points;
:class:`ArcGrid` makes the arcs of every control value of the space once, and draws a chunk's
paths, quantised, in one compiled pass.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from harness.arcs import ArcPaths, local_arcs

#: Path points kept per control segment (plus the start): arcs of at most 2.1 rad/m over
#: 0.3/4 m chords deviate from their chords by at most kappa c^2 / 8 = 1.5 mm.
PATH_POINTS_PER_SEGMENT = 4
#: Path coordinates are rounded to this grid (metres) so the chunks compress well.
PATH_QUANTUM = 1.0 / 1024
#: Walls are a low relief (``harness.scene`` users choose), paths run just above them.
PATH_HEIGHT = 0.024


def kept_points(n_points: int, ndim: int) -> np.ndarray:
    """Which of a rollout's ``n_points`` points are drawn: PATH_POINTS_PER_SEGMENT per
    control segment, evenly spread, the start and the end included."""
    p = min(n_points, PATH_POINTS_PER_SEGMENT * ndim + 1)
    return np.unique(np.round(np.linspace(0, n_points - 1, p)).astype(np.intp))


def quantised(points: np.ndarray) -> np.ndarray:
    """3-D paths (m, P, 3) float32 from drawn (m, P, 2) points, rounded to PATH_QUANTUM."""
    out = np.empty((len(points), points.shape[1], 3), dtype=np.float32)
    out[..., :2] = np.round(points / PATH_QUANTUM) * PATH_QUANTUM
    out[..., 2] = PATH_HEIGHT
    return out


def exact_arcs(simulator, ndim: int) -> ArcPaths | None:
    """The simulator's declared arcs when its rollouts are made of them, else None."""
    arcs = getattr(simulator, "arcs", None)  # the documented protocol of harness.arcs
    if not isinstance(arcs, ArcPaths) or arcs.ndim != ndim or len(arcs.s_local) == 0:
        return None
    return arcs


def arc_points(arcs: ArcPaths, controls: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The points ``keep`` (indices into a rollout's points) of the paths of ``controls``
    (b, ndim curvatures), (b, len(keep), 2): what the rollout holds there."""
    controls = np.ascontiguousarray(controls, dtype=np.float64)
    kappas, inverse = np.unique(controls, return_inverse=True)  # as the rollout does
    inverse = np.ascontiguousarray(inverse.reshape(controls.shape), dtype=np.int64)
    dx, dy = local_arcs(kappas, arcs.s_local)
    m = len(arcs.s_local)
    keep = np.asarray(keep, dtype=np.int64)
    where = np.stack([np.where(keep > 0, (keep - 1) // m, -1), (keep - 1) % m], axis=1)
    out = np.empty((len(controls), len(keep), 2))
    x0, y0, th0 = (float(v) for v in arcs.start)
    _arc_points(x0, y0, th0, controls, inverse, dx, dy, float(arcs.segment_length), where, out)
    return out


@numba.njit(cache=True, nogil=True)
def _arc_points(x0, y0, th0, controls, inverse, dx, dy, seg, where, out):  # pragma: no cover
    """``out[r, q]``: the point of row r at ``where[q]`` = (arc j, sample i), or the start
    where j is -1 (``where`` in rollout order). Each arc starts where the last one ended, its
    heading advanced by k * seg, exactly as the diff-drive kernel computes it."""
    b, ndim = controls.shape
    m = dx.shape[1]
    nq = where.shape[0]
    for r in range(b):
        x, y, th = x0, y0, th0
        q = 0
        while q < nq and where[q, 0] < 0:
            out[r, q, 0] = x
            out[r, q, 1] = y
            q += 1
        for j in range(ndim):
            k = controls[r, j]
            u = inverse[r, j]
            c = math.cos(th)
            s = math.sin(th)
            while q < nq and where[q, 0] == j:
                i = where[q, 1]
                out[r, q, 0] = x + (c * dx[u, i] - s * dy[u, i])
                out[r, q, 1] = y + (s * dx[u, i] + c * dy[u, i])
                q += 1
            px = x + (c * dx[u, m - 1] - s * dy[u, m - 1])
            py = y + (s * dx[u, m - 1] + c * dy[u, m - 1])
            x, y = px, py
            th = th + k * seg


#: An :class:`ArcGrid` is made for spaces of at most this many values per dimension.
GRID_VALUES = 1 << 12


class ArcGrid:
    """The drawn paths of a space's configurations, by the simulator's exact arcs.

    :func:`arc_points` at every control value of ``space`` (the same arithmetic, value by
    value), made once: :meth:`paths` then places a chunk's rows from their index vectors
    and quantises them as :func:`quantised` does, in one compiled pass.
    """

    def __init__(self, arcs: ArcPaths, space, keep: np.ndarray) -> None:
        n, ndim = space.n_per_dim, space.ndim
        values = space.values(np.repeat(np.arange(n, dtype=np.int64)[:, None], ndim, axis=1))
        kappas, inverse = np.unique(np.ascontiguousarray(values), return_inverse=True)
        self.kappas = kappas
        self.ids = np.ascontiguousarray(inverse.reshape(values.shape).T, dtype=np.int64)
        self.dx, self.dy = local_arcs(kappas, arcs.s_local)
        m = len(arcs.s_local)
        keep = np.asarray(keep, dtype=np.int64)
        self.where = np.ascontiguousarray(
            np.stack([np.where(keep > 0, (keep - 1) // m, -1), (keep - 1) % m], axis=1)
        )
        self.start = tuple(float(v) for v in arcs.start)
        self.segment = float(arcs.segment_length)

    @staticmethod
    def fits(space) -> bool:
        return space.n_per_dim <= GRID_VALUES

    def paths(self, rows: np.ndarray) -> np.ndarray:
        """The drawn paths of index rows ``rows`` (n, ndim): (n, points, 3) float32."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        out = np.empty((len(rows), len(self.where), 3), dtype=np.float32)
        x0, y0, th0 = self.start
        _grid_paths(
            x0, y0, th0, rows, self.ids, self.kappas, self.dx, self.dy, self.segment,
            self.where, PATH_QUANTUM, PATH_HEIGHT, out,
        )  # fmt: skip
        return out


@numba.njit(cache=True, nogil=True)
def _grid_paths(
    x0, y0, th0, rows, ids, kappas, dx, dy, seg, where, quantum, z, out
):  # pragma: no cover
    """:func:`_arc_points` for index rows (control j of row r is ``kappas[ids[j, rows[r, j]]]``),
    each point rounded to ``quantum`` as :func:`quantised` rounds it, at height ``z``."""
    b, ndim = rows.shape
    m = dx.shape[1]
    nq = where.shape[0]
    for r in range(b):
        x, y, th = x0, y0, th0
        q = 0
        while q < nq and where[q, 0] < 0:
            out[r, q, 0] = np.rint(x / quantum) * quantum
            out[r, q, 1] = np.rint(y / quantum) * quantum
            out[r, q, 2] = z
            q += 1
        for j in range(ndim):
            u = ids[j, rows[r, j]]
            k = kappas[u]
            c = math.cos(th)
            s = math.sin(th)
            while q < nq and where[q, 0] == j:
                i = where[q, 1]
                px = x + (c * dx[u, i] - s * dy[u, i])
                py = y + (s * dx[u, i] + c * dy[u, i])
                out[r, q, 0] = np.rint(px / quantum) * quantum
                out[r, q, 1] = np.rint(py / quantum) * quantum
                out[r, q, 2] = z
                q += 1
            px = x + (c * dx[u, m - 1] - s * dy[u, m - 1])
            py = y + (s * dx[u, m - 1] + c * dy[u, m - 1])
            x, y = px, py
            th = th + k * seg
