"""The cost estimate before a run (pilots) and the ETA during it (planned work left)."""

from __future__ import annotations

import io
import re
import time

import pytest
from helpers import bowl, stored_trials, suite, write

import harness.suite.estimate as estimate_module
from harness import Component
from harness.cli import main
from harness.engine.trial import run_trial
from harness.results import TrialResult
from harness.specs import CellSpec, Target, TrialSpec
from harness.suite.estimate import (
    EstimateCache,
    GroupEstimate,
    WorkModel,
    calibrate,
    group_of,
    load_note,
    summarize,
)
from harness.suite.progress import SuiteProgress


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    """Every test has its own estimate and table cache: nothing carries over."""
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))


def _cell(budget, ndim=2, ndiv=4, targets=(0.0,), f=6.0, scenario="sc"):
    return CellSpec(
        suite="s",
        scenario=scenario,
        cell={"heuristic.f": f},
        space={"ndim": ndim, "ndiv": ndiv},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": f}),
        world=None,
        targets=tuple(Target(t) for t in targets),
        budget=budget,
    )


def test_pilots_that_finish_measure_their_trials_exactly(registry):
    """A pilot that finishes ran its trial; with budget to spare, the group's next trials run
    too (pass 3: one run length is one draw), and the estimate is their mean."""
    cell = _cell(budget=10_000)
    specs = [TrialSpec(cell, Component(n), i, 3) for n in ("rrhc", "random") for i in range(5)]
    cal = calibrate(specs, registry)
    for name in ("rrhc", "random"):
        real = [
            run_trial(TrialSpec(cell, Component(name), i, 3), registry).cycles for i in range(5)
        ]
        est = cal.groups[("s", "sc", cell.label, name)]
        assert len(set(real)) > 1 and est.cycles == pytest.approx(sum(real) / 5)  # all five
        assert est.capped == 0.0 and est.seconds > 0 and est.source == "pilot"
    assert cal.piloted == 2 and cal.borrowed == 0


def test_one_off_costs_do_not_eat_the_pilots_budget(registry, monkeypatch):
    """numba's compiling (or loading) in the first pilot is a worker's one-off cost: it goes to
    the warm-up and leaves the pilots their budget (it had left a first run 1 group of 124)."""
    compiled = {"s": 0.0, "first": True}
    real = estimate_module.run_trial

    def compiles_first(*args, **kwargs):
        if compiled["first"]:  # 1.2 CPU seconds "compiling", more than the whole budget
            compiled["first"] = False
            t0 = time.process_time()
            while time.process_time() - t0 < 1.2:
                pass
            compiled["s"] += time.process_time() - t0
        return real(*args, **kwargs)

    monkeypatch.setattr(estimate_module, "run_trial", compiles_first)
    monkeypatch.setattr(estimate_module, "compiling_s", lambda: compiled["s"])
    cells = [_cell(budget=2000, f=f) for f in (2, 3, 4, 5, 6, 7)]
    specs = [TrialSpec(c, Component("rrhc"), i, 3) for c in cells for i in range(2)]
    cal = calibrate(specs, registry, budget_s=1.0)
    assert cal.piloted == 6 and cal.borrowed == 0
    assert cal.warmup_s >= 1.2  # counted where it belongs


def test_a_capped_pilot_is_extrapolated_and_says_so(registry):
    cell = _cell(budget=3_000_000_000, ndim=5, ndiv=6, targets=(-1.0,))  # unreachable
    spec = TrialSpec(cell, Component("random"), 0, 3)
    (est,) = calibrate([spec], registry, budget_s=0.5).groups.values()
    assert est.capped == 1.0 and est.cycles == 3_000_000_000
    line = summarize("s", [spec] * 4, {group_of(spec): est}, 1.0).line(2)
    assert re.match(r"s: 4 trials to run, ~1.2e\+10 cycles: ~.+ of trials on 2 idle workers", line)
    # no K to pace it by: put at its budget, which its trials reach at most, and said so
    assert est.at_budget == 1.0
    assert "100% of it at the budget, for pilots that fell short of their targets" in line
    assert "at most that" in line and "extrapolated" not in line
    # a reachable target: random search's n_config / K, here K = 1 of 65**3 = 274,625
    cell = _cell(budget=3_000_000, ndim=3, ndiv=6, targets=(0.0,))
    spec = TrialSpec(cell, Component("grid-refinement", {"batch": 1000}), 0, 3)
    (est,) = calibrate([spec], registry, budget_s=0.05).groups.values()
    if est.capped:  # (unless the grid found d within the pilots)
        assert est.cycles == 274_625 and est.at_budget == 0.0
        line = summarize("s", [spec] * 4, {group_of(spec): est}, 1.0).line(2)
        assert "100% of it extrapolated from pilots cut short (at random search's pace" in line
        assert "at the budget" not in line


def test_the_calibration_is_bounded_and_borrows_for_what_it_did_not_reach(registry):
    cells = [_cell(budget=20_000, f=f) for f in (2.0, 4.0, 6.0, 8.0)]
    specs = [TrialSpec(c, Component(n), 0, 3) for c in cells for n in ("rrhc", "random")]
    cal = calibrate(specs, registry, budget_s=0.0)  # no time at all: nothing piloted
    assert cal.piloted == 0 and cal.borrowed == 8
    est = summarize("s", specs, cal.groups, cal.seconds)
    assert "8 of 8 searcher-and-cell groups not piloted in the time allowed" in est.line(2)
    # a group not piloted borrows its cell's and its searcher's effects from the others
    known = {
        ("s", "sc", "a", "x"): GroupEstimate(10, 1.0, 0),
        ("s", "sc", "a", "y"): GroupEstimate(10, 10.0, 0),
        ("s", "sc", "b", "x"): GroupEstimate(10, 2.0, 0),
    }
    borrowed = estimate_module._borrow(("s", "sc", "b", "y"), known)
    assert borrowed.seconds == pytest.approx(20.0, rel=1e-3) and borrowed.source == "borrowed"


def _counting(monkeypatch, fail_after: int | None = None) -> list:
    """Count the pilot trials run; raise KeyboardInterrupt (a kill) after ``fail_after``."""
    calls: list = []
    real = run_trial  # the harness's, not an earlier wrapper

    def run(spec, registry, tables=None):
        if fail_after is not None and len(calls) >= fail_after:
            raise KeyboardInterrupt
        calls.append(spec)
        return real(spec, registry, tables=tables)

    monkeypatch.setattr(estimate_module, "run_trial", run)
    return calls


def test_a_cached_calibration_pilots_nothing_and_an_interrupted_one_keeps_its_groups(
    registry, monkeypatch, tmp_path
):
    cells = [_cell(budget=5_000, f=f) for f in (2.0, 4.0, 6.0)]
    specs = [TrialSpec(c, Component(n), i, 3) for c in cells for n in ("rrhc", "random")
             for i in range(3)]  # fmt: skip
    cache = EstimateCache(tmp_path / "est")
    calls = _counting(monkeypatch, fail_after=4)  # killed after 4 pilot trials
    with pytest.raises(KeyboardInterrupt):
        calibrate(specs, registry, cache=cache)
    kept = len(list((tmp_path / "est").glob("*.json")))
    assert kept >= 2  # the groups piloted before the kill are on disk
    calls = _counting(monkeypatch)
    first = calibrate(specs, registry, cache=cache)  # the rest only
    assert first.cached == kept and first.piloted == 6 - kept
    calls = _counting(monkeypatch)
    again = calibrate(specs, registry, cache=cache)  # the same plan: nothing to pilot
    assert calls == [] and again.cached == 6 and again.piloted == 0
    for key, est in first.groups.items():
        assert again.groups[key].seconds == est.seconds and again.groups[key].source == "cache"
    # other code or options are another identity: piloted afresh
    other = [TrialSpec(c, Component("rrhc", {"memory": True}), 0, 3) for c in cells]
    calls = _counting(monkeypatch)
    assert calibrate(other, registry, cache=cache).piloted == 3 and calls
    # a read-only cache (validate) reads but writes nothing
    ro = EstimateCache(tmp_path / "ro", write=False)
    calibrate(specs[:1], registry, cache=ro)
    assert not (tmp_path / "ro").exists()


def test_a_drive_cut_short_is_extrapolated_to_the_corridor_end():
    loop = {"cycles_per_step": 10, "execute_segments": 1, "max_steps": 40}
    cell = CellSpec(
        suite="s", scenario="d", cell={}, space={"ndim": 4, "ndiv": 3},
        simulator=Component("diff-drive"), heuristic=Component("path-clearance"),
        world=Component("perlin-corridor"), targets=(), budget=400, closed_loop=loop,
    )  # fmt: skip
    spec = TrialSpec(cell, Component("rrhc"), 0, 0)
    result = _result(spec, 1.0)
    result.drive = {"steps": 3, "progress": 0.9, "end": 6.0, "stop": "max_steps"}
    assert estimate_module._expected_steps(spec, result) == 20  # 0.3 m a step to 6 m
    result.drive["progress"] = 0.1  # slower than the step limit allows: the limit
    assert estimate_module._expected_steps(spec, result) == 40
    assert not estimate_module._finished_under(spec, result, 3)
    result.drive["stop"] = "collision"  # ended under the cap: measured exactly
    assert estimate_module._finished_under(spec, result, 3)


def _result(spec, wall):
    return TrialResult(
        "s", "sc", {}, spec.searcher.name, {}, spec.trial, 0, 1, 1, {}, {}, 0.0, 1, 1, wall
    )


def test_the_work_left_follows_the_finished_trials_not_their_count():
    cell = _cell(100)
    cheap = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(10)]
    dear = [TrialSpec(cell, Component("random"), i, 0) for i in range(10)]
    prior = {
        group_of(cheap[0]): GroupEstimate(1, 1.0, 0),
        group_of(dear[0]): GroupEstimate(1, 100.0, 0),
    }
    now = [0.0]
    work = WorkModel(cheap + dear, prior, workers=2, clock=lambda: now[0])
    assert work.seconds_left() == pytest.approx((10 * 1.0 + 10 * 100.0) / 2)  # both busy
    for spec in cheap:  # half the trials done, 1% of the work: the time left barely moves
        now[0] += 0.5
        work.finished(spec, _result(spec, 1.0))
    assert work.seconds_left() == pytest.approx(10 * 100.0 / 2)
    work.finished(dear[0], _result(dear[0], 50.0))  # measured: half the prior
    scale = 1.0  # the median of the groups' wall over estimate (1, 0.5) and two pseudo-1s
    w = estimate_module.PRIOR_WEIGHT
    per = (50.0 + w * 100.0 * scale) / (1 + w)  # one measured, held towards the estimate
    assert work.seconds_left() == pytest.approx(9 * per / 2)
    for spec in dear[1:5]:  # more measured: the mean takes over
        work.finished(spec, _result(spec, 50.0))
    assert work.per_trial(group_of(dear[0])) == pytest.approx(50.0, rel=0.15)
    for spec in dear[5:]:  # one left: one worker can work on it
        work.finished(spec, _result(spec, 50.0))
    work.left[group_of(dear[0])] = 1
    assert work.seconds_left() == pytest.approx(work.per_trial(group_of(dear[0])))


def test_the_time_a_trial_costs_outside_its_own_wall_time_is_counted():
    """Thousands of millisecond trials are paced by shipping and storing each, not by their
    wall times: what the workers' time went to besides the trials is counted per trial."""
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(200)]
    prior = {group_of(specs[0]): GroupEstimate(1, 0.001, 0)}
    now = [0.0]
    work = WorkModel(specs, prior, workers=2, clock=lambda: now[0])
    for spec in specs[:100]:  # 1 ms inside each trial, 10 ms of two workers' time apart
        now[0] += 0.005
        work.finished(spec, _result(spec, 0.001))
    assert work.overhead() == pytest.approx(0.009)
    assert work.seconds_left() == pytest.approx(100 * 0.010 / 2)  # not 100 x 1 ms / 2
    for spec in specs[100:150]:  # the machine got faster: the recent trials decide
        now[0] += 0.001
        work.finished(spec, _result(spec, 0.001))
    assert work.overhead() == pytest.approx(0.001)


def test_groups_not_yet_measured_are_scaled_as_the_measured_ones_came_out():
    """The median over the measured groups of their wall time over their estimate, taken with
    SCALE_PRIOR_GROUPS pseudo-groups at 1: one group alone does not scale them all."""
    cell = _cell(100)
    names = ("rrhc", "random", "grid-refinement", "hooke-jeeves")
    specs = {n: [TrialSpec(cell, Component(n), i, 0) for i in range(4)] for n in names}
    prior = {group_of(s[0]): GroupEstimate(1, 1.0, 0) for s in specs.values()}
    prior[group_of(specs["hooke-jeeves"][0])] = GroupEstimate(1, 5.0, 0)
    now = [0.0]
    work = WorkModel([s for ss in specs.values() for s in ss], prior, 1, clock=lambda: now[0])
    for spec in specs["rrhc"]:  # its first trials built a corridor: 100x the estimate
        work.finished(spec, _result(spec, 100.0))
    assert estimate_module.SCALE_PRIOR_GROUPS == 2 and work.scale() == pytest.approx(1.0)
    for spec in specs["random"] + specs["grid-refinement"]:  # a busy machine: 3x
        work.finished(spec, _result(spec, 3.0))
    now[0] = 424.0
    assert work.scale() == pytest.approx(3.0)  # the median of 100, 3, 3, 1, 1
    assert work.seconds_left() == pytest.approx(4 * 5.0 * 3.0)  # not 4 x 5 s


def test_progress_shows_the_work_model_eta_on_the_run_clock():
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(3)]
    out = io.StringIO()

    p = SuiteProgress("plain", stream=out, plain_every=0, t0=time.monotonic() - 100)
    p.add_suite("s", 3, 0, {"c": ("c", 3, 0)})
    prior = {group_of(specs[0]): GroupEstimate(1, 300.0, 0)}
    p.set_work(WorkModel(specs, prior, workers=1, clock=lambda: 600.0 if p.work else 0.0))
    p.finished(specs[0], _result(specs[0], 600.0))
    p.advance("s", "c")
    last = out.getvalue().splitlines()[-1]
    # 2 trials x (600 s + half a pseudo-trial of the 300 s estimate) / 1.5, 1 worker: one
    # group alone does not scale its own estimate (SCALE_PRIOR_GROUPS)
    assert last.endswith("ETA 17 min")
    assert "elapsed 1m40s" in last  # counted from the clock's zero (the process's start)


def test_load_note_says_how_busy_the_machine_is(monkeypatch):
    monkeypatch.setattr(estimate_module.os, "getloadavg", lambda: (0.1, 0.1, 0.1))
    monkeypatch.setattr(estimate_module.os, "sched_getaffinity", lambda pid: {0, 1})
    assert load_note(2) == ""
    monkeypatch.setattr(estimate_module.os, "getloadavg", lambda: (6.0, 5.0, 4.0))
    note = load_note(2)
    assert "load average 6.0 on 2 cores" in note and "assumes idle workers" in note
    assert "~4.0x as long" in note  # 6 others + 2 workers on 2 cores


def _scenario(tmp_path, searchers='["rrhc"]', name="est"):
    scen = bowl("b", low=None, high=None, f=None, budget=1000, searchers=searchers)
    return write(tmp_path, suite(name, 2, None, scen), "s.toml")


def test_validate_says_what_it_does_then_prints_the_estimate(tmp_path, capsys):
    scenario = _scenario(tmp_path)
    assert main(["validate", str(scenario), "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert "estimate: calibrating 1 searcher-and-cell group here (at most ~8 s of pilots" in out
    assert re.search(
        r"estimate: est: 2 trials to run, ~\d.*cycles: ~\d+ s of trials on 2 idle workers "
        r"\+ ~\d+ s worker start-up \+ ~\d+ s report = ~\d+ s from now",
        out,
    )
    assert main(["validate", str(scenario), "--no-estimate"]) == 0
    assert "estimate" not in capsys.readouterr().out
    assert not (tmp_path / "cache").exists()  # validating writes nothing


def test_validate_names_a_plugin_that_fails_its_pilot(tmp_path, capsys):
    plugin = tmp_path / "broken_searcher.py"
    plugin.write_text(
        "from harness import BaseSearcher, hookimpl\n\n"
        "class Broken(BaseSearcher):\n"
        "    def __init__(self, space, rng):\n"
        "        raise ImportError('needs the extra: pip install broken')\n\n"
        "@hookimpl\ndef register_searchers(register):\n    register('broken', Broken)\n"
    )
    scenario = _scenario(tmp_path, searchers='["rrhc", "broken"]')
    assert main(["--plugin", str(plugin), "validate", str(scenario)]) == 1
    out = capsys.readouterr().out
    assert "ok: suite 'est'" in out
    assert re.search(r"estimate: warning: searcher 'broken' in b .*pip install broken", out)


def test_run_prints_the_estimate_before_the_first_trial_and_one_clock(tmp_path, capsys):
    scenario, db = _scenario(tmp_path), tmp_path / "r.sqlite"
    args = ["run", str(scenario), "--db", str(db), "--executor", "serial", "--record", "none"]
    assert main([*args, "--no-report"]) == 0
    out = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(out) if line.startswith("hillbench "))
    assert out[header + 1].startswith("estimate: calibrating 1 searcher-and-cell group here")
    assert re.match(
        r"estimate: est: 2 trials to run, ~\d.*cycles: ~\d+ s of trials on 1 idle worker \+ "
        r"~\d+ s worker start-up = ~\d+ s from now",  # --no-report: no report in it
        out[header + 2],
    )
    closing = next(line for line in out if line.startswith("ran "))
    m = re.match(
        r"ran 2 trials \(0 failed; 0 resumed from the store\) in ([\d.]+) s: ([\d.]+) s "
        r"start-up and calibration, ([\d.]+) s of trials, ([\d.]+) s report$",
        closing,
    )
    assert m, closing
    total, *parts = map(float, m.groups())
    assert sum(parts) == pytest.approx(total, abs=0.15)  # one clock: the parts add up
    # the same plan again (a resume after more trials): the calibration is cached
    db.unlink()
    assert main([*args, "--no-report"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert not any("calibrating" in line for line in out)
    assert any(line.startswith("estimate: est: 2 trials to run") for line in out)
    db.unlink()
    assert main([*args, "--no-report", "--no-estimate"]) == 0
    assert not any(line.startswith("estimate:") for line in capsys.readouterr().out.splitlines())


WINDOW_S = 5.0


def test_a_run_killed_every_few_seconds_still_fills_its_store(tmp_path):
    """Issue 22's resume under repeated interruption: each `hillbench run` is SIGKILLed
    ``WINDOW_S`` seconds into its calibration (or, when there is none, into its trials). The estimate
    cache keeps what each calibration measured, so later runs pilot less, then nothing, and
    reach their trials; without it every run dies calibrating and the store stays empty."""
    import os
    import signal
    import subprocess
    import sys
    import threading

    fs = ", ".join(str(1 + k / 10) for k in range(100))
    kill = bowl(
        "b", ndim=3, ndiv=5, low=None, high=None, f=None, targets="[-1.0]", budget="20_000",
        searchers='["random", "rrhc"]', sweep=f'{{ "heuristic.f" = [{fs}] }}',
    )  # fmt: skip
    # 200 groups of one short trial each: piloting them all takes longer than a window
    scenario = write(tmp_path, suite("kill", 1, 1, kill), "kill.toml")
    db = tmp_path / "r.sqlite"
    env = {**os.environ, "HILLBENCH_CACHE": str(tmp_path / "cache")}
    argv = [sys.executable, "-m", "harness.cli", "run", str(scenario), "--db", str(db),
            "--executor", "serial", "--record", "none", "--no-report"]  # fmt: skip
    attempts = 0
    while stored_trials(db) < 200 and attempts < 40:  # a few when idle, 25+ at load 12
        attempts += 1
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, env=env)  # fmt: skip
        timer = None
        for line in proc.stdout:
            if timer is None and (line.startswith("estimate:") or line.startswith("kill: ")):
                timer = threading.Timer(WINDOW_S, lambda p=proc: p.send_signal(signal.SIGKILL))
                timer.start()
        proc.wait()
        if timer is not None:
            timer.cancel()
        time.sleep(0.1)
    assert stored_trials(db) == 200, f"{stored_trials(db)} of 200 stored after {attempts} kills"


def test_a_climber_cut_short_follows_its_own_pace_not_random_searchs():
    """rrhc finished on small cells and was cut short on a big one: its cycles come from a
    power law in n_config / K fitted to its finished cells, not from random search's pace."""
    from harness.results import TargetResult

    def pilot(n_config, cycles, finished, cell):
        spec = TrialSpec(_cell(10**12, f=cell), Component("rrhc"), 0, 0)
        reached = cycles if finished else None
        r = _result(spec, 1.0)
        r.n_config, r.cycles = n_config, cycles
        r.targets = {"0": TargetResult("0", 0.0, 1e-9, reached, 1)}
        p = estimate_module._Pilot(r, cycles, finished, 1.0, 0.0, 0.01, 1e-6)
        return group_of(spec), spec, p

    rows = [pilot(1e4, 1e3, True, 1.0), pilot(1e6, 1e4, True, 2.0), pilot(1e8, 2e5, False, 3.0)]
    groups = {k: spec for k, spec, _ in rows}
    final = {k: p for k, _, p in rows}
    (key, est), = estimate_module._own_pace(groups, final).items()  # fmt: skip
    assert key == rows[2][0]
    assert est.cycles == 2e5  # the fit says 1e5 (10x per 100x), but the pilot already ran 2e5
    rows[2] = pilot(1e10, 2e5, False, 3.0)
    final = {k: p for k, _, p in rows}
    groups = {k: spec for k, spec, _ in rows}
    (_, est), = estimate_module._own_pace(groups, final).items()  # fmt: skip
    assert est.cycles == pytest.approx(1e6, rel=1e-6)  # not 1e10, random search's pace
    assert est.seconds == pytest.approx(0.01 + 1e-6 * 1e6)


def test_the_eta_follows_the_workers_through_the_tasks():
    """Three tasks of 10 s on two workers end in 20 s, not in 30 / 2: a task runs on one
    worker (a closed-loop run's task is one corridor's drives, a few dozen trials)."""
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(6)]
    prior = {group_of(specs[0]): GroupEstimate(1, 5.0, 0)}
    now = [0.0]
    work = WorkModel(specs, prior, workers=2, clock=lambda: now[0])
    assert work.seconds_left() == pytest.approx(6 * 5.0 / 2)  # the tasks not known: work / 2
    work.plan_tasks([specs[0:2], specs[2:4], specs[4:6]])
    assert work.seconds_left() == pytest.approx(20.0)
    now[0] = 5.0
    work.finished(specs[0], _result(specs[0], 5.0))  # task 0 under way, 5 s left of it
    assert work.seconds_left() == pytest.approx(15.0)  # task 2 waits for task 0's worker
    for spec in specs[1:4]:
        work.finished(spec, _result(spec, 5.0))
    assert work.seconds_left() == pytest.approx(10.0)  # one task left, one worker


def test_a_tasks_overhead_is_told_apart_from_a_trials():
    """Heavy trials travel one to a task, light ones 64 to a task: the cost of handing out a
    task must not be charged to each of a later task's 64 trials."""
    two = estimate_module._two_costs
    rows = [(0.020 * k + 0.005 * n, k, n) for k, n in [(1, 1), (1, 64), (2, 65), (0, 30)]]
    assert two(rows) == pytest.approx((0.020, 0.005))
    assert two([(0.025, 1, 1), (0.05, 2, 2)]) == pytest.approx((0.025, 0.0))  # all the tasks'
    assert two([(0.05, 0, 10), (0.1, 0, 20)]) == pytest.approx((0.0, 0.005))  # all the trials'
    assert two([(-1.0, 1, 5), (-2.0, 2, 7)]) == (0.0, 0.0)  # never negative


def _drive_cell(scenario="d", preset="wide"):
    loop = {"cycles_per_step": 10, "execute_segments": 1, "max_steps": 40}
    return CellSpec(
        suite="s", scenario=scenario, cell={}, space={"ndim": 4, "ndiv": 3},
        simulator=Component("diff-drive"), heuristic=Component("path-clearance"),
        world=Component("perlin-corridor", {"preset": preset}), targets=(), budget=400,
        closed_loop=loop,
    )  # fmt: skip


def test_a_drive_that_may_collide_is_expected_to_end_sooner():
    """With a hazard h of ending early at each step, a drive alive after 3 steps with 17 to
    go is expected to drive 3 + (1 - (1 - h)^17) / h steps; the hazard comes from its cell's
    pilots (every searcher's), held towards its scenario's."""
    spec = TrialSpec(_drive_cell(), Component("rrhc"), 0, 0)
    result = _result(spec, 1.0)
    result.drive = {"steps": 3, "progress": 0.9, "end": 6.0, "stop": "max_steps"}
    expected = estimate_module._expected_steps
    assert expected(spec, result, 0.0) == 20
    assert expected(spec, result, 0.2) == pytest.approx(3 + (1 - 0.8**17) / 0.2)
    assert expected(spec, result, 1.0) == pytest.approx(4.0)  # the next step ends it
    specs = {
        (name, cell.scenario): TrialSpec(cell, Component(name), 0, 0)
        for cell in (_drive_cell("wide"), _drive_cell("thin", "thin"))
        for name in ("rrhc", "random")
    }
    groups = {group_of(s): s for s in specs.values()}

    def pilot(steps, stop):
        r = _result(specs["rrhc", "wide"], 1.0)
        r.drive = {"steps": steps, "progress": steps * 3 / 10, "end": 6.0, "stop": stop}
        return estimate_module._Pilot(r, 3, stop != "max_steps", 1.0, 0.0, 0.0, 0.1)

    final = {
        group_of(specs["rrhc", "wide"]): pilot(3, "max_steps"),
        group_of(specs["random", "wide"]): pilot(3, "max_steps"),
        group_of(specs["rrhc", "thin"]): pilot(3, "max_steps"),
        group_of(specs["random", "thin"]): pilot(2, "collision"),
    }
    out = estimate_module._survival(groups, final)
    assert set(out) == {group_of(specs["rrhc", "wide"]), group_of(specs["random", "wide"]),
                        group_of(specs["rrhc", "thin"])}  # fmt: skip
    wide, thin = (out[group_of(specs["rrhc", c])].seconds / 0.1 for c in ("wide", "thin"))
    # the cell's ends over its steps, held towards the scenario's by 6 steps (here the
    # cell is all of its scenario): no early end in 6 steps; one in 5
    h = (0 + 6 * (0 + 0.5) / 6) / (6 + 6)
    assert wide == pytest.approx(3 + (1 - (1 - h) ** 17) / h)
    h = (1 + 6 * (1 + 0.5) / 5) / (5 + 6)
    assert thin == pytest.approx(3 + (1 - (1 - h) ** 17) / h)
    assert thin < wide < 20


def test_a_drive_world_is_built_once_per_world_not_per_trial():
    """A corridor's build (its distance field) is paid once per world a run drives on: the
    drives of a trial index share it."""
    cells = [_drive_cell("a"), _drive_cell("b")]  # two scenarios, one corridor each seed
    specs = [TrialSpec(c, Component("rrhc"), i, 0) for c in cells for i in range(3)]
    est = {group_of(s): GroupEstimate(10, 0.5, 0, world_s=2.0) for s in specs}
    total = summarize("s", specs, est, 1.0).seconds
    assert total == pytest.approx(6 * 0.5 + 3 * 2.0)  # 3 world seeds, not 6 drives
    est[group_of(specs[0])] = GroupEstimate(10, 0.5, 0)  # its pilot found the world built
    assert summarize("s", specs, est, 1.0).seconds == pytest.approx(total)
    thin = [TrialSpec(_drive_cell("c", "thin"), Component("rrhc"), 0, 0)]
    est[group_of(thin[0])] = GroupEstimate(10, 0.5, 0)  # not built by any pilot: a guess
    assert summarize("s", specs + thin, est, 1.0).seconds == pytest.approx(total + 2.5)


class _Records:
    """A recording policy: trial 0 of every group, per-cycle data for 100 cycles at most."""

    max_cycles = 100

    def records(self, spec):
        return spec.trial == 0


def test_recording_costs_are_estimated_and_recorded_trials_are_a_group_of_their_own():
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(10)]
    ahead = {group_of(specs[0]): GroupEstimate(1000, 0.01, 0, ahead=True)}
    plain = summarize("s", specs, ahead, 1.0).seconds
    extra = estimate_module.record_seconds(specs[0], ahead[group_of(specs[0])], 100)
    assert extra == pytest.approx(
        estimate_module.RECORD_FIXED_S
        + estimate_module.RECORD_CYCLE_S * 100  # the cap
        + estimate_module.STEPPED_CYCLE_S * 1000  # stepped, not computed ahead
    )
    assert summarize("s", specs, ahead, 1.0, _Records()).seconds == pytest.approx(plain + extra)
    exact = {group_of(specs[0]): GroupEstimate(1000, 0.01, 0, exact=True)}
    assert summarize("s", specs, exact, 1.0, _Records()).seconds == pytest.approx(plain)
    # during the run, the recorded first trial (10x the others) does not make the rest dear
    now = [0.0]
    work = WorkModel(specs, ahead, workers=1, clock=lambda: now[0], recording=_Records())
    now[0] = 0.1
    work.finished(specs[0], _result(specs[0], 0.1))
    assert work.seconds_left() == pytest.approx(9 * 0.01)
    work = WorkModel(specs, ahead, workers=1, clock=lambda: now[0])  # nothing recorded
    work.finished(specs[0], _result(specs[0], 0.1))
    assert work.seconds_left() > 3 * 9 * 0.01


def test_a_drives_costlier_first_step_is_its_worlds_not_every_trials(monkeypatch):
    """A pilot on a world built before: its first step beyond a step's cost is the world's
    lazy parts (paid once per world), not a fixed cost of each of its group's drives."""
    spec = TrialSpec(_drive_cell(), Component("rrhc"), 0, 0)
    steps = [0.08, 0.01, 0.01]  # the first step reaches the world's lazy parts

    def fake_drive(*args, **kwargs):
        t0 = time.process_time()
        while time.process_time() - t0 < sum(steps):
            pass
        result = _result(spec, sum(steps))
        records = [{"wall_s": 0.0, "table_s": t} for t in steps]
        result.drive = {"steps": 3, "stop": "max_steps", "step_records": records}
        return result

    monkeypatch.setattr(estimate_module, "run_trial", fake_drive)
    p = estimate_module._pilot(spec, None, None, 3)
    assert p.per_unit == pytest.approx(0.01, rel=0.3)
    assert p.world == pytest.approx(0.07, rel=0.3)  # the lazy parts: the world's
    assert p.fixed < 0.02  # not 0.07 on each of the group's trials


def test_plugins_warm_up_once_not_once_per_scenario():
    a, b = _cell(100, scenario="a"), _cell(100, scenario="b")
    key = estimate_module._warm_key
    assert key(TrialSpec(a, Component("rrhc"), 0, 0)) == key(
        TrialSpec(b, Component("random"), 0, 0)
    )
    assert key(TrialSpec(a, Component("rrhc"), 0, 0)) != key(
        TrialSpec(_drive_cell(), Component("rrhc"), 0, 0)
    )


def test_the_overhead_window_reaches_back_to_enough_tasks():
    """Heavy trials one to a task at the start: the last quarter of the trials may hold two
    tasks; the per-task cost is then fitted over at least OVERHEAD_TASKS of them."""
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(400)]
    prior = {group_of(specs[0]): GroupEstimate(1, 0.001, 0)}
    now = [0.0]
    work = WorkModel(specs, prior, workers=1, clock=lambda: now[0])
    work.plan_tasks([specs[i : i + 1] for i in range(60)] + [specs[60:400]])
    for spec in specs[:60]:  # 60 tasks of one trial: 1 ms inside, 20 ms a task outside
        now[0] += 0.021
        work.finished(spec, _result(spec, 0.001))
    for spec in specs[60:200]:  # then one task of 340: 1 ms inside, 1 ms a trial outside
        now[0] += 0.002
        work.finished(spec, _result(spec, 0.001))
    per_task, per_trial = work.overheads()
    assert per_task == pytest.approx(0.019, rel=0.1) and per_trial == pytest.approx(0.001, rel=0.1)


def test_a_trial_still_running_is_work_not_overhead():
    """One worker inside a 5-s trial while the other finishes 1-ms trials back to back with
    no time between them: nothing is overhead. The seconds in flight had been counted as the
    workers' time outside trials and charged to the light ones (85 ms a trial at one point
    of a paper-systematic run, and its ETA read 513 s for 77 s left)."""
    heavy = [TrialSpec(_cell(100), Component("rrhc"), i, 0) for i in range(4)]
    light = [TrialSpec(_cell(100, scenario="b"), Component("rrhc"), i, 0) for i in range(900)]
    prior = {
        group_of(heavy[0]): GroupEstimate(1, 5.0, 0),
        group_of(light[0]): GroupEstimate(1, 0.001, 0),
    }
    now = [0.0]
    work = WorkModel([*heavy, *light], prior, workers=2, clock=lambda: now[0])
    work.plan_tasks([heavy[:2], light[:300], light[300:600], light[600:], heavy[2:]])
    for spec in light:  # worker 2's three tasks, 0 to 0.9 s, while worker 1 is in heavy[0]
        now[0] += 0.001
        work.finished(spec, _result(spec, 0.001))
        assert work.overheads()[1] < 1e-4
    now[0] = 5.0  # heavy[0] ends; worker 2 has been on heavy[2] since 0.9 s
    work.finished(heavy[0], _result(heavy[0], 5.0))
    per_task, per_trial = work.overheads()
    assert per_trial < 1e-4 and per_task < 0.01


def test_numbas_compiling_in_a_pilot_is_the_workers_warm_up_not_the_trials(registry, monkeypatch):
    """A pilot that compiles (or loads compiled code) would price every trial of its group
    at that one-off cost: it is left out of the pilot, and counted once in the warm-up."""
    compiled = [0.0]
    real = estimate_module.run_trial

    def compiling_trial(*args, **kwargs):
        t0 = time.process_time()
        while time.process_time() - t0 < 0.3:  # as if numba compiled for 0.3 s of CPU
            pass
        compiled[0] += time.process_time() - t0
        return real(*args, **kwargs)

    monkeypatch.setattr(estimate_module, "compiling_s", lambda: compiled[0])
    monkeypatch.setattr(estimate_module, "run_trial", compiling_trial)
    cell = _cell(budget=10_000)
    specs = [TrialSpec(cell, Component("rrhc"), i, 3) for i in range(2)]
    cal = calibrate(specs, registry, budget_s=2.0)
    est = cal.groups[("s", "sc", cell.label, "rrhc")]
    assert est.seconds < 0.1  # not 0.3 s
    assert cal.warmup_s >= 0.3 * 2  # the warm-up pilot and the pilot
