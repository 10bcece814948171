"""Cost of one BBOB evaluation: cocoex's vectorised call, a Python loop per row, ioh's batch.

Run: python benchmarks/bench_bbob.py [--rows N]   (needs pip install -e ".[bbob,ioh]")

One process, one run, side by side: ns per row for a batch the size rrhc asks at ndim 5 (11
rows) and a large one (4096 rows), through

- ``Bbob.cost`` (plugins/heuristics/bbob.py): one call of ``cocoex.BareProblem`` on the 2-D
  array (its vectorised path),
- the same problem called once per row in a Python loop (what a naive plugin would do),
- ioh's BBOB problem called on a list of rows (ioh 0.3+ takes a list; no numpy path),

and ns per cycle of a whole ``random`` trial through the harness on f15, ndim 5, ndiv 6.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from harness.protocols import Rollout
from harness.space import ControlSpace

FUNCTION, NDIM, NDIV, INSTANCE = 15, 5, 6, 7


def _per_row(fn, batch, rows: int) -> float:
    reps = max(1, rows // len(batch))
    fn(batch)  # warm
    t0 = time.perf_counter()
    for _ in range(reps):
        fn(batch)
    return (time.perf_counter() - t0) / (reps * len(batch)) * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000, help="rows evaluated per measurement")
    args = ap.parse_args()
    import cocoex

    from plugins.heuristics.bbob import Bbob

    space = ControlSpace(NDIM, NDIV, -5.0, 5.0)
    h = Bbob(space, np.random.default_rng(0), function=FUNCTION, instance=INSTANCE)
    bare = cocoex.BareProblem("bbob", FUNCTION, NDIM, INSTANCE)
    try:
        import ioh

        ioh_f = ioh.get_problem(FUNCTION, INSTANCE, NDIM, ioh.ProblemClass.BBOB)
    except ImportError:
        ioh_f = None
    rng = np.random.default_rng(1)
    print(f"BBOB f{FUNCTION}, ndim {NDIM}, instance {INSTANCE}: ns per row")
    print(f"{'path':58s} {'11 rows':>10s} {'4096 rows':>10s}")
    paths = {
        "Bbob.cost: one cocoex BareProblem call on the array": lambda x: h.cost(Rollout(x)),
        "cocoex BareProblem, a Python loop over the rows": lambda x: [bare(r) for r in x],
    }
    if ioh_f is not None:
        paths["ioh BBOB problem on a list of rows"] = lambda x: ioh_f(x.tolist())
    for name, fn in paths.items():
        cells = []
        for n in (11, 4096):
            x = space.values(space.sample(rng, n))
            cells.append(_per_row(fn, x, args.rows))
        print(f"{name:58s} {cells[0]:10.0f} {cells[1]:10.0f}")
    x = space.values(space.sample(rng, 64))
    assert np.array_equal(h.cost(Rollout(x)), [bare(r) for r in x])
    if ioh_f is not None:
        assert np.allclose(h.cost(Rollout(x)), ioh_f(x.tolist()), rtol=1e-12)
    _whole_trial(args.rows)


def _whole_trial(cycles: int) -> None:
    from harness import load_registry
    from harness.engine.trial import run_trial
    from harness.specs import CellSpec, Component, Target, TrialSpec

    cell = CellSpec(
        suite="bench",
        scenario="bbob",
        cell={},
        space={"ndim": NDIM, "ndiv": NDIV, "low": -5.0, "high": 5.0},
        simulator=Component("identity"),
        heuristic=Component("bbob", {"function": FUNCTION, "instance": INSTANCE}),
        world=None,
        targets=(Target(-1e300),),  # never reached: the trial runs its whole budget
        budget=cycles,
        evaluation="direct",
    )
    registry = load_registry()
    run_trial(TrialSpec(cell, Component("random"), 0, 1), registry)  # warm: imports, compiles
    for searcher in ("random", "rrhc"):
        t0 = time.perf_counter()
        r = run_trial(TrialSpec(cell, Component(searcher), 0, 1), registry)
        ns = (time.perf_counter() - t0) / r.cycles * 1e9
        print(f"{'whole harness, ' + searcher + ', ' + str(r.cycles) + ' cycles':58s} {ns:10.0f}")


if __name__ == "__main__":
    main()
