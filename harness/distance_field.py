"""A distance field: wall distances on a raster, read with bilinear interpolation.

A harness service any world may offer: a world whose ``field`` attribute is a
:class:`DistanceField` lets a heuristic read distances in compiled code (path-clearance's
fused cost and tabulation kernels do), through :func:`bilinear_at`, the same arithmetic
:meth:`DistanceField.lookup` runs, so both give the same costs to the bit. numba is a
required dependency of hillbench; :func:`bilinear_numpy` is the reference the tests hold the
compiled lookup to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class DistanceField:
    """A signed distance raster: ``values[iy, ix]`` at ``(x0 + ix*res, y0 + iy*res)``.

    Positive in the free corridor, negative inside the walls; ``lookup`` interpolates
    bilinearly and clamps at 0, and returns 0 outside the raster (which lies in the walls).
    """

    values: np.ndarray  # float32 (ny, nx)
    x0: float
    y0: float
    res: float

    def lookup(self, points: np.ndarray) -> np.ndarray:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        flat = pts.reshape(-1, 2)
        out = np.empty(len(flat))
        _lookup_nb(self.values, self.x0, self.y0, 1.0 / self.res, flat, out)
        return out.reshape(pts.shape[:-1])


def bilinear_numpy(
    values: np.ndarray, x0: float, y0: float, inv_res: float, pts: np.ndarray
) -> np.ndarray:
    """The reference bilinear lookup (same arithmetic, in the same order, as the kernel);
    the tests hold the compiled lookup to it."""
    ny, nx = values.shape
    fx = (pts[:, 0] - x0) * inv_res
    fy = (pts[:, 1] - y0) * inv_res
    ix = np.floor(fx)
    iy = np.floor(fy)
    inside = (ix >= 0) & (iy >= 0) & (ix < nx - 1) & (iy < ny - 1)
    ixc = np.where(inside, ix, 0).astype(np.int64)
    iyc = np.where(inside, iy, 0).astype(np.int64)
    tx = fx - ix
    ty = fy - iy
    v00 = values[iyc, ixc]
    v01 = values[iyc, ixc + 1]
    v10 = values[iyc + 1, ixc]
    v11 = values[iyc + 1, ixc + 1]
    a = v00 + tx * (v01 - v00)
    b = v10 + tx * (v11 - v10)
    d = a + ty * (b - a)
    return np.where(inside & (d > 0.0), d, 0.0)


@numba.njit(cache=True, inline="always")
def bilinear_at(values, x0, y0, inv_res, x, y):
    """One bilinear lookup, clamped at 0; 0 outside the raster. Shared with the
    path-clearance tabulation kernel so a table and a direct evaluation agree to the bit."""
    ny, nx = values.shape
    fx = (x - x0) * inv_res
    fy = (y - y0) * inv_res
    ix = math.floor(fx)
    iy = math.floor(fy)
    if ix < 0 or iy < 0 or ix >= nx - 1 or iy >= ny - 1:
        return 0.0
    tx = fx - ix
    ty = fy - iy
    i = int(ix)
    j = int(iy)
    v00 = values[j, i]
    v01 = values[j, i + 1]
    v10 = values[j + 1, i]
    v11 = values[j + 1, i + 1]
    a = v00 + tx * (v01 - v00)
    b = v10 + tx * (v11 - v10)
    d = a + ty * (b - a)
    return d if d > 0.0 else 0.0


@numba.njit(cache=True)
def _lookup_nb(values, x0, y0, inv_res, pts, out):
    for k in range(pts.shape[0]):
        out[k] = bilinear_at(values, x0, y0, inv_res, pts[k, 0], pts[k, 1])
