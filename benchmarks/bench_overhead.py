"""Time per search cycle of rrhc on Eq. 1 through the whole harness, beside a hand-written loop.

Run: python benchmarks/bench_overhead.py [--cycles N]

Both loops evaluate the same landscape (ndim 3, ndiv 6, f 6) with the same algorithm (steepest
descent over axis neighbours, random restart at a local minimum, the restart point evaluated
with its neighbours in one batch) for the same number of cycles, in the same process, and the
ratio is printed. Aim: the harness within 1.5x of the hand-written loop.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from harness import load_registry
from harness.engine.trial import run_trial
from harness.specs import CellSpec, Component, Target, TrialSpec

NDIM, NDIV, F = 3, 6, 6.0


def hand_written(cycles: int, seed: int) -> float:
    """A minimal numpy RRHC on Eq. 1: no harness, no events, no trace beyond the best cost."""
    rng = np.random.default_rng(seed)
    top = 2**NDIV
    step = 1.0 / top
    d = rng.integers(0, top, size=NDIM, endpoint=True) * step
    a, w = 0.05 * F * F, 2 * np.pi * F
    offsets = np.concatenate([np.eye(NDIM, dtype=np.int64) * s for s in (-1, 1)])

    def cost(idx):
        x = idx * step - d
        return (a * x * x - np.cos(w * x) + 1.0).sum(axis=-1)

    done, best = 0, np.inf
    current, current_cost = None, np.inf
    restart = True
    while done < cycles:
        if restart:
            current = rng.integers(0, top, size=NDIM, endpoint=True)
            cand = current + offsets
            cand = np.concatenate(
                [current[None], cand[np.all((cand >= 0) & (cand <= top), axis=1)]]
            )
            c = cost(cand)
            current_cost, c, cand = c[0], c[1:], cand[1:]
            done += len(cand) + 1
        else:
            cand = current + offsets
            cand = cand[np.all((cand >= 0) & (cand <= top), axis=1)]
            c = cost(cand)
            done += len(cand)
        k = int(np.argmin(c))
        best = min(best, c[k], current_cost)
        if c[k] < current_cost:
            current, current_cost, restart = cand[k], c[k], False
        else:
            restart = True
    return best


def through_harness(cycles: int, seed: int) -> float:
    registry = load_registry()
    cell = CellSpec(
        suite="bench",
        scenario="overhead",
        cell={},
        space={"ndim": NDIM, "ndiv": NDIV, "low": 0.0, "high": 1.0},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": F}),
        world=None,
        targets=(Target(-1.0),),  # unreachable: run the whole budget
        budget=cycles,
        stop="budget",
    )
    result = run_trial(TrialSpec(cell, Component("rrhc"), 0, seed), registry)
    assert result.cycles == cycles
    return result.best_cost


def timed(fn, cycles: int, repeats: int) -> float:
    best = np.inf
    for r in range(repeats):
        t0 = time.perf_counter()
        fn(cycles, r)
        best = min(best, time.perf_counter() - t0)
    return best / cycles


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=300_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    hand = timed(hand_written, args.cycles, args.repeats)
    harn = timed(through_harness, args.cycles, args.repeats)
    print(
        f"rrhc on Eq. 1 (ndim {NDIM}, ndiv {NDIV}, f {F:g}), "
        f"{args.cycles} cycles, best of {args.repeats}"
    )
    print(f"  hand-written numpy loop : {hand * 1e6:8.3f} us/cycle")
    print(f"  whole harness           : {harn * 1e6:8.3f} us/cycle")
    print(f"  ratio harness / hand    : {harn / hand:8.3f}x   (aim <= 1.5x)")


if __name__ == "__main__":
    main()
