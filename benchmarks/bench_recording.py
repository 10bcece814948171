"""How fast and how small recordings are, measured side by side in one run.

    python benchmarks/bench_recording.py [--cycles 200000] [--trial-budget 20000] [--repeat 3]
                                         [--trials-only]

Prints:
  1. cycles per second logged for robot rollouts (the paper's 4-D diff-drive, 241 path points
     each) by hillbench's recorder (buffered, ``send_columns`` in chunks, paths decimated to
     17 points and quantised to 1/1024 m), at searcher batch sizes 8 (a hill-climbing step)
     and 1024 (grid refinement), against a naive recorder that calls ``rr.log`` per cycle for
     the same entities;
  2. bytes per cycle in the .rrd file (total, and without the static scene);
  3. the wall time of one recorded trial against the same trial unrecorded (direct
     evaluation, and with the cost table, where the recorder must make the paths the table
     skips), against two unrecorded baselines: the trial stepped round by round as a recorded
     one is ("stepwise", the baseline of issue 20's aim) and the trial as a suite runs it
     unrecorded today ("default": rrhc computes a table trial ahead, lookahead); and the CPU
     time of the process (every thread: rerun's writers too), which a busy machine disturbs
     less; the best of --repeat runs each, interleaved so all see the same load, with the load
     average beside them. The recorded trial reuses the scene, static entities and blueprint
     the last recording of its world made (as every searcher but the first of a trial index
     does in a suite); the first recording of a world, which makes them, is timed apart.
Aims (issues 5, 13 and 20): >= 100000 cycles/s, < 600 bytes per cycle, a recorded trial <= 2x
the stepwise unrecorded one, with direct and with table evaluation.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness import load_registry  # noqa: E402
from harness.engine.trial import build_parts, run_trial  # noqa: E402
from harness.recording import TrialRecorder  # noqa: E402
from harness.scenario import load_suite  # noqa: E402

SUITE = """
[suite]
name = "bench"
trials = 1
seed = 2013

[[scenario]]
name = "robot"
space = {{ ndim = 4, ndiv = {ndiv}, low = -2.1, high = 2.1 }}
simulator = "diff-drive"
heuristic = "path-clearance"
world = {{ name = "perlin-corridor", preset = "wide" }}
targets = [0.0]
budget = {budget}
stop = "budget"
evaluation = "{evaluation}"
searchers = ["rrhc"]
"""


def forget_recordings() -> None:
    """Empty the stores the recorders of this process reuse (``harness.recording.memo``)."""
    from harness.recording import memo

    for store in (memo.SCENES, memo.STATICS, memo.BLUEPRINTS):
        store.clear()


def robot_spec(registry, tmp: Path, budget: int, evaluation: str, ndiv: int = 5):
    path = tmp / f"bench-{evaluation}-{ndiv}.toml"
    path.write_text(textwrap.dedent(SUITE.format(budget=budget, evaluation=evaluation, ndiv=ndiv)))
    return load_suite(path, registry).trial_specs()[0]


def feed(recorder: TrialRecorder, batches, cycles: int) -> float:
    """Seconds to log ``cycles`` cycles through the recorder (flush and close included)."""
    t0 = time.perf_counter()
    done = 0
    k = 0
    while done < cycles:
        rows, costs, rollout = batches[k % len(batches)]
        n = min(len(costs), cycles - done)
        recorder.batch(done, rows[:n], costs[:n], rollout if n == len(costs) else None)
        done += n
        k += 1
    recorder._flush()
    recorder._close()
    return time.perf_counter() - t0


def make_batches(parts, size: int, total: int, rng) -> list:
    out = []
    for _ in range(max(1, total // size)):
        rows = parts.space.sample(rng, size)
        costs, rollout = parts.evaluate(rows)
        out.append((rows, costs, rollout))
    return out


def naive(path: Path, batches, cycles: int, parts) -> float:
    """The same entities, one ``rr.log`` call per entity per cycle."""
    import rerun as rr

    from harness.recording import CostScale, polylines

    rec = rr.RecordingStream("hillbench", recording_id="naive")
    rec.save(str(path))
    scale = CostScale(np.concatenate([b[1] for b in batches]), 0.0, 1.0)
    keep = np.unique(np.round(np.linspace(0, 240, 17)).astype(int))
    best = np.inf
    t0 = time.perf_counter()
    done = 0
    k = 0
    while done < cycles:
        rows, costs, rollout = batches[k % len(batches)]
        pts = polylines(rows / parts.space.max_index)  # 4-D: parallel coordinates
        colours = scale.colours(costs)
        for i in range(len(costs)):
            if done >= cycles:
                break
            done += 1
            best = min(best, costs[i])
            rec.set_time("cycle", sequence=done)
            path3 = np.zeros((len(keep), 3), np.float32)
            path3[:, :2] = rollout.positions[i, keep]
            rec.log("world/candidates", rr.LineStrips3D([path3], colors=[colours[i]]))
            rec.log("control/candidates", rr.LineStrips2D([pts[i]], colors=[colours[i]]))
            rec.log("cost/candidate", rr.Scalars(costs[i]))
            rec.log("cost/best", rr.Scalars(best))
        k += 1
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200_000)
    ap.add_argument("--naive-cycles", type=int, default=10_000)
    ap.add_argument("--trial-budget", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3, help="trial timings: the best of N runs")
    ap.add_argument(
        "--trials-only", action="store_true", help="only part 3 (recorded vs unrecorded trials)"
    )
    args = ap.parse_args()
    registry = load_registry()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        spec = robot_spec(registry, tmp, budget=args.cycles, evaluation="direct")
        parts = build_parts(spec, registry)
        points = parts.simulate(parts.space.sample(rng, 1)).positions.shape[1]
        print(f"robot: 4-D diff-drive, ndiv 5, {points} path points per rollout")
        print()
        if not args.trials_only:
            logging_rates(args, tmp, spec, parts, rng)
        trial_ratios(args, registry, tmp)
    return 0


def logging_rates(args, tmp: Path, spec, parts, rng) -> None:
    print("1-2. logging robot rollouts")
    print(
        f"{'recorder':<34} {'batch':>6} {'cycles':>8} {'cycles/s':>10} {'B/cycle':>8} "
        f"{'B/cycle (no static)':>20}"
    )
    static = None
    for size in (8, 1024):
        batches = make_batches(parts, size, 16384, rng)
        # the static part alone (world mesh, properties, blueprint): a recording of 0 cycles
        if static is None:
            empty = TrialRecorder(tmp / "empty.rrd", "empty", max_cycles=0)
            empty.start({"spec": spec, "parts": parts, "targets": []})
            empty._close()
            static = (tmp / "empty.rrd").stat().st_size
        rec = TrialRecorder(tmp / f"rec-{size}.rrd", f"rec-{size}", max_cycles=0)
        rec.start({"spec": spec, "parts": parts, "targets": []})
        seconds = feed(rec, batches, args.cycles)
        size_b = (tmp / f"rec-{size}.rrd").stat().st_size
        print(
            f"{'hillbench (send_columns, chunks)':<34} {size:>6} {args.cycles:>8} "
            f"{args.cycles / seconds:>10.0f} {size_b / args.cycles:>8.0f} "
            f"{(size_b - static) / args.cycles:>20.0f}"
        )
        seconds = naive(tmp / f"naive-{size}.rrd", batches, args.naive_cycles, parts)
        size_b = (tmp / f"naive-{size}.rrd").stat().st_size
        print(
            f"{'naive (rr.log per cycle)':<34} {size:>6} {args.naive_cycles:>8} "
            f"{args.naive_cycles / seconds:>10.0f} {size_b / args.naive_cycles:>8.0f} "
            f"{'':>20}"
        )
    print(f"static scene (world mesh, properties, blueprint): {static} bytes")
    print()


def trial_ratios(args, registry, tmp: Path) -> None:
    """Part 3: the best of ``--repeat`` runs of each, unrecorded and recorded, side by side."""
    print(
        f"3. one rrhc trial of {args.trial_budget} cycles (stop = budget), recorded "
        f"(cap {args.trial_budget}) vs unrecorded"
    )
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(
        "two unrecorded baselines, each a whole run_trial (parts, table load, loop):\n"
        "  stepwise: stepped round by round (ask, cost, tell, events), as a recorded trial is,\n"
        "            with a listener that does nothing; the unrecorded trial as issue 20 measured\n"
        "            it, and its aim: recorded <= 2x stepwise\n"
        "  default:  as a suite runs it unrecorded today: with a cost table rrhc computes the\n"
        "            whole trial ahead (lookahead, no rounds, no events); direct evaluation\n"
        "            steps as before, so there default = stepwise"
    )
    print(
        f"{'evaluation':<11} {'default s':>9} {'stepwise s':>11} {'recorded s':>11} "
        f"{'rec/stepwise':>13} {'rec/default':>12} {'CPU rec/stepwise':>17} "
        f"{'CPU rec/default':>16} {'file':>9}"
    )
    from harness.engine.loop import TrialListener
    from harness.engine.tables import Tables

    for evaluation in ("direct", "table"):
        tables = Tables(cache_dir=tmp / "tables") if evaluation == "table" else None
        spec = robot_spec(registry, tmp, args.trial_budget, "auto" if tables else "direct")
        if tables is not None:
            run_trial(spec, registry, tables=tables)  # build the table outside the timing
        # the world's distance field is built once per trial in both runs (it is part of
        # a trial); warm the JIT caches first so neither run pays for compilation
        run_trial(spec, registry, tables=tables)
        out = tmp / f"trial-{evaluation}.rrd"
        warm = TrialRecorder(tmp / "warm.rrd", spec.identity(), max_cycles=args.trial_budget)
        run_trial(spec, registry, listener=warm, tables=tables)  # imports, caches
        wall: dict[str, list[float]] = {"plain": [], "step": [], "rec": [], "cold": []}
        cpu: dict[str, list[float]] = {"plain": [], "step": [], "rec": [], "cold": []}
        for _ in range(args.repeat):  # interleaved, so all see the same machine load
            runs = {
                "plain": None,
                "step": TrialListener(),
                "rec": TrialRecorder(out, spec.identity(), max_cycles=args.trial_budget),
                "cold": TrialRecorder(out, spec.identity(), max_cycles=args.trial_budget),
            }
            traces = []
            for key, listener in runs.items():
                if key == "cold":  # the first recording of its world: nothing kept to reuse
                    forget_recordings()
                c0, t0 = time.process_time(), time.perf_counter()
                result = run_trial(spec, registry, listener=listener, tables=tables)
                wall[key].append(time.perf_counter() - t0)
                cpu[key].append(time.process_time() - c0)
                traces.append(result.trace)
            assert all(t == traces[0] for t in traces)
            assert runs["rec"].error is None and runs["cold"].error is None
        w = {k: min(v) for k, v in wall.items()}
        c = {k: min(v) for k, v in cpu.items()}
        print(
            f"{evaluation:<11} {w['plain']:>9.3f} {w['step']:>11.3f} {w['rec']:>11.3f} "
            f"{w['rec'] / w['step']:>13.2f} {w['rec'] / w['plain']:>12.2f} "
            f"{c['rec'] / c['step']:>17.2f} {c['rec'] / c['plain']:>16.2f} "
            f"{out.stat().st_size / 1e6:>7.2f} MB"
        )
        met = "met" if w["rec"] <= 2 * w["step"] else "not met"
        print(f"{'':<11} aim (recorded <= 2x stepwise, wall): {met}")
        print(
            f"{'':<11} the first recording of a world (nothing kept: scene, static entities "
            f"and blueprint made anew): {w['cold']:.3f} s, {w['cold'] / w['step']:.2f}x stepwise"
        )


if __name__ == "__main__":
    sys.exit(main())
