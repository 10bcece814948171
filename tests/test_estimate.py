"""The cost estimate before a run (pilots) and the ETA during it (planned work left)."""

from __future__ import annotations

import io
import re

import pytest

from harness import Component, load_registry
from harness.cli import main
from harness.estimate import GroupEstimate, WorkModel, calibrate, group_of, summarize
from harness.progress import SuiteProgress
from harness.results import TrialResult
from harness.specs import CellSpec, Target, TrialSpec
from harness.trial import run_trial


@pytest.fixture(scope="module")
def registry():
    return load_registry()


def _cell(budget, ndim=2, ndiv=4, targets=(0.0,)):
    return CellSpec(
        suite="s",
        scenario="sc",
        cell={},
        space={"ndim": ndim, "ndiv": ndiv},
        simulator=Component("identity"),
        heuristic=Component("bowl-cosine", {"f": 6.0}),
        world=None,
        targets=tuple(Target(t) for t in targets),
        budget=budget,
    )


def test_pilots_that_finish_measure_their_trials_exactly(registry):
    cell = _cell(budget=10_000)
    specs = [TrialSpec(cell, Component(n), i, 3) for n in ("rrhc", "random") for i in range(5)]
    estimates = calibrate(specs, registry, pilots=3, group_seconds=60.0)
    for name in ("rrhc", "random"):
        real = [
            run_trial(TrialSpec(cell, Component(name), i, 3), registry).cycles for i in range(3)
        ]
        est = estimates[("s", "sc", cell.label, name)]
        assert est.cycles == pytest.approx(sum(real) / 3)  # the same three trials
        assert est.capped == 0.0 and est.seconds > 0


def test_a_capped_pilot_is_extrapolated_and_says_so(registry):
    cell = _cell(budget=3_000_000, ndim=5, ndiv=6, targets=(-1.0,))  # unreachable
    spec = TrialSpec(cell, Component("random"), 0, 3)
    (est,) = calibrate([spec], registry, pilot_cycles=20_000).values()
    assert est.capped == 1.0 and est.cycles == 3_000_000
    line = summarize("s", [spec] * 4, {group_of(spec): est}, 1.0).line(2)
    assert re.match(
        r"s: 4 trials to run, ~1.2e\+07 cycles, ~.+ on 2 idle workers \(calibrated", line
    )
    assert "100% of it extrapolated from pilots cut short, at random search's pace" in line
    # a reachable target: random search's n_config / K, here K = 1 of 65**3 = 274,625
    cell = _cell(budget=3_000_000, ndim=3, ndiv=6, targets=(0.0,))
    spec = TrialSpec(cell, Component("grid-refinement", {"batch": 1000}), 0, 3)
    (est,) = calibrate([spec], registry, pilot_cycles=1000).values()
    if est.capped:  # (unless the grid found d within the pilots)
        assert est.cycles == 274_625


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
        work.finished(spec, _result(spec, 1.0))
    now[0] = 10.0  # 10 s of trials in 10 s: one worker's worth of throughput seen
    assert work.seconds_left() == pytest.approx(10 * 100.0)
    work.finished(dear[0], _result(dear[0], 50.0))  # measured: half the prior
    now[0] = 30.0  # 60 s of trials in 30 s: both workers busy
    assert work.seconds_left() == pytest.approx(9 * 50.0 / 2)


def test_progress_shows_the_work_model_eta():
    cell = _cell(100)
    specs = [TrialSpec(cell, Component("rrhc"), i, 0) for i in range(3)]
    out = io.StringIO()
    p = SuiteProgress("plain", stream=out, plain_every=0)
    p.add_suite("s", 3, 0, {"c": ("c", 3, 0)})
    prior = {group_of(specs[0]): GroupEstimate(1, 300.0, 0)}
    p.set_work(WorkModel(specs, prior, workers=1, clock=lambda: 600.0 if p.work else 0.0))
    p.finished(specs[0], _result(specs[0], 600.0))
    p.advance("s", "c")
    assert out.getvalue().splitlines()[-1].endswith("ETA 20 min")  # 2 trials x 600 s, 1 worker


def _scenario(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        '[suite]\nname = "est"\ntrials = 2\n\n[[scenario]]\nname = "b"\n'
        'space = { ndim = 2, ndiv = 3 }\nsimulator = "identity"\n'
        'heuristic = "bowl-cosine"\ntargets = [0.0]\nbudget = 1000\nsearchers = ["rrhc"]\n'
    )
    return scenario


def test_validate_prints_the_estimate(tmp_path, capsys):
    scenario = _scenario(tmp_path)
    assert main(["validate", str(scenario), "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"estimate: est: 2 trials to run, ~\d.*cycles, ~\d+ s on 2 idle workers", out)
    assert main(["validate", str(scenario), "--no-estimate"]) == 0
    assert "estimate" not in capsys.readouterr().out


def test_run_prints_the_estimate_before_the_first_trial(tmp_path, capsys):
    scenario, db = _scenario(tmp_path), tmp_path / "r.sqlite"
    args = ["run", str(scenario), "--db", str(db), "--executor", "serial", "--record", "none"]
    assert main([*args, "--no-report"]) == 0
    out = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(out) if line.startswith("hillbench "))
    assert re.match(
        r"estimate: est: 2 trials to run, ~\d.*cycles, ~\d+ s on 1 idle worker \(", out[header + 1]
    )
    db.unlink()
    assert main([*args, "--no-report", "--no-estimate"]) == 0
    assert not any(line.startswith("estimate:") for line in capsys.readouterr().out.splitlines())
