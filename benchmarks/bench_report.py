"""The report at scale: ``hillbench report`` on a 2,000-trial and a 20,000-trial store.

Run: python benchmarks/bench_report.py [--dir DIR] [--keep] [--only small|large]

Builds both stores by running real suites (``hillbench run --record none --no-report``,
the process pool): 500 cells (5 scenarios x 100 cells: f x ndim), 2 searchers, 2 trials a
cell for the small store (2,000 trials) and 20 for the large one (20,000 trials). Then times
``hillbench report`` on each in a child process and prints its wall time and peak resident
memory (``ru_maxrss`` of the child). Aims (issue #22 item 8): 2,000 trials <= 60 s and
<= 400 MB; 20,000 trials <= 90 s and <= 1 GB. CPU time (user + sys) is printed beside the
wall time: on a loaded machine it is the steadier measure. Then a no-op rerun (everything
resumed) is timed: an unchanged report is not redrawn (if it is, the parts of its key that
changed are named). The load average is printed beside every number.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIOS = 5
F_VALUES = [2 + i for i in range(25)]  # 25 values of f
NDIMS = [2, 3, 4, 5]  # x 4 = 100 cells a scenario


def suite_text(trials: int) -> str:
    parts = [f'[suite]\nname = "scale"\ntrials = {trials}\nseed = 7\n']
    for s in range(SCENARIOS):
        parts.append(
            f'[[scenario]]\nname = "bowl-{s}"\n'
            f"space = {{ ndim = 2, ndiv = {3 + s % 2}, low = 0.0, high = 1.0 }}\n"
            'simulator = "identity"\n'
            'heuristic = { name = "bowl-cosine", f = 4 }\n'
            "targets = [0.0, 0.05]\n"
            "budget = { cycles = 200_000, per_config = 10 }\n"
            'searchers = ["rrhc", "random"]\n'
            f'sweep = {{ "heuristic.f" = {F_VALUES}, "space.ndim" = {NDIMS} }}\n'
        )
    return "\n".join(parts)


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


_CHILD = (
    "import resource, sys\n"
    "from harness.cli import main\n"
    "try:\n"
    "    rc = main(sys.argv[1:])\n"
    "finally:\n"
    "    peak = max(resource.getrusage(w).ru_maxrss\n"
    "               for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))\n"
    "    cpu = sum(getattr(resource.getrusage(w), f) for w in (resource.RUSAGE_SELF,\n"
    "              resource.RUSAGE_CHILDREN) for f in ('ru_utime', 'ru_stime'))\n"
    "    print(f'PEAK_KB {peak} CPU_S {cpu}', file=sys.stderr)\n"
    "sys.exit(rc)\n"
)


def hillbench(*args: str) -> tuple[float, float, int, subprocess.CompletedProcess]:
    """Run ``hillbench ARGS`` in a child; (wall s, CPU s, its peak RSS in bytes, the result)."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD, *args], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode not in (0, 1):
        sys.exit(f"hillbench {' '.join(args)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    tail = done.stderr.rsplit("PEAK_KB ", 1)[1].split()
    return wall, float(tail[2]), int(tail[0]) * 1024, done


def build(root: Path, trials: int) -> Path:
    out = root / f"trials-{trials}"
    scenario = root / f"scale-{trials}.toml"
    scenario.write_text(suite_text(trials))
    db = out / "results.sqlite"
    if not db.exists():
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "harness.cli", "run", str(scenario), "--out", str(out),
             "--record", "none", "--no-report", "--no-estimate", "--quiet"],
            check=False,
        )  # fmt: skip
        print(f"built {db} in {time.perf_counter() - t0:.0f} s ({load()})", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default=None, help="where the stores go (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the stores")
    ap.add_argument("--only", choices=["small", "large"], default=None)
    args = ap.parse_args()
    root = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="hillbench-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    sizes = {"small": (2, 60, 400), "large": (20, 90, 1000)}
    try:
        for name, (trials, aim_s, aim_mb) in sizes.items():
            if args.only and args.only != name:
                continue
            out = build(root, trials)
            (out / ".report-key.json").unlink(missing_ok=True)  # draw it, even if drawn before
            wall, cpu, peak, done = hillbench("report", "--db", str(out / "results.sqlite"))
            n = 500 * 2 * trials
            ok = "ok" if wall <= aim_s and peak <= aim_mb * 2**20 else "OVER"
            print(
                f"report, {n} trials (500 cells): {wall:.1f} s ({cpu:.1f} s CPU), "
                f"peak RSS {peak / 2**20:.0f} MB "
                f"(aim <= {aim_s} s, <= {aim_mb} MB: {ok}); {load()}",
                flush=True,
            )
            html = out / "report.html"
            print(f"  report.html {html.stat().st_size / 2**20:.1f} MB; "
                  f"{len(list((out / 'figures').glob('*.png')))} PNG")  # fmt: skip
            scenario = root / f"scale-{trials}.toml"
            stamp = out / ".report-key.json"
            before = json.loads(stamp.read_text()).get("parts", {})
            drawn_at = html.stat().st_mtime_ns
            wall2, cpu2, _, done = hillbench(
                "run", str(scenario), "--out", str(out), "--record", "none", "--no-estimate"
            )
            after = json.loads(stamp.read_text()).get("parts", {})
            changed = [k for k in after if before.get(k) != after[k]]
            redrawn = html.stat().st_mtime_ns != drawn_at
            what = "not redrawn" if not redrawn else f"REDRAWN (key parts changed: {changed})"
            print(
                f"  no-op resume: {wall2:.1f} s ({cpu2:.1f} s CPU), report {what}; {load()}",
                flush=True,
            )
    finally:
        if not args.keep and not args.dir:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
