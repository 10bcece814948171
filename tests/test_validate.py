"""``hillbench validate`` is as isolated as ``run``: its estimate's pilots run in a process of
their own with a time limit, and a table too big to allocate is refused in one line."""

from __future__ import annotations

import pytest
from helpers import bowl, suite, write
from test_pool import _suite, faults  # noqa: F401

from harness.cli import main


@pytest.mark.parametrize(
    "kind, said",
    [
        ("segfault", "SIGSEGV"),
        ("exit", "exited with status 3"),
        ("sysexit", "SystemExit: 4"),
        ("hang", "timed out after 4 s"),
    ],
)
def test_a_pilot_that_crashes_exits_or_hangs_costs_the_estimate_not_validate(
    faults,  # noqa: F811
    capsys,
    kind,
    said,
):
    scen = _suite(faults / "s.toml", [f"fault-{kind}"], timeout=2.0)  # pilots' limit: 2 x 2 s
    assert main(["--plugin", "hb_faults", "validate", str(scen)]) == 0
    out, err = capsys.readouterr()
    assert f"{scen}: ok" in out
    (line,) = [ln for ln in out.splitlines() if "estimate:" in ln and "calibrating" not in ln]
    assert "estimate: skipped (the pilot trials failed" in line and said in line, line
    assert "Traceback" not in err


def test_a_table_too_big_for_this_machine_is_refused_in_one_line(tmp_path, capsys):
    big = bowl(
        "b",
        ndim=6,
        ndiv=6,
        low=None,
        high=None,
        f=None,
        budget=1000,
        searchers='["rrhc"]',
        evaluation='"table"',
        table_limit="1_000_000_000_000",
    )
    scen = write(tmp_path, suite("big", 1, None, big), "big.toml")
    assert main(["validate", str(scen)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "table_limit" in err[0] and "GiB" in err[0] and "Traceback" not in err[0], err
