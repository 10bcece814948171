"""Eq. 3 of the paper: reward distance travelled, penalise the closest approach to a wall.

At every sample point i of the predicted path

    h_i = (L - d_travel,i) + weight * (clearance / max(d_obs_min,i, floor))^2

with L the total path length (``ndim * segment_length``: 0.3 ndim in the paper),
d_obs_min,i the smallest wall distance over points 0..i (a running minimum), weight 0.1,
clearance 0.01 m and floor 1e-4 m; the cost is min_i h_i.

After a collision. Inside a wall the distance is 0, clamped to the floor: the penalty jumps
to 0.1 (0.01 / 1e-4)^2 = 1000 and, being a running minimum, stays there for the rest of the
path. So a colliding path costs what it cost at its best point BEFORE the hit (typically just
before it: L - d_travel there plus the clearance penalty so far): hitting a wall late beats
hitting it early, and any collision-free path that gets as far beats both. This is Eq. 3 as
written; nothing is added for the collision itself (the default, ``collision_cost = 0``).

``collision_cost`` (an option, not in the paper) adds a constant to a path whose running
d_obs_min reached the floor: the "step cost for potential collisions" of the paper's section 2
and its reference [9]. At ``weight * (clearance / floor)**2`` or more (1000 with the defaults)
every colliding path costs more than every collision-free one. In closed loop it lets the exact
optimum of each step drive the thin corridor with fine control (6/8 drives reach the end, 0/4
without it); coarse control still does not get through (see scenarios/closed-loop-collision.toml).

Because every later point costs at least the floor penalty, evaluation of a path stops once
d_obs_min reaches the floor and that penalty is above the best cost so far; the cost is the
same (the minimum over the same values), only sooner.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from harness import hookimpl
from harness.arcs import ArcPaths, local_arcs

# the very lookup a DistanceField's lookup() runs, so tables and direct costs agree to the bit
from harness.distance_field import DistanceField
from harness.distance_field import bilinear_at as _bilinear

VERSION = "1"


class PathClearance:
    """Eq. 3 path clearance: (L - d_travel) + 0.1 (0.01 / d_obs_min)^2, minimum along the path.

    Options (defaults are the paper's):
      weight (0.1), clearance (0.01 m), floor (1e-4 m): the penalty weight * (clearance /
        max(d_obs_min, floor))^2.
      length (none): L; by default the rollout's total travel (ndim * segment_length).
      collision_cost (0): added to the cost of a path that touches a wall (its running
        d_obs_min reaches ``floor``); 0 is Eq. 3 as written.

    Needs a world with ``distance(points)`` and a simulator whose rollout has ``positions``
    and ``travel``. Fast path: :meth:`tabulate` evaluates a whole grid sharing common path
    prefixes when the simulator makes arcs (``simulator.arcs``, :mod:`harness.arcs`; e.g.
    ``diff-drive``) and the world offers a distance ``field`` (:mod:`harness.distance_field`).
    """

    version = VERSION

    def __init__(
        self,
        space,
        rng,
        world=None,
        *,
        weight: float = 0.1,
        clearance: float = 0.01,
        floor: float = 1e-4,
        length: float | None = None,
        collision_cost: float = 0.0,
    ) -> None:
        if world is None or not callable(getattr(world, "distance", None)):
            raise ValueError(
                'path-clearance needs a world with distance(points), e.g. world = "perlin-corridor"'
            )
        if not (weight >= 0 and clearance > 0 and floor > 0):
            raise ValueError("need weight >= 0, clearance > 0 and floor > 0")
        if length is not None and not length > 0:
            raise ValueError(f"length must be > 0, got {length!r}")
        number = isinstance(collision_cost, int | float) and not isinstance(collision_cost, bool)
        if not (number and math.isfinite(collision_cost) and collision_cost >= 0):
            raise ValueError(f"collision_cost must be a finite number >= 0, got {collision_cost!r}")
        self.space = space
        self.world = world
        self.weight = float(weight)
        self.clearance = float(clearance)
        self.floor = float(floor)
        self.length = None if length is None else float(length)
        self.collision_cost = float(collision_cost)

    def _length(self, travel: np.ndarray) -> float:
        return self.length if self.length is not None else float(np.max(travel))

    def cost(self, rollout) -> np.ndarray:
        if rollout.positions is None or rollout.travel is None:
            raise ValueError(
                "path-clearance needs a rollout with positions and travel "
                '(use simulator = "diff-drive")'
            )
        travel = np.asarray(rollout.travel, dtype=np.float64)
        L = self._length(travel)
        field = self._field()
        if field is not None:
            # fused lookup + Eq. 3: a path that collided stops being looked up at the hit
            pos = np.ascontiguousarray(rollout.positions, dtype=np.float64)
            rows = np.ascontiguousarray(travel if travel.ndim == 2 else travel[None, :])
            out = np.empty(len(pos))
            _cost_field_nb(
                pos,
                rows,
                L,
                self.weight,
                self.clearance,
                self.floor,
                self.collision_cost,
                field.values,
                field.x0,
                field.y0,
                1.0 / field.res,
                out,
            )
            return out
        d = np.ascontiguousarray(self.world.distance(rollout.positions), dtype=np.float64)
        out = np.empty(len(d))
        rows = np.ascontiguousarray(travel if travel.ndim == 2 else travel[None, :])
        _cost_nb(d, rows, L, self.weight, self.clearance, self.floor, self.collision_cost, out)
        return out

    def _field(self) -> DistanceField | None:
        """The world's distance field (:mod:`harness.distance_field`) when it offers one."""
        field = getattr(self.world, "field", None)
        return field if isinstance(field, DistanceField) else None

    def tabulate(self, space, simulator) -> np.ndarray | None:
        """Costs of every configuration in flat (C) order, sharing path prefixes; or None
        when this pair of simulator and world has no fast path (the caller then evaluates
        directly).

        The grid's configurations form a tree: all those with the same first j curvatures
        share the first j arcs. Level j holds one state per prefix (end pose, running
        d_obs_min, best cost so far), so the sample points of segment j are visited once
        per prefix of length j+1, not once per configuration: ~(1 + 1/n + ...) times the
        last segment's work instead of ndim times. A prefix that already collided (and can
        no longer improve) is copied to its children without any work. The arithmetic is
        the simulator's and the world's, operation for operation, so a table entry equals
        the direct evaluation of that configuration to the bit.
        """
        field = self._field()
        arcs = getattr(simulator, "arcs", None)  # the documented protocol of harness.arcs
        if field is None or not isinstance(arcs, ArcPaths) or space.ndim != arcs.ndim:
            return None
        n = space.n_per_dim
        seg, s_local = arcs.segment_length, arcs.s_local
        m = len(s_local)
        L = self._length(arcs.travel)
        x0, y0, th0 = arcs.start
        vals, fx0, fy0, inv = field.values, field.x0, field.y0, 1.0 / field.res
        d0 = float(field.lookup(np.array([[x0, y0]]))[0])
        xs, ys, ths = np.array([x0]), np.array([y0]), np.array([th0])
        dmin = np.array([np.inf])
        best = np.array([np.inf])
        pen = np.array([np.inf])
        _start_nb(d0, arcs.travel[0], L, self.weight, self.clearance, self.floor, dmin, pen, best)
        for j in range(space.ndim):
            kap = np.ascontiguousarray(space.grid_values(j), dtype=np.float64)
            dx, dy = local_arcs(kap, s_local)
            travel = np.ascontiguousarray(arcs.travel[1 + j * m : 1 + (j + 1) * m])
            last = j == space.ndim - 1
            size = len(xs) * n
            nbest = np.empty(size)
            if last:
                nx = ny = nth = ndm = npen = np.empty(0)
            else:
                nx, ny, nth, ndm, npen = (np.empty(size) for _ in range(5))
            _expand_nb(
                xs,
                ys,
                ths,
                dmin,
                pen,
                best,
                kap,
                dx,
                dy,
                travel,
                seg,
                L,
                self.weight,
                self.clearance,
                self.floor,
                self.collision_cost,
                vals,
                fx0,
                fy0,
                inv,
                last,
                nx,
                ny,
                nth,
                ndm,
                npen,
                nbest,
            )
            xs, ys, ths, dmin, pen, best = nx, ny, nth, ndm, npen, nbest
        return best


def eq3_numpy(
    d: np.ndarray,
    travel: np.ndarray,
    L: float,
    weight: float,
    clearance: float,
    floor: float,
    collision_cost: float = 0.0,
) -> np.ndarray:
    """Reference Eq. 3 on wall distances ``d`` (b, m) and travel (b, m)."""
    run = np.minimum.accumulate(d, axis=1)
    dmin = np.maximum(run, floor)
    q = clearance / dmin
    best = np.min((L - travel) + weight * (q * q), axis=1)
    return np.where(run[:, -1] <= floor, best + collision_cost, best)


@numba.njit(cache=True)
def _cost_nb(d, travel, L, weight, clearance, floor, hit, out):
    b, m = d.shape
    pen_floor = weight * ((clearance / floor) * (clearance / floor))
    shared = travel.shape[0] == 1  # one travel row for the whole batch
    for r in range(b):
        t = 0 if shared else r
        dmin = np.inf
        best = np.inf
        for i in range(m):
            di = d[r, i]
            if di < dmin:
                dmin = di
            dm = dmin if dmin > floor else floor
            q = clearance / dm
            c = (L - travel[t, i]) + weight * (q * q)
            if c < best:
                best = c
            if dmin <= floor and pen_floor >= best:
                break  # every later point costs at least pen_floor
        out[r] = best + hit if dmin <= floor else best


@numba.njit(cache=True)
def _cost_field_nb(pos, travel, L, weight, clearance, floor, hit, vals, fx0, fy0, inv, out):
    b, m = pos.shape[0], pos.shape[1]
    pen_floor = weight * ((clearance / floor) * (clearance / floor))
    shared = travel.shape[0] == 1
    for r in range(b):
        t = 0 if shared else r
        dmin = np.inf
        best = np.inf
        for i in range(m):
            di = _bilinear(vals, fx0, fy0, inv, pos[r, i, 0], pos[r, i, 1])
            if di < dmin:
                dmin = di
            dm = dmin if dmin > floor else floor
            q = clearance / dm
            c = (L - travel[t, i]) + weight * (q * q)
            if c < best:
                best = c
            if dmin <= floor and pen_floor >= best:
                break
        out[r] = best + hit if dmin <= floor else best


@numba.njit(cache=True)
def _start_nb(d0, t0, L, weight, clearance, floor, dmin, pen, best):
    dmin[0] = d0
    dm = d0 if d0 > floor else floor
    q = clearance / dm
    pen[0] = weight * (q * q)
    best[0] = (L - t0) + pen[0]


@numba.njit(cache=True)
def _expand_nb(
    xs,
    ys,
    ths,
    dmin,
    pen,
    best,
    kap,
    dx,
    dy,
    travel,
    seg,
    L,
    weight,
    clearance,
    floor,
    hit,
    vals,
    fx0,
    fy0,
    inv,
    last,
    nx,
    ny,
    nth,
    ndm,
    npen,
    nbest,
):
    n = kap.shape[0]
    m = travel.shape[0]
    q = clearance / floor
    pen_floor = weight * (q * q)
    for p in range(xs.shape[0]):
        x, y, th = xs[p], ys[p], ths[p]
        c = math.cos(th)
        s = math.sin(th)
        dead = dmin[p] <= floor and pen_floor >= best[p]
        for k in range(n):
            out = p * n + k
            dm0 = dmin[p]
            pn = pen[p]
            bst = best[p]
            px, py = x, y
            if not dead:
                for i in range(m):
                    px = x + (c * dx[k, i] - s * dy[k, i])
                    py = y + (s * dx[k, i] + c * dy[k, i])
                    di = _bilinear(vals, fx0, fy0, inv, px, py)
                    if di < dm0:
                        dm0 = di
                        dmc = dm0 if dm0 > floor else floor
                        qq = clearance / dmc
                        pn = weight * (qq * qq)
                    cst = (L - travel[i]) + pn
                    if cst < bst:
                        bst = cst
                    if dm0 <= floor and pen_floor >= bst:
                        break
            nbest[out] = bst + hit if last and dm0 <= floor else bst
            if not last:
                nx[out] = px
                ny[out] = py
                nth[out] = th + kap[k] * seg
                ndm[out] = dm0
                npen[out] = pn


@hookimpl
def register_heuristics(register):
    register("path-clearance", PathClearance)
