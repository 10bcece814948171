"""harness.engine.tables: table lookups equal direct evaluation; policy, keys and the caches."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle

import numpy as np
import pytest
from helpers import bowl, corridor, robot, space, suite, write

from harness.engine.tables import Table, TableError, Tables, cache_root
from harness.engine.trial import build_parts, run_trial
from harness.registry.registry import PluginError
from harness.scenario import ScenarioError, load_suite
from harness.suite.executors import run_one


def _bowl(evaluation: str) -> str:
    return suite("b", 1, None, bowl(ndim=3, f=3, budget=100, evaluation=f'"{evaluation}"',
                                    searchers='["random"]'))  # fmt: skip


def _specs(
    tmp_path,
    registry,
    *,
    ndiv=3,
    preset="wide",
    targets='["global"]',
    evaluation="auto",
    limit=2_000_000,
    text=None,
):
    if text is None:
        scen = robot(
            space=space(4, ndiv, -2.1, 2.1), world=corridor(preset, resolution=0.001),
            targets=targets, budget=3000, evaluation=f'"{evaluation}"', table_limit=str(limit),
            searchers='["rrhc", "random"]',
        )  # fmt: skip
        text = suite("t", 2, 7, scen)
    return load_suite(write(tmp_path, text, "s.toml"), registry).trial_specs()


def _table(tables, spec, registry):
    parts = build_parts(spec, registry, tables)
    return parts, parts.table


def test_table_lookups_equal_direct_evaluation_on_a_sample(tmp_path, registry):
    spec = _specs(tmp_path, registry, ndiv=4, preset="thin")[0]
    parts, table = _table(Tables(cache_dir=False), spec, registry)
    assert isinstance(table, Table) and table.fast_path
    direct = build_parts(spec, registry, None)  # a fresh world from the same seed
    idx = parts.space.sample(np.random.default_rng(0), 4000)
    looked, none = parts.evaluate(idx)
    costs, rollout = direct.evaluate(idx)
    assert none is None and rollout is not None
    np.testing.assert_array_equal(looked, costs)
    # the minimum and K agree with the costs themselves
    assert table.minimum == table.costs.min()
    assert table.count_at_most(table.minimum + 1e-9) == np.sum(table.costs <= table.minimum + 1e-9)


def test_chunked_fallback_equals_direct(tmp_path, registry):
    spec = _specs(tmp_path, registry, text=_bowl("table"))[0]
    tables = Tables(cache_dir=False, chunk=100)  # bowl-cosine has no tabulate(): chunks
    parts, table = _table(tables, spec, registry)
    assert not table.fast_path and len(table.costs) == 9**3
    every = parts.space.unflat(np.arange(9**3))
    np.testing.assert_array_equal(table.costs, parts.heuristic.cost(parts.simulate(every)))
    assert table.minimum == pytest.approx(parts.heuristic.global_minimum(), abs=1e-12)


def test_policy(tmp_path, registry):
    t = Tables(cache_dir=False)
    direct = _specs(tmp_path, registry, evaluation="direct", targets="[0.5]")[0]
    assert _table(t, direct, registry)[1] is None
    # validation refuses a table over the limit, at the evaluation line, with the fix
    with pytest.raises(ScenarioError, match=r"s\.toml:\d+: evaluation: n_config = 6561 exceeds "):
        _specs(tmp_path, registry, evaluation="table", limit=100)
    # a cell made in Python is not validated: the trial refuses it, naming the limit
    ok = _specs(tmp_path, registry, evaluation="table", limit=10**6)[0]
    over = dataclasses.replace(ok, cell=dataclasses.replace(ok.cell, table_limit=100))
    with pytest.raises(TableError, match="table_limit"):
        _table(t, over, registry)
    auto_over = _specs(tmp_path, registry, evaluation="auto", limit=100, targets="[0.5]")[0]
    assert _table(t, auto_over, registry)[1] is None
    # a heuristic that knows its minimum needs no table under "auto"
    bowl = _specs(tmp_path, registry, text=_bowl("auto"))[0]
    assert _table(t, bowl, registry)[1] is None
    # the failure reaches the trial as a failed result naming the limit, not a crash
    assert "table_limit" in run_one(over, registry, tables=t).error


def test_disk_cache_is_keyed_atomic_and_shared(tmp_path, registry, monkeypatch):
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))
    assert cache_root() == tmp_path / "cache" / "tables"
    specs = _specs(tmp_path, registry)
    first = Tables()
    _, a = _table(first, specs[0], registry)
    assert a.source == "computed"
    files = sorted(p.name for p in cache_root().iterdir())
    assert files == sorted([f"{a.key}.npy", f"{a.key}.json"])  # no temporary files left
    # a second process (a fresh object) reads it from disk
    _, b = _table(Tables(), specs[0], registry)
    assert b.source == "disk" and b.key == a.key
    np.testing.assert_array_equal(a.costs, b.costs)
    # the same object serves the other searcher of the same trial from memory
    same_trial = next(s for s in specs if s.trial == 0 and s.searcher.name == "random")
    _, c = _table(first, same_trial, registry)
    assert c.source == "memory" and c.key == a.key
    # another trial (another corridor) has another key
    other = next(s for s in specs if s.trial == 1)
    _, d = _table(first, other, registry)
    assert d.key != a.key and not np.array_equal(d.costs, a.costs)
    # a damaged file is recomputed, not trusted
    (cache_root() / f"{a.key}.npy").write_bytes(b"garbage")
    _, e = _table(Tables(), specs[0], registry)
    assert e.source == "computed"
    np.testing.assert_array_equal(e.costs, a.costs)


def test_a_tampered_cache_file_is_detected_and_rebuilt(tmp_path, registry, monkeypatch):
    """A file of the right shape with wrong values, checksum fixed up or not, is not used."""
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))
    spec = _specs(tmp_path, registry)[0]
    _, good = _table(Tables(), spec, registry)
    npy, meta_path = (cache_root() / f"{good.key}{ext}" for ext in (".npy", ".json"))
    fake = np.full_like(good.costs, 5.0)

    np.save(npy, fake)  # the values changed, the checksum not: the checksum catches it
    t = Tables()
    _, seen = _table(t, spec, registry)
    assert seen.source == "computed" and t.stats["rejected"] == 1
    np.testing.assert_array_equal(seen.costs, good.costs)

    np.save(npy, fake)  # values and checksum changed together: the spot check catches it
    meta = json.loads(meta_path.read_text())
    meta["sha256"] = hashlib.sha256(fake.tobytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))
    t = Tables()
    _, seen = _table(t, spec, registry)
    assert seen.source == "computed" and t.stats["rejected"] == 1
    assert seen.minimum == good.minimum != 5.0
    _, again = _table(Tables(), spec, registry)  # and the rebuilt file is trusted again
    assert again.source == "disk"


def test_a_failed_cache_write_does_not_fail_the_trial(tmp_path, registry, monkeypatch):
    spec = _specs(tmp_path, registry)[0]
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the cache folder should be")
    t = Tables(cache_dir=blocker / "tables")
    _, table = _table(t, spec, registry)
    assert table.source == "computed" and t.stats["write_failed"] == 1
    assert "cannot cache table" in t.last_write_error
    result = run_one(spec, registry, tables=t)
    assert result.error is None and result.targets["global"].value == table.minimum


def test_key_covers_options(tmp_path, registry):
    t = Tables(cache_dir=False)
    a = _specs(tmp_path, registry)[0]
    b = _specs(tmp_path, registry, preset="thin")[0]
    pa, pb = build_parts(a, registry), build_parts(b, registry)
    ka = t.key(a, pa.space, pa.world, pa.heuristic, pa.simulator)[0]
    kb = t.key(b, pb.space, pb.world, pb.heuristic, pb.simulator)[0]
    assert ka != kb
    code = registry.cell_code(a.cell)
    kc = t.key(a, pa.space, pa.world, pa.heuristic, pa.simulator, code)[0]
    edited = {**code, "heuristic": "src:edited"}
    ke = t.key(a, pa.space, pa.world, pa.heuristic, pa.simulator, edited)[0]
    assert len({ka, kc, ke}) == 3


def test_pickles_without_its_memory(tmp_path, registry):
    t = Tables(cache_dir=False)
    _table(t, _specs(tmp_path, registry)[0], registry)
    clone = pickle.loads(pickle.dumps(t))
    assert len(t._memory) == 1 and len(clone._memory) == 0


def test_a_wrong_fast_path_is_caught(tmp_path, registry):
    spec = _specs(tmp_path, registry)[0]
    parts = build_parts(spec, registry)
    wrong = parts.heuristic.tabulate(parts.space, parts.simulator) + 1e-3
    parts.heuristic.tabulate = lambda space, sim: wrong
    with pytest.raises(PluginError, match="disagrees"):
        Tables(cache_dir=False).table_for(
            spec, parts.space, parts.world, parts.heuristic, parts.simulator, parts.evaluate
        )


def test_trials_count_the_same_with_and_without_a_table(tmp_path, registry):
    """Lookups change no count: same cycles, trace and best cost as direct evaluation."""
    for spec in _specs(tmp_path, registry, targets="[0.3]")[:2]:
        direct = run_trial(spec, registry)
        tabled = run_trial(spec, registry, tables=Tables(cache_dir=False))
        assert direct.targets["0.3"].K is None and tabled.targets["0.3"].K >= 1
        assert direct.cycles == tabled.cycles
        assert direct.targets["0.3"].cycles == tabled.targets["0.3"].cycles
        assert direct.trace == tabled.trace and direct.best_cost == tabled.best_cost


def test_global_target_is_reached_exactly(tmp_path, registry):
    spec = _specs(tmp_path, registry)[0]
    result = run_trial(spec, registry, tables=Tables(cache_dir=False))
    t = result.targets["global"]
    assert t.K >= 1
    if t.cycles is not None:
        assert result.best_cost <= t.value + t.tol
