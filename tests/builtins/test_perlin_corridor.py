"""perlin-corridor: deterministic per seed, the documented geometry, a distance field that
agrees with shapely, corridors the robot can pass."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from harness import ControlSpace
from harness.distance_field import bilinear_numpy
from plugins.heuristics.path_clearance import PathClearance
from plugins.simulators.diff_drive import DiffDrive
from plugins.worlds.perlin_corridor import PRESETS, PerlinCorridor, perlin_1d

FAST = {"resolution": 0.001}  # where the field's accuracy is not under test


def _world(seed: int, **kw) -> PerlinCorridor:
    return PerlinCorridor(np.random.default_rng(seed), **kw)


@pytest.fixture(scope="module")
def wide() -> PerlinCorridor:
    w = _world(11, preset="wide")
    w.field  # noqa: B018 - build it once for the module
    return w


def test_same_seed_same_corridor_other_seed_other_corridor():
    a, b, c = _world(5, preset="thin"), _world(5, preset="thin"), _world(6, preset="thin")
    assert a.describe() == b.describe()
    np.testing.assert_array_equal(a.centreline, b.centreline)
    assert a.free.equals_exact(b.free, 0.0)
    assert not a.free.equals_exact(c.free, 1e-6)


def test_perlin_noise_is_bounded_and_interpolates_zero_at_lattice_points():
    g = np.random.default_rng(0).uniform(-1, 1, 50)
    t = np.linspace(0, 48, 100001)
    v = perlin_1d(t, g)
    assert np.abs(v).max() <= 1.0
    np.testing.assert_allclose(perlin_1d(np.arange(48.0), g), 0.0, atol=1e-15)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_constrictions_follow_the_preset(preset):
    lengths, widths = [], []
    for seed in range(12):
        w = _world(seed, preset=preset)
        p = w.params
        for con in w.constrictions:
            lengths.append(con["length"])
            widths.append(con["width"])
            assert abs(con["offset"]) <= p["gap_offset"] * con["width"] / 2 + 1e-15
            assert con["s"] >= p["clear_start"]
    ln, wd = PRESETS[preset]["constriction_length"], PRESETS[preset]["constriction_width"]
    assert min(lengths) >= ln * 0.5 and max(lengths) <= ln * 1.5
    assert min(widths) >= wd * 0.8 and max(widths) <= wd * 1.2
    assert np.mean(lengths) == pytest.approx(ln, rel=0.2)
    assert np.mean(widths) == pytest.approx(wd, rel=0.1)


def test_gap_width_is_the_remaining_free_width(wide):
    con = wide.constrictions[0]
    # the free corridor's cross-section at the middle of the constriction
    s_mid = np.array([con["s"] + con["length"] / 2 + wide.params["lead_in"]])
    xy, th = wide._pose(s_mid)
    n = np.array([-np.sin(th[0]), np.cos(th[0])])
    line = shapely.LineString([xy[0] - 0.5 * n, xy[0] + 0.5 * n])
    cut = wide.free.intersection(line)
    assert cut.length == pytest.approx(con["width"], abs=1e-6)


def test_options_override_presets_and_bad_options_say_which():
    w = _world(1, preset="thin", constriction_width=0.02, half_width=0.12, **FAST)
    assert w.params["constriction_width"] == 0.02 and w.params["half_width"] == 0.12
    with pytest.raises(ValueError, match="preset"):
        _world(1, preset="medium")
    with pytest.raises(ValueError, match="half_width"):
        _world(1, half_width=0.6)  # 0.6 * 2.1 >= 1: the inner wall would fold
    with pytest.raises(ValueError, match="gap_offset"):
        _world(1, gap_offset=1.0)


def test_geometry_attributes(wide):
    box = shapely.box(*wide.bounds)
    assert wide.free.is_valid and wide.walls.is_valid
    assert wide.walls.union(wide.free).area == pytest.approx(box.area, rel=1e-9)
    assert wide.walls.intersection(wide.free).area == pytest.approx(0.0, abs=1e-9)
    assert wide.start == (0.0, 0.0, 0.0)
    assert wide.free.contains(shapely.Point(0, 0))
    assert wide.centreline.shape[1] == 2
    import json

    json.dumps(wide.describe())  # JSON-able


def test_centreline_is_drivable_and_clear(wide):
    # curvature of the sampled centreline never exceeds the robot's turning rate
    d = np.diff(wide.centreline, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    step = np.linalg.norm(d, axis=1)
    kappa = np.diff(heading) / step[1:]
    assert np.abs(kappa).max() <= wide.params["max_curvature"] * (1 + 1e-6)
    # every point of the centreline keeps the guaranteed clearance
    p = wide.params
    ds = p["centreline_spacing"]
    # from the start to one half-width before the closed far end
    ahead = wide.centreline[int(p["lead_in"] / ds) : -int(p["half_width"] / ds) - 1]
    clearance = wide.exact_distance(ahead)
    w_min = min(c["width"] for c in wide.constrictions)
    assert clearance.min() >= (1 - p["gap_offset"]) * w_min / 2 - 1e-9


def test_distance_field_agrees_with_shapely_near_walls(wide):
    """Documented error: below the raster resolution (0.5 mm) in the free corridor."""
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = wide.bounds
    pts = rng.uniform([x0, y0], [x1, y1], size=(20000, 2))
    exact = wide.exact_distance(pts)
    near = pts[(exact > 0) & (exact < 0.05)][:3000]
    err = wide.distance(near) - wide.exact_distance(near)
    assert len(near) > 500
    assert np.abs(err).max() < wide.params["resolution"]
    # inside the walls the distance is 0 (a collision); far outside the raster too
    inside = pts[exact == 0][:2000]
    assert np.all(wide.distance(inside) <= wide.params["resolution"])
    assert np.all(wide.distance(np.array([[x0 - 1, y0], [x1 + 5, y1 + 5]])) == 0)


def test_compiled_lookup_equals_numpy_reference(wide):
    f = wide.field
    pts = np.random.default_rng(1).uniform([-0.3, -0.3], [2.1, 0.6], size=(5000, 2))
    ref = bilinear_numpy(f.values, f.x0, f.y0, 1.0 / f.res, pts)
    np.testing.assert_array_equal(wide.distance(pts), ref)


def _clear_configurations(world, ndiv: int) -> int:
    """How many configurations of the 4-D grid over ±2.1 rad/m drive all 1.2 m without
    touching a wall. Eq. 3 with a tiny weight makes that a threshold on the table: a clear
    path ends at cost weight (0.01/d)^2 < 1e-3 when d > 0.3 mm, a colliding one costs at
    least min(L - travel before the hit, weight * 1e4) >= 5e-3."""
    space = ControlSpace(4, ndiv, -2.1, 2.1)
    sim = DiffDrive(space, world)
    table = PathClearance(space, None, world, weight=1e-6).tabulate(space, sim)
    return int(np.count_nonzero(table < 1e-3))


def test_wide_corridors_are_traversable_by_coarse_control():
    for seed in range(4):
        assert _clear_configurations(_world(seed, preset="wide", **FAST), 3) > 0, seed


def test_thin_corridors_are_mostly_traversable_by_fine_control():
    """Not guaranteed for every corridor (see the class docstring); 19 of 20 seeds measured."""
    passed = [
        _clear_configurations(_world(seed, preset="thin", **FAST), 5) > 0 for seed in range(3)
    ]
    assert sum(passed) >= 2, passed
