"""Cost of one search cycle through the whole harness, beside hand-written loops, in one run.

Run: python benchmarks/bench_cycles.py [--cycles N] [--small-cycles N] [--repeats R]

Every row evaluates Eq. 1 (f 6) on the unit cube and prints ns per cycle; the ratios compare
rows measured here, in this process, one after the other:

  * big batches, ndim 5, ndiv 6 (1.16e9 configurations), one censored trial of ``--cycles``
    (10M by default): hillbench ``random`` and ``grid-refinement`` at their default batches,
    and a hand-written numpy random search doing the same work (uniform batches, Eq. 1
    elementwise or gathered from per-dimension tables, the running minimum, an exact count of
    the distinct configurations by one sort of their flat codes at the end);
  * one configuration per round, ndim 5: hillbench ``random`` with ``batch = 1`` and
    ``first-improvement``, beside a hand-written numpy loop that evaluates one configuration
    at a time;
  * rrhc, ndim 3, ndiv 6: the whole harness beside the hand-written RRHC of
    ``bench_overhead.py``;
  * rrhc, tabu and hooke-jeeves computed ahead (issue 17): ndim 5 and 6, ndiv 6, on
    separable evaluation; on table evaluation (a table of ndiv 6 would not fit: 9.3 GB at
    ndim 5) at the sizes the default ``table_limit`` (2M) tabulates (ndim 5 ndiv 4: 1.4M
    configurations; ndim 6 ndiv 3: 531k) and at the largest that fit here (ndim 5 ndiv 5:
    39M, 313 MB; ndim 6 ndiv 4: 24M, 193 MB); the default options and rrhc's
    ``memory = true``. Each is the trial as it runs unrecorded (``lookahead``) beside the
    same trial stepped through ask/tell as before (the same searcher with ``lookahead``
    hidden), wall and CPU ns per cycle (CPU time moves less with the machine's load), the
    ratio, and a check that both give the same result;
  * where installed (never dependencies of hillbench): nevergrad's ``DiscreteOnePlusOne``
    through its ask/tell loop, and gradient-free-optimizers' ``HillClimbingOptimizer``, on the
    same ndim-5 landscape.

Aims (issue 9): big batches <= 100 ns/cycle and within 1.5x of the hand-written table loop;
one-at-a-time searchers <= 10 us/cycle; rrhc within 1.2x of its hand-written loop.
Aim (issue 17): rrhc at ndim 5-6 <= 100 ns/cycle on table and separable evaluation.
Timings on a shared machine move with its load: the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from harness import load_registry
from harness.engine.tables import Tables
from harness.engine.trial import run_trial
from harness.specs import CellSpec, Component, Target, TrialSpec
from plugins.searchers.hooke_jeeves import HookeJeeves
from plugins.searchers.rrhc import RandomRestartHillClimbing
from plugins.searchers.tabu import TabuSearch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_overhead import hand_written as rrhc_hand_written  # noqa: E402

F = 6.0
A, W = 0.05 * F * F, 2 * np.pi * F


def cell(ndim: int, ndiv: int, cycles: int, evaluation: str = "auto") -> CellSpec:
    return CellSpec(
        suite="bench",
        scenario="cycles",
        cell={},
        space={"ndim": ndim, "ndiv": ndiv, "low": 0.0, "high": 1.0},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": F}),
        world=None,
        targets=(Target(-1.0),),  # unreachable: a censored trial that runs its whole budget
        budget=cycles,
        stop="budget",
        evaluation=evaluation,
        table_limit=10**8,
    )


def harness_trial(registry, searcher: Component, ndim: int, ndiv: int, cycles: int) -> float:
    t0 = time.perf_counter()
    result = run_trial(TrialSpec(cell(ndim, ndiv, cycles), searcher, 0, 1), registry)
    wall = time.perf_counter() - t0
    assert result.cycles == cycles and result.error is None, result
    return wall / cycles


def landscape(ndim: int, ndiv: int) -> tuple[np.random.Generator, int, np.ndarray]:
    """The hand-written rows' Eq. 1 instance: (their generator, 2**ndiv, the centre d)."""
    rng = np.random.default_rng(1)
    top = 2**ndiv
    return rng, top, rng.integers(0, top, size=ndim, endpoint=True) / top


def hand_random(cycles: int, ndim: int, ndiv: int, *, table: bool, batch: int = 65536) -> float:
    """Random search by hand: Eq. 1 elementwise or from per-dimension tables, the running
    minimum, and an exact distinct count (one sort of the flat codes at the end)."""
    rng, top, d = landscape(ndim, ndiv)
    npd = top + 1
    terms = (
        A * (np.arange(npd) / top - d[:, None]) ** 2
        - np.cos(W * (np.arange(npd) / top - d[:, None]))
        + 1
    )
    codes = np.empty(cycles, dtype=np.int64)
    best = np.inf
    t0 = time.perf_counter()
    done = 0
    while done < cycles:
        n = min(batch, cycles - done)
        idx = rng.integers(0, top, size=(n, ndim), endpoint=True)
        cols = idx.T
        if table:
            cost = terms[0][cols[0]]
            for j in range(1, ndim):
                cost += terms[j][cols[j]]
        else:
            x = idx / top - d
            cost = (A * x * x - np.cos(W * x) + 1.0).sum(axis=-1)
        best = min(best, float(cost.min()))
        flat = cols[0].copy()
        for j in range(1, ndim):
            flat *= npd
            flat += cols[j]
        codes[done : done + n] = flat
        done += n
    codes.sort()
    distinct = 1 + int(np.count_nonzero(codes[1:] != codes[:-1]))
    wall = time.perf_counter() - t0
    assert 0 < distinct <= cycles and best >= 0
    return wall / cycles


def distinct_share(cycles: int) -> tuple[float, float]:
    """(seconds per cycle, peak MiB) of the exact distinct count alone, for the codes of a
    random search of ``cycles`` on ndim 5, ndiv 6, fed in default-size batches."""
    import tracemalloc

    from harness import ControlSpace
    from harness.engine.distinct import DistinctCounter

    space = ControlSpace(5, 6)
    rng = np.random.default_rng(2)
    batches = [space.flat(space.sample(rng, 16384)) for _ in range(-(-cycles // 16384))]
    tracemalloc.start()
    t0 = time.perf_counter()
    counter = DistinctCounter(space)
    for codes in batches:
        counter.add(codes)
    counter.count()
    wall = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return wall / (len(batches) * 16384), peak


def hand_one_at_a_time(cycles: int, ndim: int, ndiv: int) -> float:
    """Random search one configuration at a time with numpy: what a plain ask/tell loop costs."""
    rng, top, d = landscape(ndim, ndiv)
    best = np.inf
    seen = set()
    t0 = time.perf_counter()
    for _ in range(cycles):
        idx = rng.integers(0, top, size=ndim, endpoint=True)
        x = idx / top - d
        c = float((A * x * x - np.cos(W * x) + 1.0).sum())
        best = min(best, c)
        seen.add(idx.tobytes())
    return (time.perf_counter() - t0) / cycles


def rrhc_harness(registry, cycles: int) -> float:
    return harness_trial(registry, Component("rrhc"), 3, 6, cycles)


def rrhc_hand(cycles: int) -> float:
    t0 = time.perf_counter()
    rrhc_hand_written(cycles, 0)
    return (time.perf_counter() - t0) / cycles


def stepped_registry(registry):
    """``registry`` with rrhc, tabu and hooke-jeeves stepping as before issue 17 (one round
    through Python per ask: ``lookahead`` hidden): the same trials (names, options, seeds),
    the old path."""
    out = dataclasses.replace(registry, entries={k: dict(v) for k, v in registry.entries.items()})
    for name, cls in (
        ("rrhc", RandomRestartHillClimbing),
        ("tabu", TabuSearch),
        ("hooke-jeeves", HookeJeeves),
    ):
        # the harness offers the costs only to a callable lookahead
        stepped = type(f"Stepped{cls.__name__}", (cls,), {"lookahead": None})
        out.entries["searcher"][name] = dataclasses.replace(
            registry.get("searcher", name), factory=stepped
        )
    return out


def ahead_vs_stepped(registry, stepped, name, ndim, ndiv, evaluation, options, cycles, repeats):
    """((wall, cpu) s/cycle computed ahead, (wall, cpu) stepped): trials of ``cycles`` (the
    stepped ones of a tenth of them: their cost per cycle is steady), best of ``repeats``; the
    two give the same result for the same budget (checked)."""
    tables = Tables(cache_dir=False, memory_bytes=1 << 30) if evaluation == "table" else None
    searcher = Component(name, options)

    def once(reg, n):
        spec = TrialSpec(cell(ndim, ndiv, n, evaluation), searcher, 0, 1)
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_trial(spec, reg, tables=tables)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        assert result.error is None and result.cycles == n, result
        return (wall / n, cpu / n), result

    once(registry, 1000)  # the table (when tabulated), compiled code and caches, once
    short = max(1, cycles // 10)
    same = [once(r, short)[1].to_json() for r in (registry, stepped)]
    for r in same:
        r.pop("wall_s")
    assert same[0] == same[1], f"{name} computed ahead and stepped disagree"
    ahead = [once(registry, cycles)[0] for _ in range(repeats)]
    step = [once(stepped, short)[0] for _ in range(repeats)]
    best = [tuple(min(t[k] for t in runs) for k in (0, 1)) for runs in (ahead, step)]
    return best[0], best[1]


def nevergrad_loop(cycles: int, ndim: int, ndiv: int) -> float | None:
    try:
        import nevergrad as ng
    except ImportError:
        return None
    _, top, d = landscape(ndim, ndiv)
    param = ng.p.Array(shape=(ndim,), lower=0, upper=top).set_integer_casting()
    opt = ng.optimizers.DiscreteOnePlusOne(parametrization=param, budget=cycles)
    t0 = time.perf_counter()
    for _ in range(cycles):
        cand = opt.ask()
        x = np.asarray(cand.value) / top - d
        opt.tell(cand, float((A * x * x - np.cos(W * x) + 1.0).sum()))
    return (time.perf_counter() - t0) / cycles


def gfo_loop(cycles: int, ndim: int, ndiv: int) -> float | None:
    try:
        from gradient_free_optimizers import HillClimbingOptimizer
    except ImportError:
        return None
    _, top, d = landscape(ndim, ndiv)
    space = {f"x{j}": np.arange(top + 1) for j in range(ndim)}

    def score(p):  # gfo maximises
        x = np.array([p[f"x{j}"] for j in range(ndim)]) / top - d
        return -float((A * x * x - np.cos(W * x) + 1.0).sum())

    opt = HillClimbingOptimizer(space, random_state=1)
    t0 = time.perf_counter()
    opt.search(score, n_iter=cycles, memory=False, verbosity=False)  # every call evaluated
    return (time.perf_counter() - t0) / cycles


def best_of(fn, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=10_000_000, help="big-batch trial budget")
    parser.add_argument("--small-cycles", type=int, default=20_000, help="one-at-a-time budget")
    parser.add_argument("--rrhc-cycles", type=int, default=300_000)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    parser.add_argument(
        "--climb-cycles", type=int, default=3_000_000, help="computed-ahead climbs' budget"
    )
    parser.add_argument(
        "--only-climbs", action="store_true", help="only the computed-ahead climbs' rows"
    )
    args = parser.parse_args()
    registry = load_registry()
    n, s, r = args.cycles, args.small_cycles, args.repeats
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    rows: list[tuple[str, float | None]] = []

    def row(name: str, value: float | None) -> float | None:
        rows.append((name, value))
        shown = "not installed" if value is None else f"{value * 1e9:10.0f} ns/cycle"
        print(f"  {name:<58} {shown}", flush=True)
        return value

    print(
        f"rrhc, tabu and hooke-jeeves computed ahead vs stepped (issue 17), Eq. 1 f 6, censored, "
        f"{args.climb_cycles} cycles ahead, a tenth stepped (best of {r}):"
    )
    stepped = stepped_registry(registry)
    print(
        f"  {'':<52} {'ahead wall':>11} {'cpu':>6}  {'stepped wall':>12} {'cpu':>6}  "
        f"{'ratio wall':>10} {'cpu':>6}   (ns/cycle)"
    )
    cells = (
        (5, 6, "auto"),
        (6, 6, "auto"),
        (5, 4, "table"),
        (6, 3, "table"),
        (5, 5, "table"),
        (6, 4, "table"),
    )
    for ndim, ndiv, evaluation in cells:
        n_config = (2**ndiv + 1) ** ndim
        for searcher, options in (
            ("rrhc", {}),
            ("rrhc", {"memory": True}),
            ("tabu", {}),
            ("hooke-jeeves", {}),
        ):
            # memory on a space the budget would nearly exhaust measures its last-resort
            # draws (a pass over the whole space each), not climbing: a budget well below it
            n = min(args.climb_cycles, n_config // 8) if options else args.climb_cycles
            label = (
                f"{searcher} ndim {ndim} ndiv {ndiv} "
                f"{'separable' if evaluation == 'auto' else 'table'}"
                + (f" memory ({n:.0e} cycles)" if options else "")
            )
            ahead, step = ahead_vs_stepped(
                registry, stepped, searcher, ndim, ndiv, evaluation, options, n, r
            )
            (aw, ac), (sw, sc) = ahead, step
            print(
                f"  {label:<52} {aw * 1e9:11.0f} {ac * 1e9:6.0f}  {sw * 1e9:12.0f} "
                f"{sc * 1e9:6.0f}  {sw / aw:9.1f}x {sc / ac:5.1f}x",
                flush=True,
            )
    if args.only_climbs:
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return

    print(f"Eq. 1 ndim 5, ndiv 6, {n} cycles, censored (best of {r}):")
    h_rand = row(
        "hillbench random (default batch)",
        best_of(lambda: harness_trial(registry, Component("random"), 5, 6, n), r),
    )
    h_grid = row(
        "hillbench grid-refinement (default batch)",
        best_of(lambda: harness_trial(registry, Component("grid-refinement"), 5, 6, n), r),
    )
    hand_el = row(
        "hand-written numpy, Eq. 1 elementwise",
        best_of(lambda: hand_random(n, 5, 6, table=False), r),
    )
    hand_tab = row(
        "hand-written numpy, Eq. 1 from per-dimension tables",
        best_of(lambda: hand_random(n, 5, 6, table=True), r),
    )
    share, peak = distinct_share(n)
    row("  of which the exact distinct count (alone, same codes)", share)
    print(
        f"  distinct count: {share / h_rand:.1%} of the random trial, peak {peak:.0f} MiB "
        f"traced beyond its input (aim < 10%, < 300 MB)"
    )
    print(f"one configuration per round, ndim 5, ndiv 6, {s} cycles (best of {r}):")
    h_one = row(
        "hillbench random, batch = 1",
        best_of(lambda: harness_trial(registry, Component("random", {"batch": 1}), 5, 6, s), r),
    )
    h_fi = row(
        "hillbench first-improvement",
        best_of(lambda: harness_trial(registry, Component("first-improvement"), 5, 6, s), r),
    )
    hand_one = row(
        "hand-written numpy, one configuration at a time",
        best_of(lambda: hand_one_at_a_time(s, 5, 6), r),
    )
    ng_one = row("nevergrad DiscreteOnePlusOne ask/tell", nevergrad_loop(s, 5, 6))
    gfo_one = row("gradient-free-optimizers HillClimbingOptimizer", gfo_loop(s, 5, 6))
    print(f"rrhc, ndim 3, ndiv 6, {args.rrhc_cycles} cycles (best of {r}):")
    h_rrhc = row("hillbench rrhc", best_of(lambda: rrhc_harness(registry, args.rrhc_cycles), r))
    hand_rrhc = row(
        "hand-written numpy rrhc (bench_overhead.py)",
        best_of(lambda: rrhc_hand(args.rrhc_cycles), r),
    )

    print("ratios (aim):")
    print(f"  random / hand table loop          {h_rand / hand_tab:6.2f}x  (<= 1.5x)")
    print(f"  grid-refinement / hand table loop {h_grid / hand_tab:6.2f}x  (<= 1.5x)")
    print(f"  hand elementwise / hand table     {hand_el / hand_tab:6.2f}x")
    print(f"  random batch 1 / hand one-at-a-time {h_one / hand_one:6.2f}x  (<= 10 us/cycle)")
    print(f"  first-improvement / hand one-at-a-time {h_fi / hand_one:6.2f}x")
    for name, other in (("nevergrad", ng_one), ("gradient-free-optimizers", gfo_one)):
        if other is not None:
            print(f"  {name} / hillbench random batch 1  {other / h_one:6.2f}x")
    print(f"  rrhc / hand rrhc                  {h_rrhc / hand_rrhc:6.2f}x  (<= 1.2x)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
