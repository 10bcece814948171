"""MPPI on the grid (plugins/searchers/mppi.py): its weighting, its update, its noise units and
its warm start; the contract kit (harness/testing.py) runs it like every searcher."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.space import ControlSpace
from harness.testing import check_searcher
from plugins.searchers.cross_entropy import CrossEntropy
from plugins.searchers.mppi import MPPI, mppi_weights


def test_weights_are_exp_of_minus_cost_above_the_minimum_over_temperature():
    w = mppi_weights(np.array([2.0, 2.5, np.inf, 3.0]), 0.5)
    raw = np.array([1.0, math.exp(-1.0), 0.0, math.exp(-2.0)])
    np.testing.assert_allclose(w, raw / raw.sum(), rtol=1e-15)
    # shifting every cost changes nothing; huge costs never underflow the best one's weight
    np.testing.assert_allclose(
        mppi_weights(np.array([1e6, 1e6 + 0.5]), 0.5), w[[0, 1]] / w[[0, 1]].sum()
    )
    np.testing.assert_allclose(mppi_weights(np.full(4, np.inf), 1.0), np.full(4, 0.25))


def test_the_nominal_moves_to_the_weighted_mean_of_its_samples_snapped_to_the_grid():
    space = ControlSpace(ndim=3, ndiv=5, low=-2.1, high=2.1)
    target = np.array([3, 20, 29])
    s = MPPI(space, np.random.default_rng(0), samples=16, temperature=2.0)

    def cost(batch):
        return np.sum((batch - target) ** 2, axis=1).astype(float)

    first = s.ask()
    assert np.abs(first - 16).max() <= 4 * s.sigma_steps.max() + 1  # around the centre
    costs = cost(first)
    s.tell(first, costs)
    w = mppi_weights(costs, 2.0)
    (ev,) = [e for e in s.pop_events() if e.kind == "nominal"]
    assert ev.data["src"] == [16, 16, 16]
    assert ev.data["dst"] == np.clip(np.rint(w @ first), 0, 32).astype(int).tolist()
    # on a bowl the samples find the minimum and gather round it
    s2 = MPPI(space, np.random.default_rng(1), samples=16, temperature=2.0)
    seen = []
    for _ in range(80):
        b = s2.ask()
        s2.tell(b, cost(b))
        seen.append(b)
    assert (np.concatenate(seen) == target).all(axis=1).any()  # the minimum was sampled
    last = s2.ask()
    assert np.abs(last.mean(axis=0) - target).max() <= 2.0  # and the samples sit around it


def test_sigma_is_in_control_units_the_same_physical_spread_at_any_resolution():
    spreads = {}
    for ndiv in (3, 5):
        space = ControlSpace(ndim=4, ndiv=ndiv, low=-2.1, high=2.1)
        s = MPPI(space, np.random.default_rng(0), samples=4000, sigma=0.3)
        batch = s.ask()
        controls = space.values(batch)
        spreads[ndiv] = controls.std(axis=0).mean()
        assert s.sigma_steps == pytest.approx(0.3 / (4.2 / 2**ndiv))
    assert spreads[3] == pytest.approx(0.3, rel=0.25)  # snapping to 0.525 rad/m steps widens it
    assert spreads[5] == pytest.approx(0.3, rel=0.05)


def test_warm_start_centres_the_first_samples_on_the_shifted_plan():
    space = ControlSpace(ndim=4, ndiv=5, low=-2.1, high=2.1)
    plan = np.array([8, 24, 12, 20])  # away from the bounds, where clipping would bias
    warm = MPPI(space, np.random.default_rng(0), samples=2000)
    warm.warm(plan)
    assert np.abs(warm.ask().mean(axis=0) - plan).max() < 0.5
    cold = MPPI(space, np.random.default_rng(0), samples=2000, warm_start=False)
    cold.warm(plan)
    assert np.abs(cold.ask().mean(axis=0) - 16).max() < 0.5
    rand = MPPI(space, np.random.default_rng(0), samples=8, init="random")
    rand.ask()
    assert [e.kind for e in rand.pop_events()] == ["restart"]


def test_mppi_keeps_the_searcher_contract():
    check_searcher(MPPI, {"samples": 8})
    check_searcher(MPPI, {"samples": 3, "init": "random", "sigma": 2.0})
    check_searcher(MPPI, {"samples": 5, "sigma_decay": 0.7, "sigma_min": 0.05})


def _asks(space, seed: int, n: int = 30, **options) -> list[np.ndarray]:
    """The first ``n`` batches MPPI asks on a bowl with its minimum at (5, 27, 12, 20)."""
    target = np.array([5, 27, 12, 20])
    s = MPPI(space, np.random.default_rng(seed), samples=16, temperature=0.01, **options)
    out = []
    for _ in range(n):
        b = s.ask()
        out.append(b)
        s.tell(b, np.sum(((b - target) / 32.0) ** 2, axis=1))
    return out


def test_without_annealing_mppi_proposes_what_it_did_before_the_option_existed():
    """sigma_decay = 1 (the default) is the old code path to the bit: the digest of the
    batches below was computed with plugins/searchers/mppi.py of commit fb29531, before
    sigma_decay existed."""
    import hashlib

    space = ControlSpace(ndim=4, ndiv=5, low=-2.1, high=2.1)
    for options in ({}, {"sigma_decay": 1.0}, {"sigma_decay": 1.0, "sigma_min": 0.3}):
        h = hashlib.sha256()
        for seed in (0, 1):
            for b in _asks(space, seed, **options):
                h.update(np.ascontiguousarray(b, dtype=np.int64).tobytes())
        assert h.hexdigest()[:16] == "0eb1061d05cddf59", options


def test_annealing_shrinks_the_noise_per_iteration_down_to_its_floor():
    space = ControlSpace(ndim=4, ndiv=5, low=-2.1, high=2.1)
    s = MPPI(space, np.random.default_rng(0), samples=4000, sigma=0.6, sigma_decay=0.5,
             sigma_min=0.1)  # fmt: skip
    assert [s.sigma_at(i) for i in range(5)] == [0.6, 0.3, 0.15, 0.1, 0.1]
    # a flat landscape: the nominal stays at the centre, so the spread is the noise's
    for i in range(5):
        b = s.ask()
        spread = space.values(b).std(axis=0).mean()
        # snapping to 0.13 rad/m steps adds about step / sqrt(12) in quadrature
        want = math.hypot(s.sigma_at(i), 4.2 / 32 / math.sqrt(12))
        assert spread == pytest.approx(want, rel=0.1), (i, spread, want)
        s.tell(b, np.zeros(len(b)))
    # and what it proposes differs from the unannealed search from the second batch on
    on = _asks(space, 0, sigma_decay=0.8, sigma_min=0.1)
    off = _asks(space, 0)
    assert np.array_equal(on[0], off[0])  # the first iteration's noise is sigma either way
    assert not np.array_equal(on[1], off[1])


def test_annealed_mppi_closes_in_on_a_bowl_s_minimum_like_cross_entropy():
    """The bowl of the comparison below, at the default sigma 0.6: annealed (x0.85 an
    iteration down to 0.1 rad/m), MPPI's samples gather onto the minimum as its nominal
    reaches it. Measured median cycles to the first sample on the minimum, 40 seeds: 300.5
    annealed (x0.8: 239.5; x0.9 down to 0.15: 389.5), 11,692 unannealed (12 of 40 never
    within 20,000), cross-entropy 227. Bounded at 1.5x the measurement."""
    space = ControlSpace(ndim=4, ndiv=5, low=-2.1, high=2.1)
    target = np.array([5, 27, 12, 20])
    out = []
    for seed in range(40):
        s = MPPI(space, np.random.default_rng(seed), samples=32, temperature=0.01,
                 sigma_decay=0.85, sigma_min=0.1)  # fmt: skip
        n = 0
        while n < 20_000:
            b = s.ask()
            c = np.sum(((b - target) / 32.0) ** 2, axis=1)
            hit = np.flatnonzero(c == 0.0)
            if len(hit):
                n += int(hit[0]) + 1
                break
            n += len(b)
            s.tell(b, c)
        out.append(n)
    assert float(np.median(out)) < 450, np.median(out)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"samples": 0}, "samples must be an integer >= 1"),
        ({"sigma": -1.0}, "sigma must be a number > 0"),
        ({"temperature": 0}, "temperature must be a number > 0"),
        ({"init": "middle"}, "init must be one of centre, random"),
        ({"warm_start": "yes"}, "warm_start must be true or false"),
        ({"sigma_decay": 1.5}, "sigma_decay must be at most 1.0"),
        ({"sigma_decay": 0}, "sigma_decay must be a number > 0"),
        ({"sigma_min": -0.1}, "sigma_min must be a number in"),
        ({"sigma_min": 0.7}, r"sigma_min must be a number in \[0, sigma = 0.6\]"),
    ],
)
def test_bad_options_are_refused_with_their_name(options, message):
    with pytest.raises(ValueError, match=message):
        MPPI(ControlSpace(ndim=2, ndiv=3, low=0.0, high=1.0), np.random.default_rng(0), **options)


def test_on_a_smooth_bowl_cross_entropy_beats_mppi_whose_noise_never_shrinks():
    """The comparison with cross-entropy, on the landscape both are made for: a bowl with one
    grid minimum (ndim 4, ndiv 5, the same 40 seeds). Measured, median cycles to the first
    sample on the minimum: cross-entropy 227; mppi 492 at sigma 0.15 rad/m (about one fine
    step) but 11,692 at the default 0.6, although its nominal reaches the minimum after 512:
    MPPI's noise is fixed, so at sigma 0.6 (4.6 fine steps) a sample lands on one given
    configuration of 4 dimensions rarely, where cross-entropy's law contracts onto it."""
    space = ControlSpace(ndim=4, ndiv=5, low=-2.1, high=2.1)
    target = np.array([5, 27, 12, 20])

    def cost(batch):
        return np.sum(((batch - target) / 32.0) ** 2, axis=1)

    def cycles(make, nominal: bool = False) -> float:
        """Median cycles to the first sample on the minimum (or the nominal's arrival)."""
        out = []
        for seed in range(40):
            s, n = make(np.random.default_rng(seed)), 0
            while n < 20_000:
                b = s.ask()
                c = cost(b)
                hit = np.flatnonzero(c == 0.0)
                if len(hit):
                    n += int(hit[0]) + 1
                    break
                n += len(b)
                s.tell(b, c)
                events = s.pop_events()
                if nominal and any(e.data.get("dst") == target.tolist() for e in events):
                    break
            out.append(n)
        return float(np.median(out))

    def mppi(sigma):
        return lambda rng: MPPI(space, rng, samples=32, sigma=sigma, temperature=0.01)

    ce = cycles(lambda rng: CrossEntropy(space, rng))
    narrow, wide = cycles(mppi(0.15)), cycles(mppi(0.6))
    wide_nominal = cycles(mppi(0.6), nominal=True)
    assert ce < narrow < wide, (ce, narrow, wide)
    assert wide_nominal * 5 < wide, (wide_nominal, wide)
