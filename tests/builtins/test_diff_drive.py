"""diff-drive: exact arcs, batched like one by one, the documented sample spacing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness import ControlSpace
from harness.arcs import local_arcs
from plugins.simulators.diff_drive import DiffDrive, arcs_numpy

SPACE = ControlSpace(4, 5, -2.1, 2.1)


class _World:
    def __init__(self, start):
        self.start = start


def _sim(start=(0.0, 0.0, 0.0), **kw) -> DiffDrive:
    return DiffDrive(SPACE, _World(start), **kw)


def test_zero_curvature_is_a_straight_line_of_the_right_length():
    sim = _sim()
    r = sim.rollout(np.zeros((1, 4)))
    pos = r.positions[0]
    assert r.positions.shape == (1, sim.n_points, 2)
    assert sim.n_points == 1 + 4 * 60  # 0.3 m / 5 mm = 60 steps per segment
    np.testing.assert_allclose(pos[:, 1], 0.0, atol=0)
    np.testing.assert_allclose(pos[:, 0], r.travel, rtol=0, atol=1e-15)
    assert r.travel[-1] == pytest.approx(1.2, abs=1e-15)
    np.testing.assert_allclose(np.diff(pos[:, 0]), 0.005, atol=1e-15)
    np.testing.assert_array_equal(r.headings, 0.0)


@pytest.mark.parametrize("kappa", [2.1, -2.1, 0.7, -1.3125, 1e-9])
def test_constant_curvature_is_the_exact_circle(kappa):
    sim = _sim()
    r = sim.rollout(np.full((1, 4), kappa))
    pos, head, s = r.positions[0], r.headings[0], r.travel
    # the circle through the origin, tangent to +x, centred at (0, 1/kappa)
    expected = np.stack([np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa], axis=1)
    tol = 1e-12 if abs(kappa) > 1e-3 else 1e-6  # the reference itself cancels for tiny kappa
    np.testing.assert_allclose(pos, expected, rtol=0, atol=tol)
    np.testing.assert_allclose(head, kappa * s, rtol=1e-13, atol=1e-15)
    if abs(kappa) > 1e-3:
        radius = np.hypot(pos[:, 0], pos[:, 1] - 1 / kappa)
        np.testing.assert_allclose(radius, 1 / abs(kappa), rtol=1e-12)


def test_start_pose_comes_from_the_world():
    x0, y0, th0 = 1.5, -2.0, 0.7
    moved = _sim((x0, y0, th0)).rollout(np.array([[0.3, -1.2, 2.1, 0.0]]))
    base = _sim().rollout(np.array([[0.3, -1.2, 2.1, 0.0]]))
    c, s = np.cos(th0), np.sin(th0)
    rotated = base.positions[0] @ np.array([[c, s], [-s, c]]) + [x0, y0]
    np.testing.assert_allclose(moved.positions[0], rotated, atol=1e-12)
    np.testing.assert_allclose(moved.headings[0], base.headings[0] + th0, atol=1e-12)


def _end_pose_complex(controls, seg=0.3):
    """End pose by complex arithmetic, independent of the simulator's formulas."""
    z, th = 0j, 0.0
    for k in controls:
        if k == 0:
            z += seg * np.exp(1j * th)
        else:
            z += np.exp(1j * th) * (np.exp(1j * k * seg) - 1) / (1j * k)
        th += k * seg
    return z, th


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        # the complex reference cancels badly for |k| << 1; the simulator does not (sinc)
        st.one_of(st.just(0.0), st.floats(-2.1, -1e-3), st.floats(1e-3, 2.1)),
        min_size=4,
        max_size=4,
    )
)
def test_end_pose_matches_independent_arc_composition(ks):
    r = _sim().rollout(np.array([ks]))
    z, th = _end_pose_complex(ks)
    assert r.positions[0, -1, 0] == pytest.approx(z.real, abs=1e-9)
    assert r.positions[0, -1, 1] == pytest.approx(z.imag, abs=1e-9)
    assert r.headings[0, -1] == pytest.approx(th, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_batched_equals_one_by_one(seed, b):
    rng = np.random.default_rng(seed)
    controls = SPACE.values(SPACE.sample(rng, b))
    controls[rng.random(controls.shape) < 0.1] = rng.uniform(-2.1, 2.1)  # off-grid values too
    sim = _sim((0.2, 0.1, -0.4))
    whole = sim.rollout(controls)
    for i in range(b):
        one = sim.rollout(controls[i : i + 1])
        np.testing.assert_array_equal(one.positions[0], whole.positions[i])
        np.testing.assert_array_equal(one.headings[0], whole.headings[i])
    np.testing.assert_array_equal(whole.controls, controls)


def test_compiled_kernel_equals_numpy_reference():
    rng = np.random.default_rng(3)
    controls = SPACE.values(SPACE.sample(rng, 200))
    sim = _sim((0.0, 0.0, 0.3))
    r = sim.rollout(controls)
    kap, inv = np.unique(controls, return_inverse=True)
    dx, dy = local_arcs(kap, sim.s_local)
    pos, head = np.empty_like(r.positions), np.empty_like(r.headings)
    arcs_numpy(
        *sim.start, controls, inv.reshape(controls.shape), dx, dy, sim.s_local, 0.3, pos, head
    )
    np.testing.assert_allclose(pos, r.positions, atol=1e-14)
    np.testing.assert_allclose(head, r.headings, atol=1e-14)


def test_spacing_never_exceeds_the_option_and_segments_end_exactly():
    sim = _sim(spacing=0.007)
    assert sim.spacing <= 0.007
    steps = np.diff(sim.travel)
    assert steps.max() <= 0.007 + 1e-15
    np.testing.assert_allclose(sim.travel[sim.steps :: sim.steps], [0.3, 0.6, 0.9, 1.2], atol=0)
    # any stretch of 1 cm of path contains a sample point
    assert steps.max() < 0.01


def test_bad_options_and_controls_are_rejected():
    with pytest.raises(ValueError, match="segment_length"):
        _sim(segment_length=0)
    with pytest.raises(ValueError, match="spacing"):
        _sim(spacing=0.5)
    with pytest.raises(ValueError, match="shape"):
        _sim().rollout(np.zeros((3, 2)))
