"""The paper's robot world (section 4): a single corridor whose centreline bends with 1-D
Perlin noise, narrowed by constrictions.

Geometry is exact (shapely polygons); the fast distance queries the heuristic makes go
through a distance field: scipy's Euclidean distance transform on a fine raster, read
with bilinear interpolation. The field is built lazily, on the first ``distance()`` call,
so a trial whose costs come from a cached table never pays for it.

Noise: a short numpy Perlin implementation rather than pyfastnoiselite or vnoise, because
(1) every random number then comes from the trial's numpy Generator, so one seed gives one
corridor on every platform with no second seeding scheme; (2) 1-D gradient noise is a dozen
lines; (3) it adds no compiled dependency (vnoise is unmaintained since 2021,
pyfastnoiselite is a young Cython wrapper seeded by a C int).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.ndimage import distance_transform_edt

from harness import check_size, hookimpl
from harness.distance_field import DistanceField

VERSION = "2"

#: The two corridors of the paper's Fig. 6; every other parameter has one default.
PRESETS = {
    "wide": {"constriction_length": 0.05, "constriction_width": 0.05},
    "thin": {"constriction_length": 0.15, "constriction_width": 0.01},
}


# ---------------------------------------------------------------------------- noise


def perlin_1d(t: np.ndarray, gradients: np.ndarray) -> np.ndarray:
    """Classic 1-D gradient (Perlin) noise in [-1, 1] at ``t >= 0``.

    ``gradients[i]`` in [-1, 1] is the slope at lattice point ``i``; between lattice points
    the two linear ramps are blended with the quintic fade 6f^5 - 15f^4 + 10f^3. The raw
    value is at most 0.5 in magnitude (at f = 1/2 with gradients ±1), hence the factor 2.
    """
    i = np.floor(t).astype(np.int64)
    f = t - i
    u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0)
    n0 = gradients[i] * f
    n1 = gradients[i + 1] * (f - 1.0)
    return 2.0 * ((1.0 - u) * n0 + u * n1)


def fractal_noise(
    t: np.ndarray, rng: np.random.Generator, octaves: int, persistence: float
) -> np.ndarray:
    """Sum of ``octaves`` Perlin octaves (frequency doubling), normalised to [-1, 1]."""
    total = np.zeros_like(t)
    norm = 0.0
    for o in range(octaves):
        freq, amp = 2.0**o, persistence**o
        grads = rng.uniform(-1.0, 1.0, size=int(math.ceil(t.max() * freq)) + 2)
        total += amp * perlin_1d(t * freq, grads)
        norm += amp
    return total / norm


# ---------------------------------------------------------------------------- the world


class PerlinCorridor:
    """A Perlin-noise corridor with constrictions (the paper's wide and thin paths).

    The centreline's curvature is ``max_curvature * clip(amplitude * noise(s / wavelength))``
    with ``noise`` fractal 1-D Perlin noise in [-1, 1], so it never bends tighter than the
    robot can turn. The walls sit ``half_width`` either side of the centreline, except in
    constrictions: rectangular narrowings ``length`` long (along the centreline) that leave a
    free gap ``width`` wide. **"width" is the remaining gap, not the narrowing**: with the
    thin preset's 1 cm gap a robot at the gap's centre has 5 mm clearance, and Eq. 3's penalty
    there is 0.1 (0.01 / 0.005)^2 = 0.4, which is where the paper's thin-path mean minimum
    cost (0.45) sits. The gap's centre is offset sideways by at most ``gap_offset * width / 2``,
    so it always contains the centreline.

    Guarantee (by construction, checked at build time): the centreline is a path the robot
    can drive (|curvature| <= ``max_curvature``, starting at ``start``, aligned with it) and its
    clearance is at least ``(1 - gap_offset) * width_min / 2`` everywhere. Whether a
    piecewise-constant control of a given grid threads every gap is NOT guaranteed (coarse
    control often cannot on thin paths, which is the paper's point). Measured on seeds 0-19
    (4 curvatures of ±2.1 rad/m held 0.3 m, no wall touched over 1.2 m): wide, some coarse
    (ndiv 3) and some fine (ndiv 5) control passes in 20/20 corridors; thin, coarse 8/20,
    fine 19/20. The tests check wide-coarse and thin-fine on a few seeds.

    Options (defaults; ``preset`` fixes the constriction size):
      preset: "wide" (constrictions 0.05 m long, 0.05 m gap) or "thin" (0.15 m, 0.01 m).
      constriction_length, constriction_width: mean length and gap width (m); preset values.
      length_jitter (0.5), width_jitter (0.2), spacing_jitter (0.5): each constriction's
        length / width / the distance to the next one is the mean times U[1 - j, 1 + j].
      constriction_spacing (1.2): mean distance (m) between constriction starts; the first
        starts U[clear_start, clear_start + spacing] after the start. The paper gives no
        spacing; 1.2 m (about one constriction per 1.2 m control horizon) is calibrated on
        its mean minimum costs. With 0.4 m (three per horizon) the thin-path optimum is
        nearly always to stop before the first gap: mean grid minimum 0.97 on 16 corridors
        against the paper's 0.45, and K up to 33**3 ties. With 1.2 m the means are wide
        0.033 / 0.020 and thin 0.54 / 0.51 (coarse / fine) against the paper's 0.041 /
        0.0285 and 0.85 / 0.45.
      clear_start (0.05): no constriction begins within this distance of the start.
      gap_offset (0.5): the gap centre moves sideways by U[-1, 1] * gap_offset * width / 2.
      half_width (0.1): base half-width of the corridor (m).
      max_curvature (2.1): the robot's turning rate (rad/m), the bound on the centreline.
      amplitude (2.0): noise gain before clipping at ±1 (larger = more time at the bound).
      wavelength (0.5): lattice spacing (m) of the base noise octave.
      octaves (2), persistence (0.5): fractal noise octaves and their amplitude ratio.
      length (2.2): centreline length (m) in all, of which ``lead_in`` lies behind the start.
      lead_in (0.2): corridor behind the start, so the start is not on a wall.
      run_out (1.3): corridor beyond the finish line (m), so that a closed-loop drive's
        last plans (ndim * 0.3 m of look-ahead: 1.2 m for the paper's 4 segments) stay in
        the corridor; the finish ``end`` lies ``length - lead_in - run_out`` along the
        centreline from the start. Changes no geometry.
      centreline_spacing (0.002): sample spacing (m) of the centreline and wall outlines.
      resolution (0.0005): distance-field raster spacing (m); the lookup error is below it.
      margin (0.02): wall thickness (m) kept around the corridor in ``walls`` and the raster.

    Attributes: ``free`` (corridor Polygon), ``walls`` (bounding box minus ``free``: a Polygon
    with one hole), ``centreline`` (n, 2), ``start`` (x, y, heading) = (0, 0, 0), ``bounds``,
    ``constrictions`` (list of dicts), ``field`` (the :class:`DistanceField`, built on use),
    ``end`` (the closed loop's finish, m along the centreline from the start; None when
    ``run_out`` leaves no corridor). :meth:`progress` measures distance along the centreline.
    """

    version = VERSION

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        preset: str = "wide",
        constriction_length: float | None = None,
        constriction_width: float | None = None,
        length_jitter: float = 0.5,
        width_jitter: float = 0.2,
        spacing_jitter: float = 0.5,
        constriction_spacing: float = 1.2,
        clear_start: float = 0.05,
        gap_offset: float = 0.5,
        half_width: float = 0.1,
        max_curvature: float = 2.1,
        amplitude: float = 2.0,
        wavelength: float = 0.5,
        octaves: int = 2,
        persistence: float = 0.5,
        length: float = 2.2,
        lead_in: float = 0.2,
        centreline_spacing: float = 0.002,
        resolution: float = 0.0005,
        margin: float = 0.02,
        run_out: float = 1.3,
    ) -> None:
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
        p = dict(PRESETS[preset])
        if constriction_length is not None:
            p["constriction_length"] = float(constriction_length)
        if constriction_width is not None:
            p["constriction_width"] = float(constriction_width)
        self.params = {
            "preset": preset,
            **p,
            "length_jitter": float(length_jitter),
            "width_jitter": float(width_jitter),
            "spacing_jitter": float(spacing_jitter),
            "constriction_spacing": float(constriction_spacing),
            "clear_start": float(clear_start),
            "gap_offset": float(gap_offset),
            "half_width": float(half_width),
            "max_curvature": float(max_curvature),
            "amplitude": float(amplitude),
            "wavelength": float(wavelength),
            "octaves": int(octaves),
            "persistence": float(persistence),
            "length": float(length),
            "lead_in": float(lead_in),
            "centreline_spacing": float(centreline_spacing),
            "resolution": float(resolution),
            "margin": float(margin),
            "run_out": float(run_out),
        }
        self._check()
        check_size(
            "centreline_spacing",
            centreline_spacing,
            length / centreline_spacing,
            "raise centreline_spacing (the outline's sample spacing, m)",
        )
        # a rare draw bends the corridor back onto itself; draw again (still one seed, one world)
        for attempt in range(50):
            if self._generate(rng):
                self.attempts = attempt + 1
                break
        else:
            raise ValueError(
                "could not draw a corridor that does not cross itself in 50 attempts; "
                "lower amplitude or length, or raise wavelength"
            )
        x0, y0, x1, y1 = self.bounds  # the distance field's raster: refused here if too big
        cells = math.ceil((x1 - x0) / resolution + 1) * math.ceil((y1 - y0) / resolution + 1)
        check_size("resolution", resolution, cells, "raise resolution (the raster's spacing, m)")
        self._field: DistanceField | None = None
        self._tree = None
        # the closed loop's finish line (harness/engine/drive.py): None when no corridor is left
        q = self.params
        finish = q["length"] - q["lead_in"] - q["run_out"]
        self.end: float | None = finish if finish > 0 else None

    def _check(self) -> None:
        p = self.params
        for key in (
            "constriction_length",
            "constriction_width",
            "constriction_spacing",
            "half_width",
            "max_curvature",
            "wavelength",
            "length",
            "lead_in",
            "centreline_spacing",
            "resolution",
            "margin",
        ):
            if not p[key] > 0:
                raise ValueError(f"{key} must be > 0, got {p[key]!r}")
        for key in ("length_jitter", "width_jitter", "spacing_jitter"):
            if not 0 <= p[key] < 1:
                raise ValueError(f"{key} must be in [0, 1), got {p[key]!r}")
        if not 0 <= p["gap_offset"] < 1:
            raise ValueError(f"gap_offset must be in [0, 1), got {p['gap_offset']!r}")
        if p["constriction_width"] * (1 + p["width_jitter"]) >= 2 * p["half_width"]:
            raise ValueError(
                "constriction_width * (1 + width_jitter) must be below 2 * half_width "
                f"(a gap narrower than the corridor), got {p['constriction_width']} and "
                f"half_width {p['half_width']}"
            )
        if p["half_width"] * p["max_curvature"] >= 1:
            raise ValueError(
                "half_width * max_curvature must be < 1, or the inner wall folds on bends"
            )
        if p["octaves"] < 1:
            raise ValueError(f"octaves must be >= 1, got {p['octaves']!r}")
        if not p["run_out"] >= 0:
            raise ValueError(f"run_out must be >= 0, got {p['run_out']!r}")
        if p["lead_in"] >= p["length"]:
            raise ValueError("lead_in must be shorter than length")

    # ---- generation

    def _generate(self, rng: np.random.Generator) -> bool:
        p = self.params
        ds = p["centreline_spacing"]
        n = int(math.ceil(p["length"] / ds))
        s = np.linspace(0.0, n * ds, n + 1)
        t = (s[:-1] + 0.5 * ds) / p["wavelength"]  # curvature held over each step
        noise = fractal_noise(t, rng, p["octaves"], p["persistence"])
        kappa = p["max_curvature"] * np.clip(p["amplitude"] * noise, -1.0, 1.0)
        heading = np.concatenate(([0.0], np.cumsum(kappa * ds)))
        # exact arcs per step: chord length 2 sin(k ds / 2) / k along the mid heading
        chord = ds * np.sinc(kappa * ds / (2 * np.pi))
        mid = heading[:-1] + 0.5 * kappa * ds
        xy = np.zeros((n + 1, 2))
        xy[1:, 0] = np.cumsum(chord * np.cos(mid))
        xy[1:, 1] = np.cumsum(chord * np.sin(mid))
        # put the start (lead_in along the centreline) at the origin, heading along +x
        k0 = int(round(p["lead_in"] / ds))
        c, sn = math.cos(-heading[k0]), math.sin(-heading[k0])
        rot = np.array([[c, -sn], [sn, c]])
        xy = (xy - xy[k0]) @ rot.T
        heading = heading - heading[k0]
        self._s, self._xy, self._heading, self._kappa = s, xy, heading, kappa
        self._s_start = s[k0]

        self.constrictions = self._draw_constrictions(rng)
        left, right = self._outlines()
        free = shapely.Polygon(np.concatenate([left, right[::-1]]))
        if not free.is_valid:
            return False
        self.free = free
        self.centreline = xy
        self.start = (0.0, 0.0, 0.0)
        m = p["margin"]
        x0, y0, x1, y1 = free.bounds
        self.bounds = (x0 - m, y0 - m, x1 + m, y1 + m)
        self.walls = shapely.box(*self.bounds).difference(free)
        return True

    def _draw_constrictions(self, rng: np.random.Generator) -> list[dict]:
        p = self.params
        out = []
        end = self._s[-1] - 0.01
        at = self._s_start + p["clear_start"] + rng.uniform(0.0, 1.0) * p["constriction_spacing"]

        def jit(j: float) -> float:
            return float(rng.uniform(1.0 - j, 1.0 + j))

        while True:
            ln = p["constriction_length"] * jit(p["length_jitter"])
            wd = p["constriction_width"] * jit(p["width_jitter"])
            off = float(rng.uniform(-1.0, 1.0)) * p["gap_offset"] * wd / 2
            if at + ln > end:
                break
            out.append({"s": at - self._s_start, "length": ln, "width": wd, "offset": off})
            at += ln + p["constriction_spacing"] * jit(p["spacing_jitter"])
        return out

    def _pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centreline point and heading at arc lengths ``s`` (exact arcs between samples)."""
        ds = self.params["centreline_spacing"]
        i = np.clip((s / ds).astype(np.int64), 0, len(self._kappa) - 1)
        u = s - self._s[i]
        k = self._kappa[i]
        th = self._heading[i]
        chord = u * np.sinc(k * u / (2 * np.pi))
        mid = th + 0.5 * k * u
        xy = self._xy[i] + chord[:, None] * np.stack([np.cos(mid), np.sin(mid)], axis=1)
        return xy, th + k * u

    def _outlines(self) -> tuple[np.ndarray, np.ndarray]:
        """Left and right wall outlines, with exact steps at each constriction's ends."""
        hw = self.params["half_width"]
        s = self._s
        lat_l = np.full(len(s), hw)
        lat_r = np.full(len(s), -hw)
        extra_s, extra_l, extra_r, extra_o = [], [], [], []
        for order, con in enumerate(self.constrictions):
            a = con["s"] + self._s_start
            b = a + con["length"]
            lo, hi = con["offset"] - con["width"] / 2, con["offset"] + con["width"] / 2
            inside = (s > a) & (s < b)
            lat_l[inside] = hi
            lat_r[inside] = lo
            # two points at each end: the base wall, then the narrowed one (or back)
            extra_s += [a, a, b, b]
            extra_l += [hw, hi, hi, hw]
            extra_r += [-hw, lo, lo, -hw]
            extra_o += [4 * order + k for k in range(4)]
        key = np.concatenate([np.zeros(len(s)), 1.0 + np.array(extra_o, dtype=float)])
        all_s = np.concatenate([s, extra_s])
        order = np.lexsort((key, all_s))
        all_s = all_s[order]
        lat_l = np.concatenate([lat_l, extra_l])[order]
        lat_r = np.concatenate([lat_r, extra_r])[order]
        xy, th = self._pose(all_s)
        normal = np.stack([-np.sin(th), np.cos(th)], axis=1)
        return xy + normal * lat_l[:, None], xy + normal * lat_r[:, None]

    # ---- queries

    @property
    def field(self) -> DistanceField:
        """The signed distance raster, built on first use (about 0.1-0.3 s)."""
        if self._field is None:
            self._field = self._build_field()
        return self._field

    def _build_field(self) -> DistanceField:
        res = self.params["resolution"]
        x0, y0, x1, y1 = self.bounds
        nx = int(math.ceil((x1 - x0) / res)) + 1
        ny = int(math.ceil((y1 - y0) / res)) + 1
        mask = rasterise(self.free, x0, y0, res, nx, ny)
        # distances between grid nodes; the wall boundary lies between a free node and its
        # nearest wall node, on average half a step from each, hence the -res/2 both sides
        values = distance_transform_edt(mask) * res - 0.5 * res
        # Wall nodes only ever interpolate with a free node when they touch one (a cell's
        # corners), so only those need their true (negative) value, which is what a second
        # transform would give: -(res - res/2) beside a free node, -(sqrt2 res - res/2) at
        # a diagonal; every other wall node just needs to be negative.
        side = _touches(mask, diagonal=False)
        diag = _touches(mask, diagonal=True) & ~side
        wall = ~mask
        values[wall] = -res
        values[wall & diag] = -(math.sqrt(2.0) - 0.5) * res
        values[wall & side] = -0.5 * res
        # float32 halves the cache footprint of the lookups; 6e-8 m of rounding at 1 m
        values = np.ascontiguousarray(values, dtype=np.float32)
        return DistanceField(values, float(x0), float(y0), float(res))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) from each point ``(..., 2)`` to the nearest wall; 0 in a wall."""
        return self.field.lookup(points)

    def progress(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) along the centreline from the start to the centreline sample nearest
        each point ``(..., 2)`` (2 mm samples: within 1 mm); negative behind the start."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.centreline)
        pts = np.asarray(points, dtype=float)
        _, idx = self._tree.query(pts.reshape(-1, 2))
        return (self._s[idx] - self._s_start).reshape(pts.shape[:-1])

    def exact_distance(self, points: np.ndarray) -> np.ndarray:
        """The same from shapely (exact, slow): the reference the field is validated against."""
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, 2)
        d = shapely.distance(self.walls, shapely.points(flat))
        return np.asarray(d, dtype=float).reshape(pts.shape[:-1])

    def scene(self):
        """What a recording draws (``harness.scene``): the walls as a 2 cm relief, the ground
        and the centreline; the World view is framed on the corridor."""
        from harness.scene import LineStrips, Scene, extrude, ground

        centre = np.asarray(shapely.LineString(self.centreline).simplify(5e-4).coords)
        items = {"ground": ground(self.bounds)}
        walls = extrude(self.walls, 0.02)
        if walls is not None:
            items["walls"] = walls
        items["centreline"] = LineStrips([centre], colour=(90, 90, 100, 255), width=0.003)
        return Scene(items=items, frame=tuple(float(v) for v in self.free.bounds))

    def describe(self) -> dict:
        return {
            "params": dict(self.params),
            "start": list(self.start),
            "bounds": [float(b) for b in self.bounds],
            "constrictions": [
                {k: round(float(v), 6) for k, v in c.items()} for c in self.constrictions
            ],
            "attempts": self.attempts,
            "end": self.end,
        }


def _touches(mask: np.ndarray, diagonal: bool) -> np.ndarray:
    """Nodes with a True 4-neighbour (``diagonal`` False) or diagonal neighbour (True)."""
    out = np.zeros_like(mask)
    p = np.pad(mask, 1)
    shifts = (
        ((1, 1), (1, -1), (-1, 1), (-1, -1)) if diagonal else ((0, 1), (0, -1), (1, 0), (-1, 0))
    )
    ny, nx = mask.shape
    for dy, dx in shifts:
        out |= p[1 + dy : 1 + dy + ny, 1 + dx : 1 + dx + nx]
    return out


def rasterise(poly, x0: float, y0: float, res: float, nx: int, ny: int) -> np.ndarray:
    """Which grid nodes ``(x0 + i res, y0 + j res)`` lie inside a polygon (even-odd rule).

    A scanline fill in numpy: every outline edge is intersected with the node rows it
    spans, and each row is filled between consecutive crossings. Orders of magnitude faster
    than point-in-polygon tests per node.
    """
    rings = [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
    xs_all, rows_all = [], []
    for ring in rings:
        a, b = ring[:-1], ring[1:]
        ya = (a[:, 1] - y0) / res
        yb = (b[:, 1] - y0) / res
        lo = np.ceil(np.minimum(ya, yb))
        hi = np.ceil(np.maximum(ya, yb))  # rows j with min <= j < max (half-open: no doubles)
        count = (hi - lo).astype(np.int64)
        keep = count > 0
        a, b, ya, yb, lo, count = a[keep], b[keep], ya[keep], yb[keep], lo[keep], count[keep]
        edge = np.repeat(np.arange(len(a)), count)
        start = np.repeat(np.cumsum(count) - count, count)
        row = lo[edge] + (np.arange(len(edge)) - start)
        tt = (row - ya[edge]) / (yb[edge] - ya[edge])
        xs = (a[edge, 0] + tt * (b[edge, 0] - a[edge, 0]) - x0) / res
        xs_all.append(xs)
        rows_all.append(row.astype(np.int64))
    xs = np.concatenate(xs_all)
    rows = np.concatenate(rows_all)
    order = np.lexsort((xs, rows))
    xs, rows = xs[order], rows[order]
    mask = np.zeros((ny, nx), dtype=bool)
    # crossings come in pairs per row: fill nodes with x in [x_in, x_out)
    start = np.clip(np.ceil(xs[0::2]), 0, nx).astype(np.int64)
    stop = np.clip(np.ceil(xs[1::2]), 0, nx).astype(np.int64)
    r = rows[0::2]
    ok = (stop > start) & (r >= 0) & (r < ny)
    diff = np.zeros((ny, nx + 1), dtype=np.int32)
    np.add.at(diff, (r[ok], start[ok]), 1)
    np.add.at(diff, (r[ok], stop[ok]), -1)
    mask[:] = np.cumsum(diff[:, :-1], axis=1) > 0
    return mask


@hookimpl
def register_worlds(register):
    register("perlin-corridor", PerlinCorridor)
