"""What recording a closed-loop drive costs, measured side by side in one run.

    python benchmarks/bench_drive_recording.py [--repeat 3] [--steps 12]

One drive of each searcher on `scenarios/closed-loop.toml`'s heaviest cell (the wide
corridor, ndiv 5, 1,000 cycles a step, every step tabulated), unrecorded and recorded (every
candidate, no cap), the best of ``--repeat`` runs each, interleaved so both see the same load,
with the load average beside them. Prints the seconds a step each way, their ratio, and what
recording adds a step: the estimate's ``RECORD_*`` terms price a recorded drive by it
(harness/suite/estimate.py). No aim of its own: issue 20's 2x aim is for open-loop table trials
(benchmarks/bench_recording.py); a drive's recording is the default for the first drive of
each searcher-and-cell group, so what it costs is part of every closed-loop run's time.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness import load_registry  # noqa: E402
from harness.engine.trial import run_trial  # noqa: E402
from harness.recording import RecordingPolicy  # noqa: E402
from harness.scenario import load_suite  # noqa: E402

SUITE = """
[suite]
name = "bench-drive"
trials = 1
seed = 2013

[[scenario]]
name = "drive"
world = {{ name = "perlin-corridor", preset = "wide", length = 8.0, resolution = 0.001 }}
simulator = {{ name = "diff-drive", segment_length = 0.3 }}
heuristic = "path-clearance"
space = {{ ndim = 4, ndiv = 5, low = -2.1, high = 2.1 }}
closed_loop = {{ cycles_per_step = 1000, execute_segments = 1, max_steps = {steps} }}
searchers = ["rrhc", "hooke-jeeves", "coordinate-descent", "random"]
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="the best of N runs each")
    ap.add_argument("--steps", type=int, default=12, help="a drive's most control steps")
    args = ap.parse_args()
    registry = load_registry()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "drive.toml"
        path.write_text(SUITE.format(steps=args.steps))
        specs = load_suite(path, registry).trial_specs()
        print(f"load average (1, 5, 15 min): {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
        print(
            f"{'searcher':<20} {'steps':>5} {'plain s/step':>12} {'recorded s/step':>16} "
            f"{'ratio':>6} {'added s/step':>13}"
        )
        for spec in specs:
            policy = RecordingPolicy("all", max_cycles=0, root=Path(tmp) / "recordings")
            run_trial(spec, registry)  # the corridor, numba's caches, rerun's import
            run_trial(spec, registry, listener=policy.listener_for(spec, spec.identity()))
            best = {"plain": float("inf"), "recorded": float("inf")}
            steps = 0
            for _ in range(args.repeat):  # interleaved: both see the same load
                for key in best:
                    listener = None
                    if key == "recorded":
                        listener = policy.listener_for(spec, spec.identity())
                    t0 = time.perf_counter()
                    result = run_trial(spec, registry, listener=listener)
                    best[key] = min(best[key], time.perf_counter() - t0)
                    steps = result.drive["steps"]
            plain, rec = best["plain"] / steps, best["recorded"] / steps
            print(
                f"{spec.searcher.label:<20} {steps:>5} {plain:>12.4f} {rec:>16.4f} "
                f"{rec / plain:>6.1f} {rec - plain:>13.4f}"
            )
        print(f"load average (1, 5, 15 min): {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
