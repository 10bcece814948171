"""The MuJoCo robot (plugins/simulators/mujoco_drive.py): how far it is from the exact arcs,
that its rollouts are a pure function of (state, control), and that it drives like diff-drive
through the harness (tables, Eq. 3, the closed loop)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from helpers import robot, space, suite, write

from harness.scene import Scene, check_scene
from harness.space import ControlSpace
from plugins.simulators.diff_drive import DiffDrive

pytest.importorskip("mujoco")
from plugins.simulators import mujoco_drive  # noqa: E402
from plugins.simulators.mujoco_drive import INSTALL_HINT, MujocoDrive  # noqa: E402

SPACE = ControlSpace(ndim=4, ndiv=3, low=-2.1, high=2.1)

# Error of the MuJoCo path's end against the exact arc after 1.2 m (model version 2, 20 ms
# steps: measured 9.7 mm straight, 17.4 mm at 1.05 rad/m, 60.2 mm at 2.1 rad/m). Where it
# comes from: a straight plan falls short by the wheels' sink into the soft contact (their
# centres ride 0.8 mm low, so the chassis cruises at 0.992 m/s, 9.7 mm short after 1.2 m);
# a curvature command changes the wheel set points at once, but the yaw rate follows only
# after the servos (gain kv 0.5, torque limit 0.4 N m: below the wheels' traction, so they
# never spin) and the chassis' yaw inertia catch up: the turn starts late, more so the
# larger the curvature. The bounds allow 50% over the measurement plus 1 mm: a wrong wheel
# mapping (left/right swapped, the track halved or doubled) or a robot that slips or bounces
# is off by decimetres to metres (a bouncing chassis was, while the model was being tuned).
ARC_BOUND_M = {0.0: 0.0156, 1.05: 0.0271, 2.1: 0.0914}

# How far the default 20 ms step is from the same model at 5 ms (what the coarse step costs
# in accuracy; measured at most 7.5 mm over eight plans after 1.2 m). Bounded at 50% over
# that plus 1 mm: a model stiff enough to need finer steps (the servos of model version 1,
# kv 1 and torque 1 N m, which spin the wheels at a turn's start) is 25-70 mm off at 20 ms.
TIMESTEP_BOUND_M = 0.0123


def _arc_end(k: float, s: float) -> np.ndarray:
    if k == 0.0:
        return np.array([s, 0.0])
    return np.array([math.sin(k * s) / k, (1.0 - math.cos(k * s)) / k])


@pytest.mark.parametrize("k", sorted(ARC_BOUND_M))
def test_a_constant_curvature_plan_ends_near_the_exact_arc(k):
    sim = MujocoDrive(SPACE)
    for sign in (1.0, -1.0):
        path = sim.rollout(np.full((1, 4), sign * k)).positions[0]
        exact = _arc_end(sign * k, 1.2)
        err = float(np.linalg.norm(path[-1] - exact))
        assert err < ARC_BOUND_M[k], (sign * k, err)
    # and the path hugs the arc all along, not only at its end: diff-drive's exact points
    exact_path = DiffDrive(SPACE).rollout(np.full((1, 4), k)).positions[0]
    gap = np.linalg.norm(sim.rollout(np.full((1, 4), k)).positions[0] - exact_path, axis=1)
    assert gap.max() < ARC_BOUND_M[k]


def test_the_default_timestep_is_close_to_a_four_times_finer_one():
    """The speed comes from 20 ms physics steps; this is what keeps them honest: the same
    model at 5 ms drives the same paths to within TIMESTEP_BOUND_M, point by point."""
    plans = np.array(
        [[k] * 4 for k in (0.0, 0.525, 1.05, 2.1, -2.1)]
        + [[2.1, -2.1, 1.05, 0.0], [-1.05, 2.1, 0.0, -2.1], [1.0, -0.5, 2.1, 0.0]]
    )
    coarse, fine = MujocoDrive(SPACE), MujocoDrive(SPACE, timestep=0.005)
    assert (coarse.timestep, coarse.steps, coarse.sub) == (0.02, 15, 4)
    a, b = coarse.rollout(plans).positions, fine.rollout(plans).positions
    assert a.shape == b.shape  # both 5 mm apart: the same travel at every point
    gap = np.linalg.norm(a - b, axis=2)
    assert gap.max() < TIMESTEP_BOUND_M, gap.max(axis=1)


def test_the_error_grows_with_curvature_and_is_mirror_symmetric():
    sim = MujocoDrive(SPACE)
    ends = {k: sim.rollout(np.full((1, 4), k)).positions[0, -1] for k in (0.0, 1.05, 2.1, -2.1)}
    errs = [np.linalg.norm(ends[k] - _arc_end(k, 1.2)) for k in (0.0, 1.05, 2.1)]
    assert errs[0] < errs[1] < errs[2]
    assert ends[2.1][0] == pytest.approx(ends[-2.1][0], abs=1e-9)
    assert ends[2.1][1] == pytest.approx(-ends[-2.1][1], abs=1e-9)


def test_a_row_costs_the_same_alone_or_in_any_batch():
    """What lets a table replace direct evaluation: a rollout depends on its row only."""
    sim = MujocoDrive(SPACE)
    rng = np.random.default_rng(3)
    batch = SPACE.values(SPACE.sample(rng, 600))  # more than one internal chunk
    full = sim.rollout(batch).positions
    for i in (0, 17, 599):
        alone = sim.rollout(batch[i : i + 1]).positions[0]
        assert np.array_equal(alone, full[i])
    again = sim.rollout(batch[::-1]).positions[::-1]
    assert np.array_equal(again, full)


def test_points_and_travel_match_diff_drive_so_eq3_reads_them_alike():
    sim, dd = MujocoDrive(SPACE), DiffDrive(SPACE)
    r = sim.rollout(np.zeros((2, 4)))
    assert r.positions.shape == (2, dd.n_points, 2) and r.headings.shape == (2, dd.n_points)
    np.testing.assert_allclose(r.travel, dd.travel, rtol=0, atol=1e-12)
    covered = r.extras["travel"]
    assert covered.shape == (2, dd.n_points)
    # the chassis really went 1.2 m, less the wheels' sink (ARC_BOUND_M's comment)
    assert covered[0, -1] == pytest.approx(1.2, abs=ARC_BOUND_M[0.0])


def test_start_places_the_cruising_robot_at_a_pose():
    sim = MujocoDrive(SPACE)
    plan = np.array([[1.0, -0.5, 2.1, 0.0]])
    here = sim.rollout(plan)
    x, y, th = 1.5, -2.0, 7.0  # a heading past 2 pi stays continuous
    sim.start = (x, y, th)
    assert sim.start == (x, y, th)
    there = sim.rollout(plan)
    c, s = math.cos(th), math.sin(th)
    rot = here.positions[0] @ np.array([[c, s], [-s, c]]) + [x, y]
    # equal to rounding (measured 1e-15 m after 1.2 m): the friction cone is elliptic, the
    # same in every direction; a pyramidal one has its facets along the world's axes, so the
    # robot drove differently by heading (64 um apart after 1.2 m here)
    np.testing.assert_allclose(there.positions[0], rot, atol=1e-9)
    np.testing.assert_allclose(there.headings[0], here.headings[0] + th, atol=1e-4)


def test_advance_keeps_the_physics_state_between_steps():
    sim = MujocoDrive(SPACE)
    plan = np.array([2.1, -2.1, 1.0, 0.0])
    whole = sim.rollout(plan[None]).positions[0]
    driven = sim.advance(plan, 1).positions[0]
    m = sim.sub * sim.steps  # points per segment
    np.testing.assert_array_equal(driven, whole[: m + 1])
    assert sim.start[:2] == tuple(whole[m])
    rest = sim.rollout(np.array([[-2.1, 1.0, 0.0, 0.0]])).positions[0]
    # the rest of the plan from the state reached (turning, not a fresh cruise) retraces it
    np.testing.assert_allclose(rest[: 2 * m + 1], whole[m : 3 * m + 1], atol=1e-6)
    fresh = MujocoDrive(SPACE)
    fresh.start = sim.start  # a pose only: cruising straight, so the turn starts anew
    other = fresh.rollout(np.array([[-2.1, 1.0, 0.0, 0.0]])).positions[0]
    assert np.abs(other[: 2 * m + 1] - whole[m : 3 * m + 1]).max() > 1e-3


def test_an_exact_table_gives_global_and_k(tmp_path):
    """Tabulation works as for diff-drive (direct evaluation in chunks: no arcs fast path);
    a small space here, the 6561-plan coarse grid in benchmarks/bench_rollouts.py."""
    from harness.api import Session

    scen = robot(
        "open", space=space(2, 3, -2.1, 2.1),
        simulator='{ name = "mujoco-drive", segment_length = 0.3 }', targets='["global"]',
        budget=400, searchers='["rrhc", "mppi"]',
    )  # fmt: skip
    path = write(tmp_path, suite("mj", 1, 1, scen), "s.toml")
    s = Session(path, trials=1)
    (cell,) = s.cells
    for name in ("rrhc", "mppi"):
        trial = s.trial(cell, name, index=0)
        parts = s.build(trial)
        assert parts.table is not None
        every = parts.space.unflat(np.arange(parts.space.n_config))
        direct = parts.heuristic.cost(parts.simulator.rollout(parts.space.values(every)))
        np.testing.assert_array_equal(parts.table.costs, direct)
        result = s.run(trial)
        g = result.targets["global"]
        assert g.value == direct.min() and int((direct <= direct.min() + 1e-9).sum()) == g.K
        if name == "rrhc":  # a local search over 81 plans reaches the optimum
            assert g.cycles is not None and g.cycles <= 400, g
        # (MPPI need not: far from the walls the costs differ by tenths of a millimetre, all
        # weigh alike at temperature 0.05, and the nominal stays near the centre)


def test_scene_draws_the_robot_at_its_start():
    sim = MujocoDrive(SPACE)
    sim.start = (1.0, 2.0, 0.5)
    scene = check_scene(sim.scene(), "mujoco-drive")
    assert isinstance(scene, Scene) and {"robot", "wheels", "start"} <= set(scene.items)
    body = np.asarray(scene.items["robot"].strips[0])
    assert np.linalg.norm(body[:, :2].mean(axis=0) - [1.0, 2.0]) < 0.2


def test_bad_options_are_refused_with_their_name():
    with pytest.raises(ValueError, match="timestep"):
        MujocoDrive(SPACE, timestep=0.007)  # 0.3 m at 1 m/s is not a whole number of steps
    with pytest.raises(ValueError, match="friction must be a number > 0"):
        MujocoDrive(SPACE, friction=0)


def test_without_mujoco_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    with pytest.raises(ImportError) as err:
        mujoco_drive.MujocoDrive(SPACE)
    assert str(err.value) == INSTALL_HINT
    assert "pip install 'hillbench[mujoco]'" in INSTALL_HINT
