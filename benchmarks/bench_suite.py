"""Wall time of one suite on 1 and 2 process workers and on Dask with 2 local workers.

Run: python benchmarks/bench_suite.py [--trials N] [--repeat R]

The same suite (Eq. 1, ndim 3, ndiv 6, f 6 and 8; rrhc, grid refinement and random search;
40 trials a cell by default: 240 trials) runs through the harness's executors exactly as
``hillbench run`` drives them (tasks from ``make_tasks``, pool start-up included, no store or
report), side by side in one process, and the per-trial cycles are checked to be identical.
Printed: wall times, speed-ups, and the peak resident memory of the driver plus its workers
(sampled every 50 ms). Aims: 2 workers >= 1.7x faster than 1; Dask within 20% of the pool.
The load average is printed too: on a shared machine, numbers taken under load are noise.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import threading
import time

from harness.registry.registry import load_registry
from harness.specs import CellSpec, Component, Target
from harness.suite.executors import (
    DaskExecutor,
    ProcessExecutor,
    WorkerConfig,
    WorkItem,
    make_tasks,
)
from harness.suite.run import Suite


def _suite(trials: int) -> Suite:
    cells = []
    for f in (6, 8):
        cell = CellSpec(
            suite="bench",
            scenario="bowl",
            cell={"heuristic.f": f},
            space={"ndim": 3, "ndiv": 6, "low": 0.0, "high": 1.0},
            simulator=Component("identity"),
            heuristic=Component("bowl-cosine", {"f": f}),
            world=None,
            targets=(Target(0.0), Target(0.05)),
            budget=3_000_000,
        )
        searchers = [Component("rrhc"), Component("grid-refinement"), Component("random")]
        cells.append((cell, searchers, trials))
    return Suite(path=None, name="bench", trials=trials, seed=1, cells=cells)


class PeakMemory:
    """Peak summed RSS of this process and all its descendants, sampled in a thread."""

    def __init__(self, every: float = 0.05) -> None:
        import psutil

        self.proc = psutil.Process()
        self.every = every
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> int:
        total = 0
        for p in [self.proc, *self.proc.children(recursive=True)]:
            with contextlib.suppress(Exception):  # a worker that just exited
                total += p.memory_info().rss
        return total

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self._sample())
            self._stop.wait(self.every)

    def __enter__(self) -> PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _time(make, items, config, jobs: int) -> tuple[float, int, dict]:
    with PeakMemory() as mem:
        t0 = time.perf_counter()
        with make() as ex:
            results = {}
            for batch in ex.run(make_tasks(items, jobs), config):
                for ident, r in batch:
                    results[ident] = (r.cycles, tuple((k, t.cycles) for k, t in r.targets.items()))
        wall = time.perf_counter() - t0
    return wall, mem.peak, results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--trials", type=int, default=40, help="trials per cell (2 cells x 3 searchers)"
    )
    ap.add_argument("--repeat", type=int, default=1, help="runs of each; the best is kept")
    args = ap.parse_args()

    registry = load_registry()
    suite = _suite(args.trials)
    items = [WorkItem(s, registry.trial_identity(s)) for s in suite.trial_specs()]
    config = WorkerConfig()
    load0 = os.getloadavg()
    print(
        f"suite: {len(items)} trials (Eq. 1, ndim 3, ndiv 6, f 6 and 8; "
        f"rrhc, grid-refinement, random); {os.cpu_count()} cores; "
        f"load average at start {load0[0]:.2f}"
    )

    runs = {
        "process, 1 worker": (lambda: ProcessExecutor(1), 1),
        "process, 2 workers": (lambda: ProcessExecutor(2), 2),
        "dask, 2 local workers": (lambda: DaskExecutor("local", 2), 2),
    }
    measured: dict[str, tuple[float, int]] = {}
    reference = None
    for name, (make, jobs) in runs.items():
        best = None
        for _ in range(args.repeat):
            wall, peak, results = _time(make, items, config, jobs)
            if reference is None:
                reference = results
            assert results == reference, f"{name}: per-trial cycles differ from the first run"
            if best is None or wall < best[0]:
                best = (wall, peak)
        measured[name] = best

    one = measured["process, 1 worker"][0]
    two = measured["process, 2 workers"][0]
    dask = measured["dask, 2 local workers"][0]
    print(f"{'executor':<24}{'wall s':>9}{'speed-up':>10}{'peak RSS MiB':>14}")
    for name, (wall, peak) in measured.items():
        print(f"{name:<24}{wall:>9.2f}{one / wall:>9.2f}x{peak / 2**20:>14.0f}")
    print(
        f"2 workers vs 1: {one / two:.2f}x (aim >= 1.7x: {'met' if one / two >= 1.7 else 'MISSED'})"
    )
    ratio = dask / two
    print(
        f"dask vs process pool (2 workers each): {ratio:.2f} of the pool's time "
        f"(aim within 20%: {'met' if ratio <= 1.2 else 'MISSED'})"
    )
    print("per-trial cycles identical on all three: yes")
    load1 = os.getloadavg()
    print(
        f"load average at end {load1[0]:.2f}"
        + (
            "  (other work was running: rerun when the machine is quiet)"
            if max(load0[0], load1[0]) > 2.5
            else ""
        )
    )


if __name__ == "__main__":
    main()
