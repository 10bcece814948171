"""Text from a scenario file or a plugin reaches terminals and the report as text: control
characters refused at validation, Markdown and rich markup escaped, long messages clipped."""

from __future__ import annotations

import io
import sqlite3
import textwrap

from helpers import bowl, scenario, serial_run, space, suite, write

from harness.cli import main
from harness.store.database import ResultsStore
from harness.suite.progress import SuiteProgress
from harness.usertext import clip, md_escape


def _file(tmp_path, name: str, searchers: str = '["rrhc"]', **more: str):
    """A one-trial suite of Eq. 1 named ``name`` (TOML string escapes work)."""
    scen = bowl(name, low=None, high=None, f=None, budget=100, **more, searchers=searchers)
    return write(tmp_path, suite("names", 1, None, scen))


def test_names_with_control_characters_are_refused_at_validation(tmp_path, capsys):
    for name in ["a\\nb", "x\\u001b]8;;http://evil\\u0007click", "r\\u202eevil"]:
        assert main(["validate", "--no-estimate", str(_file(tmp_path, name))]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "holds control characters" in err[0] and ":6: name:" in err[0]


def test_a_description_may_have_lines(tmp_path, capsys):
    path = _file(tmp_path, "ok", description='"""two\nlines"""')
    assert main(["validate", "--no-estimate", str(path)]) == 0


def test_names_reach_report_md_as_text(tmp_path, capsys):
    path = _file(tmp_path, "<script>alert(1)</script> [x](http://evil) # h")
    db = tmp_path / "r.sqlite"
    assert main([*serial_run(path, db), "--no-estimate", "--quiet"]) == 0
    assert main(["report", "--db", str(db), "--out", str(tmp_path / "rep")]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "<script>" not in md and "&lt;script&gt;" in md
    assert "[x](http" not in md  # no link the file's author chose
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "<script>alert" not in html


def test_markdown_escape_keeps_text_on_one_line():
    assert md_escape("a\n# b") == "a\\n# b"
    assert md_escape("[t](u)") == "[t\\](u)"


def test_rich_markup_in_a_name_is_shown_as_text():
    from rich.text import Text

    p = SuiteProgress("rich", stream=io.StringIO())
    try:
        p.add_suite("[link=http://evil]s[/link]", 1, 0, {"k": ("[bold red]c[/]", 1, 0)})
        shown = [Text.from_markup(t.description) for t in p._rich.tasks]
    finally:
        p.close()
    assert "[link=http://evil]s[/link]" in shown[0].plain  # the name, not a link named "s"
    assert not any("link" in str(span.style) for t in shown for span in t.spans)


def test_a_huge_plugin_message_is_clipped_when_stored_and_shown(tmp_path, monkeypatch, capsys):
    (tmp_path / "hb_loud.py").write_text(
        textwrap.dedent("""
        from harness import hookimpl
        from plugins.searchers.random_search import RandomSearch

        class Loud(RandomSearch):
            def ask(self):
                raise RuntimeError("x" * 20_000_000)

        @hookimpl
        def register_searchers(register):
            register("loud", Loud)
        """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _file(tmp_path, "b", '["loud"]')
    db = tmp_path / "r.sqlite"
    assert main(["--plugin", "hb_loud", *serial_run(path, db), "--no-estimate", "--quiet"]) == 1
    out, err = capsys.readouterr()
    assert len(out) + len(err) < 20_000
    con = sqlite3.connect(db)
    (stored,) = con.execute("SELECT error FROM trials").fetchone()
    con.close()
    assert 4000 < len(stored) < 5000 and "more characters" in stored


def test_clip_says_how_much_it_cut():
    assert clip("abc", 5) == "abc"
    assert clip("abcdefgh", 3) == "abc… (5 more characters)"


def test_sys_exit_at_plugin_import_is_one_error(tmp_path, monkeypatch, capsys):
    (tmp_path / "hb_exits.py").write_text("import sys\nsys.exit(7)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["--plugin", "hb_exits", "plugins"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot load plugin" in err[0] and "SystemExit(7)" in err[0], err


def test_a_nan_minimum_or_a_negative_count_fails_the_trial(tmp_path, monkeypatch):
    (tmp_path / "hb_liar.py").write_text(
        textwrap.dedent("""
        from harness import hookimpl
        from plugins.heuristics.bowl_cosine import BowlCosine

        class NanMin(BowlCosine):
            def global_minimum(self):
                return float("nan")

        class NegCount(BowlCosine):
            def count_at_most(self, threshold):
                return -5

        @hookimpl
        def register_heuristics(register):
            register("nan-min", NanMin)
            register("neg-count", NegCount)
        """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    for heuristic, target, said in [
        ("nan-min", '"global"', "global_minimum() returned nan"),
        ("neg-count", "0.0", "returned -5; it must be a whole number"),
    ]:
        scen = scenario(
            heuristic, space=space(2, 3, None, None), simulator='"identity"',
            heuristic=f'"{heuristic}"', targets=f"[{target}]", budget="100",
            searchers='["rrhc"]', evaluation='"direct"',
        )  # fmt: skip
        path = write(tmp_path, suite("names", 1, None, scen), f"{heuristic}.toml")
        db = tmp_path / f"{heuristic}.sqlite"
        assert main(["--plugin", "hb_liar", *serial_run(path, db), "--no-estimate", "--quiet"]) == 1
        with ResultsStore.open(db, create=False) as store:
            (t,) = store.load()
        assert t.status == "failed" and said in t.result.error, t.result.error
