"""A report whose inputs have not changed is not redrawn (a no-op resume costs no report); any
change to what it shows redraws it."""

from __future__ import annotations

from helpers import bowl, suite, write

from harness.cli import main


def _run(scen, out, *extra):
    return main(["run", str(scen), "--out", str(out), "--executor", "serial", "--record", "none",
                 "--no-estimate", "--quiet", *extra])  # fmt: skip


def test_a_no_op_resume_keeps_the_report_and_a_change_redraws_it(tmp_path):
    scen = write(tmp_path, suite("cache", 2, 1, bowl(budget=200, searchers='["rrhc"]')))
    out = tmp_path / "res"
    assert _run(scen, out) == 0
    html = out / "report.html"
    first = html.stat().st_mtime_ns
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert _run(scen, out) == 0  # everything resumed: nothing it shows changed
    assert html.stat().st_mtime_ns == first
    assert sorted(p.name for p in (out / "figures").iterdir()) == figures
    assert main(["report", "--db", str(out / "results.sqlite")]) == 0  # nor does `report`
    assert html.stat().st_mtime_ns == first
    assert _run(scen, out, "--trials", "3") == 0  # a new trial: redrawn
    assert html.stat().st_mtime_ns != first
    (out / "figures" / figures[0]).unlink()  # a figure gone: redrawn
    second = html.stat().st_mtime_ns
    assert main(["report", "--db", str(out / "results.sqlite")]) == 0
    assert html.stat().st_mtime_ns != second and (out / "figures" / figures[0]).exists()


def test_only_this_reports_recordings_redraw_it_and_it_says_what_changed(tmp_path, capsys):
    """The key counts the recordings the report may link (its suites', by absolute path): a
    recording of another suite in the same folder keeps it; one of its own redraws it, and
    the report says which part of its key changed."""
    scen = write(tmp_path, suite("cache", 2, 1, bowl(budget=200, searchers='["rrhc"]')))
    out = tmp_path / "res"
    recs = tmp_path / "recs"
    assert _run(scen, out, "--record", "none") == 0
    db = str(out / "results.sqlite")
    assert main(["report", "--db", db]) == 0  # the stamp from `run`'s report holds
    assert "(unchanged" in capsys.readouterr().out
    html = out / "report.html"
    first = html.stat().st_mtime_ns
    other = recs / "another-suite" / "bowl" / "default" / "rrhc"
    other.mkdir(parents=True)
    (other / "trial-0.rrd").write_bytes(b"x")
    from harness.report.document import build_report
    from harness.store.database import ResultsStore

    with ResultsStore.open(db, create=False) as store:
        kept = build_report(store, out, recordings=[recs])
        assert kept.redrawn == "" and html.stat().st_mtime_ns == first
        mine = recs / "cache" / "bowl" / "default" / "rrhc"
        mine.mkdir(parents=True)
        (mine / "trial-0.rrd").write_bytes(b"x")
        drawn = build_report(store, out, recordings=[recs])
    assert drawn.redrawn == "recordings" and html.stat().st_mtime_ns != first
    assert "trial-0" in (out / "report.md").read_text()  # and it links it
