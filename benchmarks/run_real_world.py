"""Run ``scenarios/paper-real-world.toml`` with cost tables and print the paper comparison.

    python benchmarks/run_real_world.py [--trials N] [--jsonl out.jsonl]

Prints the harness's per-cell table (cycles to the global minimum, K, success, rrhc
speed-ups), then the mean global minimum of the corridors, the mean best cost within the
5000-cycle budget cells and the mean best-so-far curves at a few checkpoints (Fig. 7/8),
next to the paper's numbers. Serial, one process; tables are cached under
``$HILLBENCH_CACHE/tables`` (default ``hillbench-cache/tables``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from harness import load_registry
from harness.report.text import format_table
from harness.results import TargetResult, TrialResult
from harness.scenario import load_suite
from harness.store.records import record, write_records
from harness.suite.run import run_suite

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper-real-world.toml"

# section 4.1 / 4.2: mean cycles to the global minimum, mean minimum cost
PAPER_CYCLES = {
    ("wide", 3): {"rrhc": 468, "grid-refinement": 3219, "random": 2735},
    ("wide", 5): {"rrhc": 1.1e5, "grid-refinement": 5.5e5, "random": 5.0e5},
    ("thin", 3): {"rrhc": 175, "grid-refinement": 2526, "random": 646},
    ("thin", 5): {"rrhc": 4.6e4, "grid-refinement": 6.0e5, "random": 4.7e5},
}
PAPER_MIN_COST = {
    ("wide", 5): 0.0285,
    ("wide", 3): 0.0410,
    ("thin", 5): 0.4527,
    ("thin", 3): 0.8522,
}
CHECKPOINTS = (10, 100, 500, 1000, 1700, 2000, 5000)


def best_at(trace: list[tuple[int, float]], cycle: int) -> float:
    """Best cost found by ``cycle``: the minimum of the trace entries up to it (a minimum,
    not the last entry, so the result does not depend on the trace being monotone)."""
    return min((v for c, v in trace if c <= cycle), default=np.inf)


def curve(trace: list[tuple[int, float]], n: int) -> np.ndarray:
    """Best-so-far cost at cycles 1..n from a trace of improvements."""
    if not trace:
        return np.full(n, np.inf)
    cyc = np.array([c for c, _ in trace])
    val = np.minimum.accumulate(np.array([v for _, v in trace]))
    k = np.searchsorted(cyc, np.arange(1, n + 1), side="right") - 1
    return np.where(k >= 0, val[np.maximum(k, 0)], np.inf)


def _result(d: dict) -> TrialResult:
    d = {k: v for k, v in d.items() if k not in ("identity", "status")}
    d["targets"] = {
        k: TargetResult(k, t["value"], t["tol"], t["cycles"], t["K"])
        for k, t in d["targets"].items()
    }
    d["trace"] = [tuple(x) for x in d.get("trace", [])]
    return TrialResult(**d)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--jsonl", type=Path, default=None, help="write every result here")
    ap.add_argument("--from-jsonl", type=Path, default=None, help="summarise saved results")
    args = ap.parse_args()
    if args.from_jsonl:
        results = [_result(json.loads(line)) for line in args.from_jsonl.open()]
        print(format_table(results))
    else:
        registry = load_registry()
        suite = load_suite(SCENARIO, registry, trials=args.trials)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        with tempfile.TemporaryDirectory() as tmp:  # a fresh store: every trial runs
            done = run_suite(suite, registry, Path(tmp) / "results.sqlite", executor="serial")
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        results = done.results
        if args.jsonl:
            write_records(args.jsonl, [record(t) for t in done.trials[suite.name]], "jsonl")
        print(format_table(results))
        print(f"\n{len(results)} trials in {wall:.0f} s wall, {cpu:.0f} s CPU")
    failed = [r for r in results if r.error]
    if failed:
        print(f"{len(failed)} failed, first: {failed[0].error}")

    ok = [r for r in results if r.error is None]
    by = defaultdict(list)
    for r in ok:
        by[(r.scenario, r.cell["world.preset"], r.cell["space.ndiv"], r.searcher)].append(r)

    print("\nCycles to the global minimum (scenario 'global'), ours vs the paper")
    print(
        f"{'cell':<10} {'searcher':<16} {'mean':>10} {'median':>10} {'paper':>9} "
        f"{'K median':>9} {'K max':>7} {'success':>8} {'speed-up':>9} {'paper':>6}"
    )
    for (preset, ndiv), paper in PAPER_CYCLES.items():
        ref = by[("global", preset, ndiv, "rrhc")]
        ref_mean = np.mean([r.cycles_to("global") or r.budget for r in ref]) if ref else np.nan
        for name, p in paper.items():
            rs = by[("global", preset, ndiv, name)]
            if not rs:
                continue
            cyc = np.array([r.cycles_to("global") or r.budget for r in rs], dtype=float)
            hit = np.array([r.cycles_to("global") is not None for r in rs])
            ks = np.array([r.targets["global"].K for r in rs])
            up = cyc.mean() / ref_mean
            print(
                f"{preset}-{ndiv:<5} {name:<16} {cyc.mean():>10.4g} {np.median(cyc):>10.4g} "
                f"{p:>9.3g} {np.median(ks):>9.0f} {ks.max():>7} {hit.sum():>4}/{len(rs):<3} "
                f"{up:>8.2f}x {p / paper['rrhc']:>5.1f}x"
            )

    print("\nMinimum costs: mean over corridors of the exact grid minimum, and of the best cost")
    print("found within 5000 cycles (scenario 'curves'), vs the paper's mean minimum cost")
    print(
        f"{'cell':<10} {'global min':>10} {'rrhc@5000':>10} {'grid@5000':>10} "
        f"{'random@5000':>11} {'paper':>7}"
    )
    for (preset, ndiv), paper in PAPER_MIN_COST.items():
        g = by[("global", preset, ndiv, "rrhc")]
        gmin = np.mean([r.targets["global"].value for r in g]) if g else np.nan
        row = [
            np.mean([r.best_cost for r in by[("curves", preset, ndiv, s)]] or [np.nan])
            for s in ("rrhc", "grid-refinement", "random")
        ]
        print(
            f"{preset}-{ndiv:<5} {gmin:>10.4f} {row[0]:>10.4f} {row[1]:>10.4f} "
            f"{row[2]:>11.4f} {paper:>7.4f}"
        )

    print("\nMean best-so-far cost at checkpoints (scenario 'curves'; Fig. 7 wide, Fig. 8 thin)")
    print(f"{'cell':<10} {'searcher':<16} " + " ".join(f"{c:>8}" for c in CHECKPOINTS))
    for preset, ndiv in PAPER_CYCLES:
        for name in ("rrhc", "grid-refinement", "random"):
            rs = by[("curves", preset, ndiv, name)]
            if not rs:
                continue
            vals = [np.mean([best_at(r.trace, c) for r in rs]) for c in CHECKPOINTS]
            print(f"{preset}-{ndiv:<5} {name:<16} " + " ".join(f"{v:>8.4f}" for v in vals))
    for preset in ("wide", "thin"):
        coarse, fine = by[("curves", preset, 3, "rrhc")], by[("curves", preset, 5, "rrhc")]
        if coarse and fine:
            f = np.mean([curve(r.trace, 5000) for r in fine], axis=0)
            c = np.mean([curve(r.trace, 5000) for r in coarse], axis=0)
            not_below = np.flatnonzero(f >= c)
            if len(not_below) == 0:
                text = "from cycle 1"
            elif not_below[-1] == len(f) - 1:
                text = "never for good within 5000 cycles"
            else:
                text = f"from cycle {int(not_below[-1]) + 2} on"
            print(
                f"{preset}: fine rrhc's mean best-so-far stays below coarse rrhc's {text} "
                f"(paper: {'~1700' if preset == 'wide' else '~100'}; not the same corridors: "
                f"the instance seed includes the space)"
            )


if __name__ == "__main__":
    main()
