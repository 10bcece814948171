"""Closed-loop MPC drives: the robot drives the corridor step by step, each step scored
against its exact optimum (harness/engine/drive.py)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, drive, serial_run, stored_trials, suite, wait_until, write

from harness.cli import main
from harness.engine.drive import run_drive, shifted_plan
from harness.registry.registry import load_registry
from harness.scenario import ScenarioError, load_suite
from harness.space import ControlSpace
from harness.store.database import ResultsStore
from harness.suite.executors import (
    ProcessExecutor,
    SerialExecutor,
    WorkerConfig,
    WorkItem,
    make_tasks,
)
from plugins.heuristics.path_clearance import PathClearance
from plugins.searchers.rrhc import RandomRestartHillClimbing
from plugins.simulators.diff_drive import DiffDrive


def write_suite(
    path: Path,
    *,
    trials: str = "2",
    preset: str = "wide",
    length: str = "3.5",
    world: str = "",
    cps: str = "200",
    searchers: str = '["rrhc", { name = "rrhc", warm_start = true }, "random"]',
) -> Path:
    """The closed-loop suite (seed 5, 40 steps); ``world`` adds options to the corridor's
    (TOML text, from its leading comma)."""
    corridor = (
        f'{{ name = "perlin-corridor", preset = "{preset}", length = {length}, '
        f"resolution = 0.001{world} }}"
    )
    scen = drive(cycles_per_step=cps, max_steps=40, world=corridor, searchers=searchers)
    return write(path.parent, suite("cl", trials, 5, scen), path.name)


def _drives(suite, registry):
    return [(spec, run_drive(spec, registry)) for spec in suite.trial_specs()]


def _same(drive: dict) -> dict:
    """A drive without its wall times (the only part that may differ between runs)."""
    out = {k: v for k, v in drive.items() if k not in ("wall_s_per_step", "table_s")}
    out["step_records"] = [
        {k: v for k, v in s.items() if k not in ("wall_s", "table_s")}
        for s in drive["step_records"]
    ]
    return out


def test_every_searcher_with_a_generous_budget_drives_a_straight_wide_corridor(tmp_path, registry):
    names = [n for n in registry.names("searcher") if not n.startswith("nevergrad")]
    assert {"rrhc", "grid-refinement", "random", "tabu", "hooke-jeeves"} <= set(names)
    searchers = "[" + ", ".join(f'"{n}"' for n in names) + "]"
    # amplitude 0: a straight centreline; the wide preset's 5 cm gaps remain
    path = write_suite(
        tmp_path / "s.toml",
        trials="1",
        world=", amplitude = 0.0",
        cps="3000",
        searchers=searchers,
        length="4.0",
    )
    suite = load_suite(path, registry)
    for spec, r in _drives(suite, registry):
        d = r.drive
        assert r.error is None
        assert d["reached"] and d["stop"] == "end", (spec.searcher.name, d["stop"], d["progress"])
        assert d["progress"] >= d["end"] == pytest.approx(2.5)
        assert r.targets["end"].cycles == d["cycles"] == 3000 * d["steps"]


def test_one_cycle_per_step_fails_measurably_more_often_than_a_thousand(tmp_path, registry):
    reached = {}
    for cps in (1, 1000):
        path = write_suite(
            tmp_path / f"s{cps}.toml", trials="8", cps=str(cps), searchers='["random"]'
        )
        suite = load_suite(path, registry)
        reached[cps] = sum(r.drive["reached"] for _, r in _drives(suite, registry))
    # measured (seed 5): 1 cycle per step 0/8, 1000 cycles 8/8
    assert reached[1000] >= reached[1] + 4, reached


def test_each_step_is_scored_against_its_own_exact_optimum(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml", trials="1", cps="30")
    suite = load_suite(path, registry)
    (spec, r), *_ = _drives(suite, registry)
    steps = r.drive["step_records"]
    assert len(steps) >= 4
    space = ControlSpace(**spec.cell.space)
    world = r and _world_of(spec, registry)
    heuristic = PathClearance(space, None, world)
    for s in steps:
        sim = DiffDrive(space, world)
        sim.start = tuple(s["pose"])
        table = heuristic.tabulate(space, sim)  # the whole landscape at this step's pose
        assert s["optimum"] == table.min()
        assert s["best_cost"] == table[space.flat(np.array(s["plan"]))]
        assert s["regret"] == s["best_cost"] - s["optimum"] >= 0
        assert s["found"] == (s["regret"] <= 1e-9)
        assert (s["cycles_to_optimum"] is not None) == s["found"]
    # with 30 cycles of 6561 some steps miss their optimum, and the record says so
    assert any(not s["found"] for s in steps)
    assert r.drive["mean_regret"] == pytest.approx(np.mean([s["regret"] for s in steps]))


def _world_of(spec, registry):
    from harness.registry.registry import build

    world_rng, _, _ = spec.rngs()
    return build(registry.get("world", spec.cell.world.name), world_rng, **spec.cell.world.options)


def test_step_and_drive_metrics_agree_with_the_driven_trajectory(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml", trials="2", cps="10", preset="thin")
    suite = load_suite(path, registry)
    drives = _drives(suite, registry)
    stops = set()
    for spec, r in drives:
        d = r.drive
        stops.add(d["stop"])
        space = ControlSpace(**spec.cell.space)
        world = _world_of(spec, registry)
        sim = DiffDrive(space, world)  # replay the stored controls from the world's start
        clear = []
        for k, s in enumerate(d["step_records"]):
            assert s["step"] == k
            assert s["pose"] == list(sim.start)
            assert s["control"] == space.values(np.array([s["plan"]]))[0].tolist()
            driven = sim.advance(np.array(s["control"]), 1)
            assert s["end_pose"] == list(sim.start)
            c = world.distance(driven.positions[0])
            hit = np.flatnonzero(c <= 0)
            upto = hit[0] if len(hit) else len(c) - 1
            assert s["collided"] == bool(len(hit))
            assert s["clearance"] == c[: upto + 1].min()
            assert s["progress"] == world.progress(driven.positions[0][upto])
            clear.append(s["clearance"])
        steps = d["step_records"]
        assert d["steps"] == len(steps) and d["cycles"] == sum(s["cycles"] for s in steps)
        assert r.cycles == d["cycles"] and d["min_clearance"] == min(clear)
        assert d["progress"] == steps[-1]["progress"]
        assert d["collisions"] == sum(s["collided"] for s in steps)
        assert d["reached"] == (d["stop"] == "end") == (steps[-1]["progress"] >= d["end"])
        assert (d["stop"] == "collision") == steps[-1]["collided"]
        assert not any(s["collided"] for s in steps[:-1])  # a collision ends the drive
    assert "collision" in stops  # 10 cycles per step on a thin corridor does collide


def test_a_drive_is_the_same_per_seed_and_on_serial_and_process_executors(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml", trials="2", cps="50")
    suite = load_suite(path, registry)
    items = [WorkItem(s, registry.trial_identity(s)) for s in suite.trial_specs()]
    config = WorkerConfig()

    def run(executor, workers):
        with executor:
            pairs = [p for b in executor.run(make_tasks(items, workers), config) for p in b]
        return {ident: _same(r.drive) for ident, r in pairs}

    serial = run(SerialExecutor(), 1)
    again = {i.identity: _same(run_drive(i.spec, registry).drive) for i in items}
    assert serial == again
    assert run(ProcessExecutor(2), 2) == serial
    # and the searchers' streams differ between trials and between cold and warm rrhc
    plans = {json.dumps([s["plan"] for s in d["step_records"]]) for d in serial.values()}
    assert len(plans) == len(serial)


def test_warm_start_shifts_the_plan_and_rrhc_starts_from_it():
    assert shifted_plan(np.array([1, 2, 3, 4]), 1).tolist() == [2, 3, 4, 4]
    assert shifted_plan(np.array([1, 2, 3, 4]), 2).tolist() == [3, 4, 4, 4]
    space = ControlSpace(ndim=4, ndiv=3, low=-2.1, high=2.1)
    warm = RandomRestartHillClimbing(space, np.random.default_rng(0), warm_start=True)
    warm.warm(np.array([2, 3, 4, 4]))
    assert warm.ask()[0].tolist() == [2, 3, 4, 4]
    cold = RandomRestartHillClimbing(space, np.random.default_rng(0))
    cold.warm(np.array([2, 3, 4, 4]))  # the paper's cold start ignores it
    first = cold.ask()[0].tolist()
    assert first == RandomRestartHillClimbing(space, np.random.default_rng(0)).ask()[0].tolist()


def test_warm_rrhc_regrets_less_than_cold_with_a_small_budget(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml", trials="3", cps="30", length="4.0")
    suite = load_suite(path, registry)
    regret: dict[str, list[float]] = {}
    for spec, r in _drives(suite, registry):
        regret.setdefault(spec.searcher.label, []).extend(
            s["regret"] for s in r.drive["step_records"]
        )
    # measured (seed 5): mean regret cold 0.285, warm 0.103
    assert np.mean(regret["rrhc[warm_start=True]"]) < 0.7 * np.mean(regret["rrhc"])


def test_drives_are_stored_exported_and_loaded_whole(tmp_path, registry, capsys):
    path = write_suite(tmp_path / "s.toml", trials="1", cps="20")
    db = tmp_path / "r.sqlite"
    assert main(serial_run(path, db, "--quiet")) == 0
    suite = load_suite(path, registry)
    fresh = {registry.trial_identity(s): run_drive(s, registry) for s in suite.trial_specs()}
    with ResultsStore.open(db, create=False) as store:
        stored = store.load()
        assert len(stored) == 3
        for t in stored:
            assert _same(t.result.drive) == _same(fresh[t.identity].drive)
            assert t.result.targets["end"].cycles == (
                t.result.drive["cycles"] if t.result.drive["reached"] else None
            )
    con = sqlite3.connect(db)
    n_steps = con.execute("SELECT COUNT(*) FROM drive_steps").fetchone()[0]
    con.close()
    assert n_steps == sum(r.drive["steps"] for r in fresh.values())
    from harness.report.text import format_table

    printed = format_table(list(fresh.values()))  # what `hillbench run` prints for drives
    assert "reached the end" in printed and "mean/n_config" not in printed
    for r in fresh.values():
        label = "rrhc[warm_start=True]" if r.searcher_options else r.searcher
        line = next(ln for ln in printed.splitlines() if f" {label} " in ln)
        assert f" {int(r.drive['reached'])}/1 " in line, line
    out = tmp_path / "e.jsonl"
    assert main(["export", "--db", str(db), "--format", "jsonl", "--file", str(out)]) == 0
    recs = [json.loads(x) for x in out.read_text().splitlines()]
    assert {r["identity"]: _same(r["drive"]) for r in recs} == {
        i: _same(json.loads(json.dumps(r.drive))) for i, r in fresh.items()
    }


SLOW_PLUGIN = '''
import time

from harness import hookimpl
from plugins.searchers.random_search import RandomSearch


class SlowRandom(RandomSearch):
    """Random search taking 20 ms an ask, so a closed-loop suite can be killed part-way."""

    def ask(self):
        time.sleep(0.02)
        return super().ask()


@hookimpl
def register_searchers(register):
    register("slow-random", SlowRandom)
'''


def test_a_killed_closed_loop_suite_resumes_to_exactly_the_expected_drives(tmp_path):
    (tmp_path / "hb_slow_cl.py").write_text(SLOW_PLUGIN)
    scen = write_suite(
        tmp_path / "s.toml",
        trials="6",
        cps="8",
        searchers='[{ name = "slow-random", batch = 4 }, "rrhc"]',
    )
    db = tmp_path / "r.sqlite"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    args = [
        sys.executable, "-m", "harness.cli", "--plugin", "hb_slow_cl", "run", str(scen),
        "--db", str(db), "--jobs", "2", "--record", "none", "--no-report",
    ]  # fmt: skip
    proc = subprocess.Popen(
        args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        wait_until(lambda: stored_trials(db) >= 3 or proc.poll() is not None, 600, "3 drives", 0.05)
        assert proc.poll() is None, "the suite finished before it could be killed"
        assert stored_trials(db) >= 3, "no 3 drives stored in 600 s: the run hangs"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    stored = stored_trials(db)
    assert 0 < stored < 12
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    m = re.search(r"(\d+) trials; (\d+) already stored .* (\d+) to run", done.stdout)
    assert m and m.groups() == ("12", str(stored), str(12 - stored)), done.stdout
    sys.path.insert(0, str(tmp_path))
    try:
        registry = load_registry(["hb_slow_cl"])
    finally:
        sys.path.remove(str(tmp_path))
    expected = {registry.trial_identity(s) for s in load_suite(scen, registry).trial_specs()}
    con = sqlite3.connect(db)
    rows = con.execute("SELECT identity, attempts, status FROM trials").fetchall()
    drives = {r[0] for r in con.execute("SELECT identity FROM drives")}
    step_ids = {r[0] for r in con.execute("SELECT DISTINCT identity FROM drive_steps")}
    con.close()
    assert {r[0] for r in rows} == expected == drives == step_ids
    assert all(r[1] == 1 and r[2] == "ok" for r in rows)


@pytest.mark.parametrize(
    "change, line, words",
    [
        ({"length": "1.2"}, 11, ["world 'perlin-corridor' has no end", "raise length"]),
        ({"cps": "0"}, 12, ["closed_loop.cycles_per_step: must be an integer >= 1"]),
    ],
)
def test_bad_closed_loop_input_names_file_line_and_fix(tmp_path, registry, change, line, words):
    path = write_suite(tmp_path / "s.toml", **change)
    with pytest.raises(ScenarioError) as err:
        load_suite(path, registry)
    text = str(err.value)
    assert text.startswith(f"{path}:{line}: ") and "\n" not in text, text
    for w in words:
        assert w in text


def test_a_simulator_without_a_start_pose_is_refused_with_its_line(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml")
    text = path.read_text().replace('simulator = "diff-drive"', 'simulator = "identity"')
    text = text.replace('heuristic = "path-clearance"', 'heuristic = "bowl-cosine"')
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_suite(path, registry)
    msg = str(err.value)
    assert msg.startswith(f"{path}:9: simulator: simulator 'identity' has no start pose"), msg
    assert "diff-drive" in msg and "\n" not in msg


def test_a_closed_loop_cell_takes_no_budget(tmp_path, registry):
    path = write_suite(tmp_path / "s.toml")
    path.write_text(path.read_text() + "budget = 100\n")
    with pytest.raises(ScenarioError, match=r"s.toml:\d+: budget: a closed_loop cell spends"):
        load_suite(path, registry)


def test_the_report_has_the_closed_loop_trade_off(tmp_path, registry):
    from scipy.stats import binomtest

    from harness.report.document import build_report

    path = write_suite(tmp_path / "s.toml", trials="3", cps="20", searchers='["rrhc", "random"]')
    text = path.read_text().replace(
        "closed_loop = { cycles_per_step = 20, max_steps = 40 }",
        "closed_loop = { cycles_per_step = 20, max_steps = 40 }\n"
        'sweep = { "closed_loop.cycles_per_step" = [2, 200] }',
    )
    path.write_text(text)
    db = tmp_path / "r.sqlite"
    assert main(serial_run(path, db, "--quiet")) == 0
    with ResultsStore.open(db, create=False) as store:
        drives = store.load()
        paths = build_report(store, tmp_path / "rep")
    md = paths.md.read_text()
    assert "## Closed loop: the robot drives the corridor" in md
    assert any(p.name.startswith("closed-loop-tradeoff-") for p in paths.images)
    for searcher in ("rrhc", "random"):
        for cps in (2, 200):
            ds = [
                t.result.drive
                for t in drives
                if t.searcher_label == searcher
                and t.result.drive["closed_loop"]["cycles_per_step"] == cps
            ]
            k = sum(d["reached"] for d in ds)
            ci = binomtest(k, len(ds)).proportion_ci(confidence_level=0.95, method="wilson")
            pct = [f"{100 * p:.3g}%" for p in (k / 3, ci.low, ci.high)]
            row = f"| drive | wide | coarse (ndiv=3) | {searcher} | {cps} | {k}/3 ({pct[0]}) "
            assert f"{row}[{pct[1]}, {pct[2]}] |" in md, row
    # drives are not mixed into the open-loop statistics table
    assert "| end |" not in md


def test_a_drive_recording_has_the_trajectory_by_step_and_candidates_by_cycle(tmp_path, registry):
    import warnings
    from collections import defaultdict

    import rerun as rr

    from harness.engine.trial import run_trial
    from harness.recording import RecordingPolicy, read_properties
    from harness.recording.drive import DriveRecorder

    path = write_suite(tmp_path / "s.toml", trials="1", cps="40", searchers='["rrhc"]')
    (spec,) = load_suite(path, registry).trial_specs()
    policy = RecordingPolicy("first", max_cycles=150, root=tmp_path / "recordings")
    recorder = policy.listener_for(spec, spec.identity())
    assert isinstance(recorder, DriveRecorder)
    result = run_trial(spec, registry, listener=recorder)
    assert recorder.error is None
    d = result.drive
    rrd = policy.path_for(spec)
    steps: dict[str, list[int]] = defaultdict(list)
    cycles: dict[str, list[int]] = defaultdict(list)
    costs: list[tuple[int, float]] = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        reader = rr.chunk.RrdReader(str(rrd))
    static = set()
    for chunk in reader.stream().to_chunks():
        entity = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            static.add(entity)
            continue
        batch = chunk.to_record_batch()
        cols = {
            n: batch.column(i).to_pylist()
            for i, n in enumerate(batch.schema.names)
            if n in ("step", "cycle", "Scalars:scalars")
        }
        steps[entity].extend(cols["step"])
        cycles[entity].extend(cols["cycle"])
        if entity == "cost/candidate":
            costs.extend(zip(cols["step"], (v[0] for v in cols["Scalars:scalars"]), strict=True))
    assert {"world/walls", "world/centreline", "world/finish"} <= static
    assert sorted(steps["drive/trajectory"]) == list(range(d["steps"]))  # grows every step
    assert len(steps["drive/plan"]) == d["steps"]
    # candidates on the cycle timeline, capped at max_cycles over the whole drive
    assert sorted(cycles["world/candidates"]) == list(range(1, 151))
    assert len(costs) == 150
    for k in range(150 // 40):  # every whole step recorded: its best is its cheapest candidate
        assert min(c for s, c in costs if s == k) == d["step_records"][k]["best_cost"]
    props = read_properties(rrd)["result"]
    assert props["steps"] == d["steps"] and props["stop"] == d["stop"]
    assert props["recorded_cycles"] == 150


def test_a_recorded_drive_draws_every_candidate_with_one_rollout_call_a_step(tmp_path, registry):
    """hooke-jeeves proposes a few candidates a batch: the recorder keeps a step's batches and
    simulates their paths in one call (each configuration once), drawing each candidate at
    its own cycle with its own cost, as the search saw them."""
    from harness.engine.trial import run_trial
    from harness.recording import RecordingPolicy
    from harness.recording.drive import DriveRecorder

    path = write_suite(tmp_path / "s.toml", trials="1", cps="60", searchers='["hooke-jeeves"]')
    (spec,) = load_suite(path, registry).trial_specs()
    policy = RecordingPolicy("first", max_cycles=0, root=tmp_path / "recordings")
    recorder = policy.listener_for(spec, spec.identity())
    seen, calls, sent = [], [], []
    batch, start = recorder.batch, DriveRecorder._start

    def spy_batch(cycle, configs, costs, rollout):
        seen.extend(zip(cycle + 1 + np.arange(len(configs)), np.asarray(costs), strict=True))
        batch(cycle, configs, costs, rollout)

    def spy_start(self, context):
        simulate = context["simulate"]
        start(self, {**context, "simulate": lambda b: calls.append(len(b)) or simulate(b)})
        send = self._rec.send_columns
        self._rec.send_columns = lambda e, i, c: sent.append((e, i)) or send(e, i, c)

    recorder.batch = spy_batch
    recorder._start = spy_start.__get__(recorder)
    result = run_trial(spec, registry, listener=recorder)
    assert recorder.error is None
    steps = result.drive["steps"]
    assert len(seen) > 3 * steps  # several batches a step
    assert 0 < len(calls) <= 2 * steps  # a step's candidates in one call, and its plan's
    drawn = [e for e, _ in sent if e == "cost/candidate"]
    assert len(drawn) <= steps
    cycles = [
        int(v)
        for e, idx in sent
        if e == "cost/candidate"
        for v in idx[0].as_arrow_array().to_pylist()
    ]
    assert cycles == [int(c) for c, _ in seen]  # every candidate once, at its own cycle


def test_a_recording_that_cannot_close_does_not_fail_the_drive(tmp_path, registry, monkeypatch):
    """The recorders share one close (recording.guard): a stream whose flush fails at the
    drive's end is kept as the recorder's error, and the drive's result stands."""
    from harness.engine.trial import run_trial
    from harness.recording import RecordingPolicy
    from harness.recording.drive import DriveRecorder

    path = write_suite(tmp_path / "s.toml", trials="1", cps="10", searchers='["random"]')
    (spec,) = load_suite(path, registry).trial_specs()
    policy = RecordingPolicy("first", max_cycles=50, root=tmp_path / "recordings")
    recorder = policy.listener_for(spec, spec.identity())
    assert isinstance(recorder, DriveRecorder)
    real_start = recorder._start

    def start_then_break_flush(context):
        real_start(context)

        def broken_flush(*args, **kwargs):
            raise OSError("disk full")

        monkeypatch.setattr(recorder._rec, "flush", broken_flush)

    monkeypatch.setattr(recorder, "_start", start_then_break_flush)
    result = run_trial(spec, registry, listener=recorder)
    assert result.error is None and result.drive is not None
    assert recorder.error == "OSError: disk full"
    assert recorder._rec is None


def test_the_docs_closed_loop_scenario_drives_a_meaningful_corridor(tmp_path, registry):
    """docs/results.md, "Writing a closed-loop scenario": the file loads as written, its
    finish lies 6.5 m out (not the default corridor's 0.7 m) and a drive goes past 0.7 m."""
    doc = (REPO / "docs" / "results.md").read_text()
    text = doc.split("### Writing a closed-loop scenario")[1].split("```toml\n")[1]
    scenario = tmp_path / "drive.toml"
    scenario.write_text(text.split("```")[0])
    suite = load_suite(scenario, registry, trials=1)
    spec = next(
        s
        for s in suite.trial_specs()
        if s.cell.closed_loop["cycles_per_step"] == 100 and s.searcher.options
    )  # warm-started rrhc, 100 cycles a step, corridor 0
    drive = run_drive(spec, registry).drive
    assert drive["end"] == pytest.approx(6.5)
    assert drive["stop"] == "end" and drive["steps"] >= 20 and drive["progress"] > 6.5
