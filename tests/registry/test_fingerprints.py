"""Identity: results and tables are keyed by the code of the plugins a trial uses, nothing else."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import serial_run

from harness.cli import main
from harness.registry import fingerprints
from harness.registry.registry import load_registry
from harness.scenario import load_suite

PLUGIN = '''
import numpy as np

from harness import hookimpl

SCALE = 1.0


class Shifted:
    """A tabulated landscape: sum (x - 0.3)^2 * SCALE + 0.25, with no analytic minimum."""

    def __init__(self, space, rng, world):
        self.space = space

    def cost(self, rollout):
        x = np.asarray(rollout.controls)
        return SCALE * ((x - 0.3) ** 2).sum(axis=1) + 0.25


@hookimpl
def register_heuristics(register):
    register("fp-shifted", Shifted)
'''

UNRELATED = """
from harness import hookimpl
from plugins.searchers.random_search import RandomSearch


@hookimpl
def register_searchers(register):
    register("fp-unrelated", RandomSearch)
"""

SCENARIO = """
[suite]
name = "fp"
trials = 3
seed = 5

[[scenario]]
name = "shifted"
space = { ndim = 2, ndiv = 4, low = 0.0, high = 1.0 }
simulator = "identity"
heuristic = "fp-shifted"
targets = ["global"]
budget = 200
searchers = ["random", "rrhc"]
"""


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    (tmp_path / "fp_plugin.py").write_text(PLUGIN)
    (tmp_path / "fp_unrelated.py").write_text(UNRELATED)
    (tmp_path / "fp.toml").write_text(SCENARIO)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    for name in ("fp_plugin", "fp_unrelated"):  # each test imports its own copy
        monkeypatch.delitem(sys.modules, name, raising=False)
    yield tmp_path
    for name in ("fp_plugin", "fp_unrelated"):
        sys.modules.pop(name, None)


def _identities(plugins: list[str], path: Path) -> list[str]:
    registry = load_registry(plugins)
    return [registry.trial_identity(s) for s in load_suite(path, registry).trial_specs()]


def _stored(db: Path) -> dict[str, float]:
    con = sqlite3.connect(db)
    rows = con.execute("SELECT identity, best_cost FROM trials WHERE status = 'ok'").fetchall()
    con.close()
    return dict(rows)


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_editing_a_plugin_module_reruns_its_trials_and_rebuilds_its_table(plugin_dir, capsys):
    db = plugin_dir / "r.sqlite"
    args = ["--plugin", "fp_plugin", *serial_run(plugin_dir / "fp.toml", db)]
    assert main(args) == 0
    before = _stored(db)
    assert len(before) == 6
    capsys.readouterr()

    assert main(args) == 0  # unchanged: everything resumes
    assert "ran 0 trials" in capsys.readouterr().out
    assert _stored(db) == before

    _edit(plugin_dir / "fp_plugin.py", "+ 0.25", "+ 0.5")  # no version to bump: a module
    sys.modules.pop("fp_plugin", None)
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "ran 6 trials" in out, out
    new = sorted(v for k, v in _stored(db).items() if k not in before)
    # the same seeds meet the edited landscape: every best cost moves up by exactly 0.25
    assert new == pytest.approx(sorted(v + 0.25 for v in before.values()), abs=1e-12)
    minima = sorted(
        json.loads(p.read_text())["minimum"]
        for p in (plugin_dir / "cache" / "tables").glob("*.json")
    )
    grid_min = 2 * (5 / 16 - 0.3) ** 2  # the grid point nearest 0.3 is 5/16
    # one table per trial instance (3), built again for the edited code: not reused
    assert minima == pytest.approx([grid_min + 0.25] * 3 + [grid_min + 0.5] * 3)


def test_an_unrelated_plugin_changes_no_identity(plugin_dir):
    alone = _identities(["fp_plugin"], plugin_dir / "fp.toml")
    with_other = _identities(["fp_plugin", "fp_unrelated"], plugin_dir / "fp.toml")
    assert alone == with_other and len(set(alone)) == 6


def test_editing_a_plugin_changes_only_the_trials_that_use_it(plugin_dir):
    registry = load_registry(["fp_plugin"])
    before = {n: registry.fingerprint("searcher", n) for n in ("random", "rrhc")}
    heur = registry.fingerprint("heuristic", "fp-shifted")
    _edit(plugin_dir / "fp_plugin.py", "SCALE = 1.0", "SCALE = 2.0")
    sys.modules.pop("fp_plugin", None)
    registry = load_registry(["fp_plugin"])
    assert registry.fingerprint("heuristic", "fp-shifted") != heur
    assert {n: registry.fingerprint("searcher", n) for n in ("random", "rrhc")} == before


def test_a_module_the_plugin_imports_is_part_of_its_fingerprint(tmp_path, monkeypatch):
    (tmp_path / "fp_helper.py").write_text("OFFSET = 1.0\n")
    (tmp_path / "fp_user.py").write_text(
        PLUGIN.replace("import numpy as np", "import numpy as np\n\nimport fp_helper")
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = load_registry(["fp_user"])
    first = registry.fingerprint("heuristic", "fp-shifted")
    closure = fingerprints.source_closure(["fp_user"])
    assert set(closure) == {"fp_user", "fp_helper"}  # numpy and the harness are not in it
    (tmp_path / "fp_helper.py").write_text("OFFSET = 2.0\n")
    assert load_registry(["fp_user"]).fingerprint("heuristic", "fp-shifted") != first


def test_identities_are_the_same_in_another_process(plugin_dir):
    here = _identities(["fp_plugin"], plugin_dir / "fp.toml")
    code = (
        "import json, sys; sys.path.insert(0, '.');"
        "from harness.registry.registry import load_registry; from harness.scenario import load_suite;"
        "r = load_registry(['fp_plugin']);"
        "print(json.dumps([r.trial_identity(s) for s in load_suite('fp.toml', r).trial_specs()]))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=plugin_dir, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == here


def test_serial_and_process_runs_store_the_same_identities(plugin_dir):
    a, b = plugin_dir / "a.sqlite", plugin_dir / "b.sqlite"
    assert main(["--plugin", "fp_plugin", *serial_run(plugin_dir / "fp.toml", a)]) == 0
    proc = serial_run(plugin_dir / "fp.toml", b)
    proc[proc.index("serial")] = "process"
    assert main(["--plugin", "fp_plugin", *proc, "--jobs", "2"]) == 0
    assert _stored(a) == _stored(b) and len(_stored(a)) == 6


class _FakeDist:
    def __init__(self, base: Path, editable: bool | None) -> None:
        self.base, self.editable = base, editable
        self.metadata = {"Name": "fake-plugin"}
        self.version = "1.2.3"

    def read_text(self, name):
        if self.editable is None:
            return None
        return json.dumps({"url": "file:///x", "dir_info": {"editable": self.editable}})

    def locate_file(self, name):
        return self.base / name


def test_fixed_installs_use_their_version_editable_ones_their_source(tmp_path, monkeypatch):
    site = tmp_path / "lib" / "site-packages"
    site.mkdir(parents=True)
    (site / "fp_fixed.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(site))
    wheel = _FakeDist(site, None)
    assert fingerprints.code_fingerprint(["fp_fixed"], wheel) == "fake-plugin==1.2.3"
    editable = _FakeDist(site, True)
    assert fingerprints.code_fingerprint(["fp_fixed"], editable).startswith("src:")
    checkout = _FakeDist(tmp_path, None)  # an .egg-info beside the source
    assert fingerprints.code_fingerprint(["fp_fixed"], checkout).startswith("src:")


def test_the_harness_fingerprint_follows_its_result_code(tmp_path, monkeypatch):
    modules = fingerprints.result_modules()
    # the trial loop and what it imports; not the plugin loader, not the runner or the store
    assert {
        "harness.engine.trial",
        "harness.space",
        "harness.engine.tables",
        "harness.specs",
    } <= set(modules)
    assert not {"harness.registry.registry", "harness.suite.run", "harness.store.database"} & set(
        modules
    )
    copy = tmp_path / "space.py"
    copy.write_bytes(modules["harness.space"].read_bytes())
    real = fingerprints._module_file
    monkeypatch.setattr(fingerprints, "_HARNESS", None)
    first = fingerprints.harness_fingerprint()
    assert first.startswith("src:")  # the tests run on a development install
    monkeypatch.setattr(
        fingerprints, "_module_file", lambda m: copy if m == "harness.space" else real(m)
    )
    monkeypatch.setattr(fingerprints, "_HARNESS_DIR", copy.parent)  # the copy counts as harness
    monkeypatch.setattr(fingerprints, "result_modules", lambda: {**modules, "harness.space": copy})
    monkeypatch.setattr(fingerprints, "_HARNESS", None)
    assert fingerprints.harness_fingerprint() == first  # same bytes, other path: same
    copy.write_text(copy.read_text() + "\n# an edit\n")
    monkeypatch.setattr(fingerprints, "_HARNESS", None)
    assert fingerprints.harness_fingerprint() != first


@pytest.mark.parametrize("how", ["name", "path"])
def test_plugin_option_finds_a_module_in_the_current_folder_or_by_path(how, tmp_path):
    """The console script does not put the current folder on sys.path; --plugin looks there."""
    (tmp_path / "my_searchers.py").write_text(UNRELATED.replace("fp-unrelated", "my-random"))
    exe = Path(sys.executable).with_name("hillbench")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HILLBENCH_PLUGINS")}
    if how == "name":
        cmd, cwd = [str(exe), "--plugin", "my_searchers", "plugins"], tmp_path
    else:
        cmd, cwd = [str(exe), "--plugin", str(tmp_path / "my_searchers.py"), "plugins"], "/"
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "my-random" in out.stdout


def test_plugin_option_with_a_bad_path_is_one_line(tmp_path, capsys):
    assert main(["--plugin", str(tmp_path / "nope.py"), "plugins"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope.py" in err and "no such file" in err


def test_stale_cached_source_is_not_trusted_text(tmp_path):
    """A fingerprint hashes file contents only: equal files in two folders fingerprint alike."""
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "m.py").write_text(textwrap.dedent("X = 1\n"))
    ha = fingerprints.hash_sources({"m": tmp_path / "a" / "m.py"})
    hb = fingerprints.hash_sources({"m": tmp_path / "b" / "m.py"})
    assert ha == hb
