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
