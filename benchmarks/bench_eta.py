"""How far the progress's ETA is from the time the trials really took, as a run goes.

Run: python benchmarks/bench_eta.py SCENARIO.toml [--trials N] [--seed S] [--jobs J] [--executor E]
     [--as-user]

Runs ``hillbench run SCENARIO --record none --no-report`` in this process (the process pool's
workers as usual) into a throw-away store, prints the estimate it made before its trials
beside the seconds they then took (from the estimate's line to the last trial), and after
every finished trial notes the ETA's
seconds (the unrounded :meth:`WorkModel.seconds_left` behind the ``ETA`` the user sees). When
the trials are done, the time that really remained at each point is known, so the table
prints, at 10%, 20%, ... 90% of the trials done, the ETA, the time left and their error
(``+48%``: the ETA said 1.48x the time left), and the same at each tenth of the trials' time
(a suite whose heavy trials come first is 10% done, by trials, late in its time). Aim
(issues #17 item 5, #20 item 1): within 30% once 10% is done. The load average is printed
before and after: under a changing load the time left changes with it, and no ETA can
foresee that.

``--as-user`` runs it as a user does (``hillbench run SCENARIO --out DIR``: the default
recording and the report) and prints, beside the estimate's ``= ~T from now``, the seconds
from its line to the run's end: the estimate's aim (issue #20 item 1) in the same run as
the ETA's.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

from harness import cli
from harness.suite.progress import SuiteProgress


def _watch() -> list[tuple[float, int, float]]:
    """Wrap :meth:`SuiteProgress.finished`: (time, trials done, ETA seconds) per trial."""
    points: list[tuple[float, int, float]] = []
    finished = SuiteProgress.finished

    def spy(self, spec, result):
        finished(self, spec, result)
        if self.work is not None:
            points.append((time.monotonic(), len(points) + 1, self.work.seconds_left()))

    SuiteProgress.finished = spy
    return points


class _Lines(io.TextIOBase):
    """The run's output, each line with the time it was written."""

    def __init__(self) -> None:
        self.lines: list[tuple[float, str]] = []

    def write(self, text: str) -> int:
        self.lines += [(time.monotonic(), line) for line in text.splitlines() if line]
        return len(text)


def _table(points: list[tuple[float, int, float]]) -> list[tuple[int, float, float, float]]:
    """(percent, ETA, time left, error) at each tenth of the trials done."""
    end = points[-1][0]
    total = points[-1][1]
    rows = []
    for tenth in range(1, 10):
        t, done, eta = next(p for p in points if p[1] >= total * tenth / 10)
        left = end - t
        rows.append((round(100 * done / total), eta, left, eta / left - 1 if left > 0 else 0.0))
    return rows


def _table_by_time(points, start: float) -> list[tuple[int, float, float, float]]:
    """(percent, ETA, time left, error) at each tenth of the trials' time from ``start``: the
    ETA the user saw then (the last one shown before it)."""
    end = points[-1][0]
    rows = []
    for tenth in range(1, 10):
        at = start + (end - start) * tenth / 10
        shown = [p for p in points if p[0] <= at]
        if not shown:
            continue
        t, _, eta = shown[-1]
        left = end - t
        rows.append((10 * tenth, eta, left, eta / left - 1 if left > 0 else 0.0))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario")
    parser.add_argument("--trials", type=int)
    parser.add_argument(
        "--seed", type=int, help="another suite seed: a suite's run lengths are fixed by its seed"
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--executor", default="process")
    parser.add_argument(
        "--as-user", action="store_true", help="default recording and the report, into --out"
    )
    args = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    points = _watch()
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["run", args.scenario, "--jobs", str(args.jobs), "--executor", args.executor]
        if args.as_user:
            argv += ["--out", str(Path(tmp) / "out")]
        else:
            argv += ["--db", str(Path(tmp) / "eta.sqlite"), "--record", "none", "--no-report"]
        if args.trials:
            argv += ["--trials", str(args.trials)]
        if args.seed is not None:
            argv += ["--seed", str(args.seed)]
        out = _Lines()
        t0 = time.monotonic()
        with contextlib.redirect_stdout(out):
            status = cli.main(argv)
        t_end = time.monotonic()
        wall = t_end - t0
    print(f"load average after: {os.getloadavg()}")
    if not points:
        print("no ETA was shown (nothing to run, or --no-estimate)", file=sys.stderr)
        return 1
    print(f"run: {wall:.1f} s wall, {points[-1][1]} trials, exit {status}")
    said = [(t, line) for t, line in out.lines if line.startswith("estimate:") and "~" in line]
    for _, line in said:
        if "from now" in line or "expect" in line:
            print(line)
    if said:
        print(f"then {points[-1][0] - said[-1][0]:.1f} s until the last trial finished")
        if args.as_user:
            print(f"and {t_end - said[-1][0]:.1f} s until the run ended (its report written)")
    start = said[-1][0] if said else points[0][0]
    for what, rows in (
        ("trials done", _table(points)),
        ("the trials' time gone (from the estimate's line)", _table_by_time(points, start)),
    ):
        print(f"at each tenth of {what}:")
        print(f"{'at':>5} {'ETA s':>8} {'left s':>8} {'error':>7}")
        worst = 0.0
        for pct, eta, left, err in rows:
            print(f"{pct:>4}% {eta:>8.1f} {left:>8.1f} {err:>+7.0%}")
            worst = max(worst, abs(err))
        print(f"worst |error| from 10% on: {worst:.0%} (aim <= 30%)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
