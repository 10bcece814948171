"""Limits before allocation: validate refuses what cannot run, in one line, in little memory."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import REPO, bowl, robot, space, suite, write
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.cli import main
from harness.errors import HillbenchError
from harness.scenario import load_suite

SCENARIOS = sorted((REPO / "scenarios").glob("*.toml"))


def _write(path: Path, trials: str = "2", **kw: str) -> Path:
    """A one-scenario suite of Eq. 1; ``kw`` are ``helpers.bowl``'s (values as TOML text)."""
    kw = {"f": "6", "budget": 100, "evaluation": '"auto"', "searchers": '["random"]', **kw}
    return write(path.parent, suite("limits", trials, None, bowl("s", **kw)), path.name)


CASES = {
    "ndiv 30": ({"ndiv": "30"}, "ndiv must be an integer from 0 to 20"),
    "ndim 20000": ({"ndim": "20000"}, "ndim must be at most 256"),
    "ndim 3000": ({"ndim": "3000"}, "ndim must be at most 256"),
    "trials 10**9": ({"trials": str(10**9)}, "at most 1000000"),
    "trials 10**6 x 3 cells": (
        {"trials": str(10**6), "sweep": '{ "space.ndim" = [1, 2, 3] }'},
        "would hold 3000000 trials",
    ),
    "sweep of 3.2M cells": (
        {
            "sweep": '{ "space.ndim" = [1, 2], "heuristic.f" = ['
            + ", ".join(str(k) for k in range(1, 1601))
            + '], "tol" = ['
            + ", ".join(f"{k}e-9" for k in range(1, 1001))
            + "] }"
        },
        "3200000 cells",
    ),  # fmt: skip
    "global, direct, no minimum": (
        {"targets": '["global"]', "evaluation": '"direct"'},
        None,  # bowl-cosine knows its minimum: this one must pass (see the next test)
    ),
    "f = nan": ({"f": "nan"}, "nan is not a number"),
    "bounds of 1e308": ({"low": "-1e308", "high": "1e308"}, "need finite low < high"),
}


@pytest.mark.parametrize("case", CASES)
def test_validate_refuses_what_cannot_run_in_one_line(case, tmp_path, capsys):
    kw, text = CASES[case]
    path = _write(tmp_path / "s.toml", **kw)
    status = main(["validate", str(path)])
    err = capsys.readouterr().err.strip()
    if text is None:
        assert status == 0, err
        return
    assert status == 2, err
    assert len(err.splitlines()) == 1 and text in err and "s.toml" in err, err


def test_global_target_without_a_minimum_or_a_table_is_refused(tmp_path, capsys):
    scen = robot(
        "s", space=space(2, 3, -2.1, 2.1), world='"perlin-corridor"', targets='["global"]',
        budget=100, evaluation='"direct"', searchers='["random"]',
    )  # fmt: skip
    path = write(tmp_path, suite("limits", 2, None, scen), "s.toml")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '"global" needs' in err and "s.toml:" in err, err


def test_unreadable_scenario_files_are_one_line(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'[suite]\nname = "caf\xe9"\n')
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    for path, text in ((bad, "latin1.toml:2: not UTF-8"), (deep, "nested too deeply")):
        assert main(["validate", str(path)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and text in err, err


def test_validating_oversized_inputs_stays_under_300_mb(tmp_path):
    """Each refused before allocating: a fresh process per case, its peak resident memory."""
    code = textwrap.dedent("""
        import json, re, sys
        from harness.cli import main
        status = main(["validate", sys.argv[1]])
        # VmHWM: this process's own peak (ru_maxrss would carry the parent's over exec)
        hwm = re.search(r"VmHWM:\\s+(\\d+) kB", open("/proc/self/status").read()).group(1)
        print(json.dumps([status, int(hwm) // 1024]))
    """)
    procs = {}
    for n, case in enumerate(c for c, (_, t) in CASES.items() if t):
        path = _write(tmp_path / f"s{n}.toml", **CASES[case][0])
        procs[case] = subprocess.Popen(
            [sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True
        )
    for case, proc in procs.items():
        out, _ = proc.communicate(timeout=300)
        status, peak_mb = json.loads(out.strip().splitlines()[-1])
        assert status == 2, case
        assert peak_mb < 300, f"{case}: peak {peak_mb} MB"


TOKENS = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", '"x"', "true", "[]", "{}",
          "99999999999999999999999", "[[1]]", '{ a = 1 }', '"global"', "3000", "30", "1.5"]  # fmt: skip


@st.composite
def mutated(draw):
    path = draw(st.sampled_from(SCENARIOS))
    lines = path.read_text().splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["value", "key", "drop", "bytes"]))
        n = draw(st.integers(0, max(0, len(lines) - 1)))
        line = lines[n] if lines else ""
        if kind == "value" and "=" in line:
            key = line.split("=", 1)[0]
            lines[n] = f"{key}= {draw(st.sampled_from(TOKENS))}"
        elif kind == "key" and "=" in line:
            lines[n] = draw(st.sampled_from(["bogus", "trials", "seed", "space", "sweep"])) + (
                " =" + line.split("=", 1)[1]
            )
        elif kind == "drop" and lines:
            del lines[n]
        else:
            raw = draw(st.binary(min_size=1, max_size=4))
            return path.name, ("\n".join(lines)).encode()[: n * 7] + raw + b"\n"
    return path.name, ("\n".join(lines) + "\n").encode()


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(mutated())
def test_fuzzed_shipped_scenarios_raise_only_the_projects_error(registry, tmp_path, case):
    name, data = case
    path = tmp_path / name
    path.write_bytes(data)
    try:
        load_suite(path, registry)
    except HillbenchError as err:
        assert "\n" not in str(err).strip(), str(err)
