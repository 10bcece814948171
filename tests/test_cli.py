"""The ``hillbench`` command as a shell sees it: pipes, exit statuses, one-line errors."""

from __future__ import annotations

import pytest
from helpers import into_closed_pipe

from harness.errors import PIPE_CLOSED


@pytest.mark.parametrize("args", [("plugins",), ("recordings", "RECS")], ids=["plugins", "recs"])
def test_a_reader_that_leaves_early_ends_the_command_quietly(args, tmp_path):
    recs = tmp_path / "recs"
    recs.mkdir()
    (recs / "a.rrd").write_bytes(b"not a recording")  # listed as damaged: one row to print
    args = tuple(str(recs) if a == "RECS" else a for a in args)
    done = into_closed_pipe(*args)
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.stderr == ""
    assert done.returncode == PIPE_CLOSED


def test_a_broken_pipe_that_is_not_stdout_is_not_swallowed(monkeypatch, capsys):
    """Only a closed reader of stdout ends quietly; a worker's pipe breaking is a failure."""
    from harness import cli
    from harness.commands import plugins

    def worker_pipe_broke(args):
        raise BrokenPipeError("a worker's pipe")

    monkeypatch.setattr(plugins, "run", worker_pipe_broke)
    with pytest.raises(BrokenPipeError, match="a worker's pipe"):
        cli.main(["plugins"])


def _empty_store(path):
    from harness.store.database import ResultsStore

    ResultsStore.open(path).close()  # what a run leaves when it stored nothing


def _planned_not_run(path):
    """A run stopped before its first trial: a plan in the store, no trials."""
    from helpers import bowl, suite

    from harness.registry.registry import load_registry
    from harness.scenario import load_suite
    from harness.suite.run import run_suite

    scen = path.parent / "s.toml"
    scen.write_text(suite("s", 2, 1, bowl("b", f=2, budget=100)))
    registry = load_registry()

    def ctrl_c(plan, ex):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_suite(load_suite(scen, registry), registry, path, executor="serial", on_start=ctrl_c)


def _not_a_store(path):
    path.write_text("my notes\n")


def _zero_bytes(path):
    path.write_bytes(b"")  # `touch results.sqlite`


def _sqlite_without_tables(path):
    import sqlite3

    sqlite3.connect(path).execute("PRAGMA user_version = 1").connection.close()


@pytest.mark.parametrize("command", ["report", "export"])
@pytest.mark.parametrize(
    ("make", "says"),
    [
        (_empty_store, "no trials to {command}; run `hillbench run --db {db}` first"),
        (_planned_not_run, "no trials to {command}; run `hillbench run --db {db}` first"),
        (_not_a_store, "not a SQLite database"),
        (_zero_bytes, "an empty file, not a results database yet; run `hillbench run --db"),
        (_sqlite_without_tables, "an empty file, not a results database yet"),
        (None, "no results database here"),
    ],
    ids=["empty-store", "planned-only", "text-file", "zero-bytes", "bare-sqlite", "missing"],
)
def test_report_and_export_of_nothing_say_so_in_one_line(tmp_path, capsys, command, make, says):
    from harness.cli import main

    db = tmp_path / "results.sqlite"
    if make is not None:
        make(db)
    before = db.read_bytes() if db.exists() else None
    code = main([command, "--db", str(db), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"hillbench: error: {db}: "), err
    assert says.format(command=command, db=db) in err, err
    assert not (tmp_path / "out").exists()  # nothing written
    if before is not None and make not in (_empty_store, _planned_not_run):
        assert db.read_bytes() == before  # left as it was


# ------------------------------------------------------------------ flag mistakes: one line


@pytest.mark.parametrize(
    "argv, says",
    [
        (["run", "--jobs", "0"], "hillbench run: error: argument --jobs: must be an integer >= 1"),
        (
            ["validate", "--jobs", "0", "scenarios/quick.toml"],
            "hillbench validate: error: argument --jobs: must be an integer >= 1, got 0",
        ),
        (["run", "--bogus"], "hillbench: error: unrecognized arguments: --bogus"),
    ],
)
def test_a_bad_flag_is_one_line_without_the_usage(argv, says, capsys):
    from harness.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(says), err


def test_serial_with_more_than_one_job_is_refused(capsys):
    from harness.cli import main

    assert main(["run", "--executor", "serial", "--jobs", "2", "scenarios/quick.toml"]) == 2
    err = capsys.readouterr().err
    assert "--jobs 2 with --executor serial" in err and "--executor process" in err


def test_plugins_only_filters_the_listing_and_refuses_unknown_names(capsys):
    from harness.cli import main

    assert main(["plugins", "--only", "rrhc"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert len(rows) == 2 and rows[1].split()[:2] == ["searcher", "rrhc"], rows
    assert main(["plugins", "--only", "nosuch"]) == 2
    assert "--only names no plugin nosuch" in capsys.readouterr().err


def test_a_missing_plugin_file_says_it_does_not_exist(tmp_path, capsys):
    from harness.cli import main

    assert main(["--plugin", str(tmp_path / "plug" / "nosuch.py"), "plugins"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hillbench: error: cannot load plugin") and "no such file" in err, err
    assert "not a .py file" not in err


def test_an_unknown_searcher_suggests_the_nearest_name_and_plugin():
    from harness import load_registry
    from harness.registry.registry import PluginError

    with pytest.raises(PluginError) as err:
        load_registry().get("searcher", "rrch")
    text = str(err.value)
    assert text.startswith("unknown searcher 'rrch'; available: ")
    assert "did you mean 'rrhc'?" in text and "--plugin MODULE" in text


def test_a_plugin_error_is_labelled_as_an_error(capsys):
    """PluginError once overwrote the label hillbench prints with its plugin kind:
    ``hillbench: None: cannot load plugin ...``."""
    from harness import cli
    from harness.errors import BAD_INPUT

    assert cli.main(["--plugin", "no_such_mod", "plugins"]) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("hillbench: error: cannot load plugin 'no_such_mod'"), err


def test_no_recordings_is_bad_input_not_a_failed_trial(tmp_path, capsys):
    from harness import cli
    from harness.errors import BAD_INPUT

    assert cli.main(["recordings", str(tmp_path)]) == BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"hillbench: error: --root {tmp_path}/: no recordings there;"), err
