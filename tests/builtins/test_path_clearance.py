"""path-clearance (Eq. 3) on hand-computed cases, and its fast paths against the reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness import ControlSpace, Rollout
from plugins.heuristics.path_clearance import PathClearance, eq3_numpy
from plugins.simulators.diff_drive import DiffDrive
from plugins.worlds.perlin_corridor import PerlinCorridor

SPACE = ControlSpace(4, 3, -2.1, 2.1)


class StraightCorridor:
    """|y| < half_width for x < end (a wall across the corridor at x = end, if given)."""

    start = (0.0, 0.0, 0.0)

    def __init__(self, half_width: float, end: float = np.inf) -> None:
        self.half_width, self.end = half_width, end

    def distance(self, points):
        x, y = points[..., 0], points[..., 1]
        d = np.minimum(self.half_width - np.abs(y), self.end - x)
        return np.maximum(d, 0.0)


def _straight(world, controls=(0.0, 0.0, 0.0, 0.0)):
    sim = DiffDrive(SPACE, world)
    return PathClearance(SPACE, None, world), sim.rollout(np.array([controls]))


def test_straight_path_down_a_straight_corridor():
    # wall distance 0.1 all along: the penalty 0.1 (0.01/0.1)^2 = 0.001 is constant, so the
    # cost falls with travel and the minimum is at the end: (1.2 - 1.2) + 0.001
    h, r = _straight(StraightCorridor(0.1))
    assert h.cost(r)[0] == pytest.approx(0.001, abs=1e-15)
    h, r = _straight(StraightCorridor(0.02))
    assert h.cost(r)[0] == pytest.approx(0.1 * (0.01 / 0.02) ** 2, abs=1e-15)


def test_off_centre_path_uses_the_running_minimum():
    # a straight line at y = 0.05 in a corridor of half-width 0.1: clearance 0.05
    world = StraightCorridor(0.1)
    world.start = (0.0, 0.05, 0.0)
    h, r = _straight(world)
    assert h.cost(r)[0] == pytest.approx(0.1 * (0.01 / 0.05) ** 2, abs=1e-14)


def test_a_path_that_hits_a_wall_costs_its_best_point_before_the_hit():
    # wall across the corridor at x = 0.7. Before it, d(s) = min(0.1, 0.7 - s) and
    # h(s) = (1.2 - s) + 1e-5 / (0.7 - s)^2, minimal where (0.7 - s)^3 = 2e-5:
    # s* = 0.7 - 0.027144, h* = 0.5 + 0.027144 + 0.013572 = 0.540716 (continuous).
    h, r = _straight(StraightCorridor(0.1, end=0.7))
    cost = h.cost(r)[0]
    gap = (2e-5) ** (1 / 3)
    continuous = 0.5 + gap + 1e-5 / gap**2
    # on the 5 mm sample grid: the best sample point before the hit, computed by hand
    s = r.travel
    before = s[s < 0.7]
    by_hand = np.min((1.2 - before) + 0.1 * (0.01 / np.minimum(0.1, 0.7 - before)) ** 2)
    assert cost == pytest.approx(by_hand, rel=1e-12)
    assert cost == pytest.approx(continuous, abs=2e-3)
    assert cost < 1.2 - 0.7 + 0.1  # taken before the hit, not after (>= 1000 there)
    # with a collision cost the same path costs exactly that much more; a clear one does not
    hc = PathClearance(SPACE, None, StraightCorridor(0.1, end=0.7), collision_cost=1000.0)
    assert hc.cost(r)[0] == cost + 1000.0
    h, r = _straight(StraightCorridor(0.1))
    clear = PathClearance(SPACE, None, StraightCorridor(0.1), collision_cost=1000.0)
    assert clear.cost(r)[0] == h.cost(r)[0]


def test_collision_penalty_persists_after_leaving_the_wall():
    # distances: clear, then 0 (inside a wall) for one point, then clear again
    d = np.full((1, 241), 0.1)
    d[0, 100] = 0.0
    travel = np.linspace(0, 1.2, 241)
    got = eq3_numpy(d, travel[None], 1.2, 0.1, 0.01, 1e-4)[0]
    assert got == pytest.approx((1.2 - travel[99]) + 0.001, rel=1e-12)
    assert eq3_numpy(d, travel[None], 1.2, 0.1, 0.01, 1e-4, 7.0)[0] == got + 7.0


def test_start_inside_a_wall_is_the_floor_penalty():
    # d = 0 everywhere, clamped to 1e-4: h = (1.2 - s) + 1000, smallest at the end
    world = StraightCorridor(0.1)
    world.start = (0.0, 0.5, 0.0)
    h, r = _straight(world)
    assert h.cost(r)[0] == pytest.approx(0.1 * (0.01 / 1e-4) ** 2, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 1000.0]))
def test_compiled_cost_equals_numpy_reference(seed, collision_cost):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0, 0.1, size=(16, 37)) * (rng.random((16, 37)) > 0.02)
    travel = np.sort(rng.uniform(0, 1.2, 37))
    rollout = Rollout(controls=np.zeros((16, 4)), positions=np.zeros((16, 37, 2)), travel=travel)

    class Table:
        def distance(self, pts):
            return d

    h = PathClearance(SPACE, None, Table(), collision_cost=collision_cost)
    ref = eq3_numpy(
        d, np.broadcast_to(travel, d.shape), travel.max(), 0.1, 0.01, 1e-4, collision_cost
    )
    np.testing.assert_array_equal(h.cost(rollout), ref)


@pytest.fixture(scope="module")
def corridor():
    return PerlinCorridor(np.random.default_rng(4), preset="thin", resolution=0.001)


@pytest.mark.parametrize("collision_cost", [0.0, 1000.0])
def test_fused_field_path_equals_generic_distance_path(corridor, collision_cost):
    sim = DiffDrive(SPACE, corridor)
    r = sim.rollout(SPACE.values(SPACE.sample(np.random.default_rng(0), 300)))
    fused = PathClearance(SPACE, None, corridor, collision_cost=collision_cost).cost(r)

    class Plain:  # the same world seen only through distance(): no field fast path
        start = corridor.start

        def distance(self, pts):
            return corridor.distance(pts)

    generic = PathClearance(SPACE, None, Plain(), collision_cost=collision_cost).cost(r)
    np.testing.assert_array_equal(fused, generic)
    # and both are the reference on the same wall distances
    d = corridor.distance(r.positions)
    ref = eq3_numpy(d, np.broadcast_to(r.travel, d.shape), 1.2, 0.1, 0.01, 1e-4, collision_cost)
    np.testing.assert_allclose(fused, ref, rtol=1e-12)


@pytest.mark.parametrize("collision_cost", [0.0, 1000.0])
def test_tabulate_equals_direct_evaluation(corridor, collision_cost):
    space = ControlSpace(4, 4, -2.1, 2.1)
    sim = DiffDrive(space, corridor)
    h = PathClearance(space, None, corridor, collision_cost=collision_cost)
    table = h.tabulate(space, sim)
    idx = space.sample(np.random.default_rng(1), 3000)
    np.testing.assert_array_equal(table[space.flat(idx)], h.cost(sim.rollout(space.values(idx))))
    assert table.shape == (space.n_config,)
    if collision_cost:  # the colliding plans (by the reference) cost exactly that much more
        flat = space.flat(idx)
        plain = PathClearance(space, None, corridor).tabulate(space, sim)[flat]
        paths = sim.rollout(space.values(idx)).positions
        hit = corridor.distance(paths).min(axis=1) <= 1e-4
        assert 0 < hit.sum() < len(idx)
        np.testing.assert_array_equal(table[flat][hit], plain[hit] + collision_cost)
        np.testing.assert_array_equal(table[flat][~hit], plain[~hit])


def test_tabulate_declines_what_it_cannot_do(corridor):
    h = PathClearance(SPACE, None, StraightCorridor(0.1))
    assert h.tabulate(SPACE, DiffDrive(SPACE, StraightCorridor(0.1))) is None  # no field

    class NoArcs(DiffDrive):
        arcs = None  # a simulator that does not say its paths are arcs (harness.arcs)

    h = PathClearance(SPACE, None, corridor)
    assert h.tabulate(SPACE, NoArcs(SPACE, corridor)) is None
    assert h.tabulate(SPACE, DiffDrive(SPACE, corridor)) is not None  # says so: fast path
    other = ControlSpace(ndim=3, ndiv=SPACE.ndiv, low=SPACE.low, high=SPACE.high)
    assert h.tabulate(other, DiffDrive(SPACE, corridor)) is None  # arcs of another ndim


def test_options_and_requirements():
    with pytest.raises(ValueError, match="distance"):
        PathClearance(SPACE, None, None)
    h = PathClearance(SPACE, None, StraightCorridor(0.1), weight=0.2, clearance=0.02, length=2.0)
    r = DiffDrive(SPACE, StraightCorridor(0.1)).rollout(np.zeros((1, 4)))
    assert h.cost(r)[0] == pytest.approx((2.0 - 1.2) + 0.2 * (0.02 / 0.1) ** 2)
    with pytest.raises(ValueError, match="positions"):
        h.cost(Rollout(controls=np.zeros((1, 4))))
    for bad in (-1.0, float("inf"), float("nan"), "high", True):
        with pytest.raises(ValueError, match="collision_cost"):
            PathClearance(SPACE, None, StraightCorridor(0.1), collision_cost=bad)
