"""How a recording looks: the colours, the cost scale and the control-space projections."""

from __future__ import annotations

import functools

import numpy as np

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

#: The same colours packed as 0xRRGGBBAA, the form rerun stores (no conversion when sent).
COST_RGBA = (
    (COST_LUT[:, 0].astype(np.uint32) << 24)
    | (COST_LUT[:, 1].astype(np.uint32) << 16)
    | (COST_LUT[:, 2].astype(np.uint32) << 8)
    | COST_LUT[:, 3]
)

BEST = (255, 55, 45, 255)
SWEEP = (90, 200, 255, 255)
MOVE = (240, 240, 240, 255)
RESTART = (230, 60, 200, 255)
MINIMUM = (80, 220, 120, 255)
#: The "target reached" marker (green); each target's line takes its own colour from TARGETS,
#: none of them green, all readable on the viewer's dark and light themes.
REACHED = (40, 200, 90, 255)
TARGETS = (
    (255, 150, 30, 255),
    (170, 110, 255, 255),
    (30, 190, 230, 255),
    (230, 200, 40, 255),
    (250, 100, 170, 255),
    (160, 110, 60, 255),
)
CANDIDATE = (110, 150, 220, 255)
AXIS = (120, 120, 130, 255)


def target_colour(k: int) -> tuple[int, int, int, int]:
    """The colour of the k-th target's line (never the reached marker's white)."""
    return TARGETS[k % len(TARGETS)]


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

    def packed(self, costs: np.ndarray) -> np.ndarray:
        """:meth:`colours` as uint32 0xRRGGBBAA (per-cycle columns are sent in this form)."""
        return COST_RGBA[(self.unit(costs) * 255).astype(np.intp)]

    def height(self, costs: np.ndarray) -> np.ndarray:
        z = (np.asarray(costs, dtype=np.float64) - self.lo) / (self.z_hi - self.lo)
        return np.clip(z, 0.0, 1.2) * 0.35


#: Above 3 dimensions the control space is drawn in parallel coordinates: axis j (c_{j+1})
#: is the vertical line at x = j * PARALLEL_WIDTH / (ndim - 1), u = 0 at the bottom (y = 1,
#: 2-D views point y down) and u = 1 at the top (y = 0).
PARALLEL_WIDTH = 1.6
PARALLEL_LIMIT = 3


@functools.lru_cache(maxsize=64)
def parallel_x(ndim: int) -> np.ndarray:
    """The x of each axis in parallel coordinates."""
    return np.linspace(0.0, PARALLEL_WIDTH, ndim, dtype=np.float32)


def polylines(u: np.ndarray) -> np.ndarray:
    """Parallel coordinates: (m, ndim, 2) polylines from normalised indices ``u`` (m, ndim)."""
    m, ndim = u.shape
    out = np.empty((m, ndim, 2), dtype=np.float32)
    out[..., 0] = parallel_x(ndim)
    out[..., 1] = 1.0 - u
    return out


def project(u: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
    """Control-space points in 3D from normalised indices ``u`` (m, ndim), ndim <= 3: the unit
    cube for 3 dimensions; with 1 or 2 the free axis is ``z`` (the cost's height)."""
    m, ndim = u.shape
    if ndim == 3:
        return u.astype(np.float32)
    out = np.zeros((m, 3), dtype=np.float32)
    out[:, :ndim] = u
    if z is not None:
        out[:, 2] = z
    return out
