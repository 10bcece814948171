"""Executors: the same trials give the same numbers in-process, in a pool and on Dask."""

from __future__ import annotations

import re

import pytest
from helpers import NDIM_2_3, THREE, bowl, suite, write

from harness.cli import main
from harness.scenario import load_suite
from harness.store.database import ResultsStore
from harness.suite import executors
from harness.suite.estimate import group_of
from harness.suite.executors import (
    ProcessExecutor,
    SerialExecutor,
    WorkerConfig,
    WorkItem,
    make_tasks,
    run_task,
)

SUITE = suite(
    "ex",
    4,
    3,
    bowl(ndiv=4, f=4, targets="[0.0, 0.05]", budget=3000, searchers=THREE, sweep=NDIM_2_3),
    bowl("budget", targets='["global"]', budget=200, stop='"budget"'),
)

EXTRA_PLUGIN = '''
from harness import hookimpl
from plugins.searchers.random_search import RandomSearch


class ExtraRandom(RandomSearch):
    """Random search under another name, only known where this module is imported."""


@hookimpl
def register_searchers(register):
    register("extra-random", ExtraRandom)
'''


@pytest.fixture
def suite_file(tmp_path):
    path = tmp_path / "ex.toml"
    path.write_text(SUITE)
    return path


def _items(suite, registry):
    return [WorkItem(s, registry.trial_identity(s)) for s in suite.trial_specs()]


def _numbers(results):
    """Everything a trial measured except its wall time."""
    out = {}
    for ident, r in results:
        out[ident] = (
            r.cycles,
            r.distinct,
            r.best_cost,
            r.error,
            tuple(r.trace),
            tuple((k, t.cycles, t.K) for k, t in r.targets.items()),
        )
    return out


def _run_all(executor, tasks, config):
    with executor:
        return [pair for batch in executor.run(tasks, config) for pair in batch]


def test_make_tasks_keeps_each_cell_and_trial_together(suite_file, registry):
    suite = load_suite(suite_file, registry)
    items = _items(suite, registry)
    tasks = make_tasks(items, workers=2)
    flat = [i for t in tasks for i in t.items]
    assert sorted(i.identity for i in flat) == sorted(i.identity for i in items)  # each once
    home = {}
    for t in tasks:
        for i in t.items:
            key = (id(i.spec.cell), i.spec.trial)
            assert home.setdefault(key, t.index) == t.index  # a group never splits
    # every group's first unit first, on its own (the ETA measures every group early) ...
    groups, seen, probes = {group_of(i.spec) for i in items}, set(), 0
    while seen != groups:
        new = {group_of(i.spec) for i in tasks[probes].items}
        assert not new <= seen and len({i.spec.trial for i in tasks[probes].items}) == 1
        seen |= new
        probes += 1
    assert probes < len(groups) and 1 < len(tasks) - probes <= 2 * 8 + 1
    # ... then tier by tier (heaviest first), each packed trial index by trial index (every
    # group's trials spread over its stretch, for the ETA), in that order: not largest first
    heaviest = max(t.cost for t in tasks)
    tiers = [executors._tier(t.cost, heaviest) for t in tasks[probes:]]
    assert tiers == sorted(tiers)
    bulk = [
        t for t in tasks[probes:] if len({(id(i.spec.cell), i.spec.trial) for i in t.items}) > 1
    ]
    packed = [i.spec.trial for t in sorted(bulk, key=lambda t: t.index) for i in t.items]
    assert packed == sorted(packed) and len(set(packed)) >= 2
    assert len(make_tasks(items, workers=1, max_items=3)) >= len(items) // 3
    # light units travel trial index by trial index (within their tier: the 200-cycle
    # scenario's are more than 10x lighter than ndim 3's): a task holds several cells' trial k
    light = make_tasks(items, workers=2, per_worker=1, max_items=6)[probes:]
    for scenario in {i.spec.cell.scenario for i in items}:
        order = [
            i.spec.trial
            for t in sorted(light, key=lambda t: t.index)
            for i in t.items
            if i.spec.cell.scenario == scenario
        ]
        assert order == sorted(order)
    assert any(len({i.spec.cell.label for i in t.items}) > 1 for t in light)


def test_make_tasks_splits_heavy_trials_that_share_nothing(suite_file, registry):
    suite = load_suite(suite_file, registry)
    items = _items(suite, registry)
    tasks = make_tasks(items, workers=2, shares_table=lambda spec: False)
    assert sorted(i.identity for t in tasks for i in t.items) == sorted(i.identity for i in items)
    heavy = max(tasks, key=lambda t: t.cost)
    assert len(heavy.items) == 1  # a trial worth more than a task's share travels alone
    assert any(len(t.items) >= 3 for t in tasks)  # light ones in bulk


def test_make_tasks_runs_the_heavy_groups_first_by_their_expected_seconds(suite_file, registry):
    """Given each trial's expected seconds, the tasks after the probes run the groups within
    10x of the heaviest first (trial index by trial index), then the lighter ones: the ETA
    measures the groups that hold the time early."""
    suite = load_suite(suite_file, registry)
    items = _items(suite, registry)
    # ndim 2: the lighter cell by its cycles (289 configurations against a budget of 3,000), here the heavy one
    heavy = {group_of(i.spec) for i in items if i.spec.cell.label == "space.ndim=2"}
    seconds = {k: (1.0 if k in heavy else 0.01) for k in map(group_of, (i.spec for i in items))}
    tasks = make_tasks(items, workers=2, cost=lambda spec: seconds[group_of(spec)])
    assert sorted(i.identity for t in tasks for i in t.items) == sorted(i.identity for i in items)
    seen, probes = set(), 0
    while seen != set(seconds):
        seen |= {group_of(i.spec) for i in tasks[probes].items}
        probes += 1
    order = [group_of(i.spec) in heavy for t in tasks[probes:] for i in t.items]
    assert True in order and False in order
    assert order == sorted(order, reverse=True)  # every heavy trial before every light one
    trials = [i.spec.trial for t in tasks[probes:] for i in t.items if group_of(i.spec) in heavy]
    assert trials == sorted(trials)  # spread within its tier: trial index by trial index
    # within a tier, trial index by trial index whatever the cost: a group 1.7x lighter is
    # not kept waiting for the heavier one's last trial
    close = {k: (1.0 if k in heavy else 0.6) for k in seconds}
    same = make_tasks(items, workers=2, cost=lambda spec: close[group_of(spec)])[probes:]
    order = [i.spec.trial for t in same for i in t.items if i.spec.cell.scenario == "bowl"]
    assert order == sorted(order) and len(set(order)) > 1
    # packed: a heavy unit below a task's share travels with heavy ones, not with the light
    # ones of its trial index (one task may straddle the tiers' boundary)
    packed = make_tasks(items, workers=2, per_worker=1, cost=lambda spec: seconds[group_of(spec)])
    mixed = [t for t in packed if len({group_of(i.spec) in heavy for i in t.items}) > 1]
    assert len(mixed) <= 1 and any(len(t.items) > 3 for t in packed)
    # the same groups by estimated cycles (no seconds, or a trial the seconds do not know)
    # are not ordered so: the cost was read
    for cost in (None, lambda spec: None if spec.trial == 2 else seconds[group_of(spec)]):
        plain = make_tasks(items, workers=2, cost=cost)[probes:]
        order = [group_of(i.spec) in heavy for t in plain for i in t.items]
        assert order != sorted(order, reverse=True)


def test_serial_process_and_dask_give_identical_trials(suite_file, registry):
    suite = load_suite(suite_file, registry)
    items = _items(suite, registry)
    config = WorkerConfig()
    serial = _numbers(_run_all(SerialExecutor(), make_tasks(items, 1), config))
    assert len(serial) == len(items)
    pool = _numbers(_run_all(ProcessExecutor(2), make_tasks(items, 2), config))
    assert pool == serial
    pytest.importorskip("distributed")
    from harness.suite.executors import DaskExecutor

    dask = _numbers(_run_all(DaskExecutor("local", 2), make_tasks(items, 2, per_worker=3), config))
    assert dask == serial


def test_worker_loads_the_registry_once(monkeypatch, suite_file, registry):
    calls = []
    real = executors.load_registry
    monkeypatch.setattr(executors, "load_registry", lambda mods: calls.append(mods) or real(mods))
    monkeypatch.setattr(executors, "_REGISTRIES", {})
    suite = load_suite(suite_file, registry)
    tasks = make_tasks(_items(suite, registry), 2)
    for t in tasks:
        run_task(t, WorkerConfig())
    assert calls == [()]


def test_worker_with_other_code_fails_those_trials(suite_file, registry):
    """A trial planned under other code (another version, an edited plugin) is not run here."""
    suite = load_suite(suite_file, registry)
    specs = suite.trial_specs()[:2]
    other = {**registry.trial_code(specs[0]), "searcher": "src:elsewhere"}
    items = (
        WorkItem(specs[0], specs[0].identity(other)),
        WorkItem(specs[1], registry.trial_identity(specs[1])),
    )
    (bad, bad_r), (good, good_r) = run_task(executors.Task(0, items), WorkerConfig())
    assert bad == items[0].identity and good == items[1].identity
    assert "other code for this trial" in bad_r.error and "same plugins" in bad_r.error
    assert good_r.error is None


@pytest.mark.parametrize("how", ["--plugin", "HILLBENCH_PLUGINS"])
def test_process_workers_see_the_drivers_plugins(how, tmp_path, monkeypatch, capsys):
    (tmp_path / "hb_extra_plugin.py").write_text(EXTRA_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    extra = bowl(f=None, budget=500, searchers='["extra-random", "random"]')
    scen = write(tmp_path, suite("extra", 3, None, extra), "extra.toml")
    pre = []
    if how == "--plugin":
        pre = ["--plugin", "hb_extra_plugin"]
    else:
        monkeypatch.setenv("HILLBENCH_PLUGINS", "hb_extra_plugin")
    db = tmp_path / "r.sqlite"
    code = main(
        [
            *pre,
            "run",
            str(scen),
            "--executor",
            "process",
            "--jobs",
            "2",
            "--db",
            str(db),
            "--record",
            "none",
            "--no-report",
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    with ResultsStore.open(db, create=False) as store:
        trials = store.load()
    assert len(trials) == 6 and all(t.ok for t in trials)
    # same searcher stream name aside, extra-random is random search: same instances, own seeds
    assert {t.result.searcher for t in trials} == {"extra-random", "random"}


def test_plain_progress_lines_when_not_on_a_terminal():
    import io

    from harness.suite.progress import SuiteProgress

    out = io.StringIO()  # not a terminal: plain lines, never a redrawn bar
    p = SuiteProgress("auto", stream=out, plain_every=3600)
    assert p.mode == "plain"
    p.add_suite("quick", 4, 1, {"a": ("bowl ndim=2", 2, 1), "b": ("bowl ndim=3", 2, 0)})
    p.advance("quick", "a")
    p.advance("quick", "b")
    p.tick()  # within plain_every: silent
    p.advance("quick", "b")
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "quick: 4 trials, 1 already stored, 3 to run"
    assert lines[1] == "quick: cell bowl ndim=2 done (2 trials)"
    assert lines[2] == "quick: cell bowl ndim=3 done (2 trials)"
    assert re.match(r"quick: 4/4 trials \(100%\), [\d.]+ trials/s, elapsed \d+s, done$", lines[3])
    assert len(lines) == 4
    quiet = io.StringIO()
    q = SuiteProgress("quiet", stream=quiet)
    q.add_suite("quick", 1, 0, {"a": ("x", 1, 0)})
    q.advance("quick", "a")
    assert quiet.getvalue() == ""
