"""Bounds before running: a closed loop's budget fits the store, a per-step budget above the
grid is the grid (said so), and options that size arrays are refused at validation."""

from __future__ import annotations

import time

import pytest
from helpers import bowl, drive, suite, write

from harness.cli import main
from harness.registry.registry import load_registry
from harness.scenario import load_suite


def _validate(tmp_path, text, capsys):
    path = write(tmp_path, text)
    t0 = time.monotonic()
    code = main(["validate", "--no-estimate", str(path)])
    took = time.monotonic() - t0
    out, err = capsys.readouterr()
    return code, out, err.strip().splitlines(), took


def test_a_closed_loop_budget_past_64_bits_is_refused(tmp_path, capsys):
    code, _, err, _ = _validate(tmp_path, suite("cl", 1, 1, drive(max_steps=10**18)), capsys)
    assert code == 2 and len(err) == 1, err
    assert "closed_loop.max_steps" in err[0] and "64-bit" in err[0] and "at most" in err[0]


def test_cycles_per_step_above_the_grid_is_the_grid_and_said_so(tmp_path, capsys):
    text = suite("cl", 1, 1, drive(cycles_per_step=10**15))
    code, out, err, took = _validate(tmp_path, text, capsys)
    assert code == 0, err
    assert "note:" in out and "each step gets 6561 cycles" in out, out  # ndim 4, ndiv 3
    cell = load_suite(write(tmp_path, text), load_registry()).cells[0][0]
    assert cell.closed_loop["cycles_per_step"] == 6561


@pytest.mark.parametrize(
    "option, said",
    [
        ('simulator = { name = "diff-drive", spacing = 1e-9 }', "spacing = 1e-09 sizes an array"),
        ('searchers = [{ name = "random", batch = 1_000_000_000 }]', "batch = 1000000000 is more"),
        ('searchers = [{ name = "grid-refinement", batch = 1_000_000_000 }]', "its bound"),
    ],
)
def test_options_that_size_arrays_are_refused_at_validation(tmp_path, capsys, option, said):
    key = option.split(" =")[0]
    lines = [ln for ln in drive().splitlines() if not ln.startswith(key + " =")]
    text = suite("b", 1, 1, "\n".join([*lines, option]) + "\n")
    code, _, err, took = _validate(tmp_path, text, capsys)
    assert code == 2 and len(err) == 1 and said in err[0], err
    assert took < 60  # refused, not allocated (1e-9 took 5 GB and 44 s)


def test_a_corridor_resolution_that_sizes_a_huge_raster_is_refused(tmp_path, capsys):
    text = suite("b", 1, 1, drive().replace("resolution = 0.001", "resolution = 1e-7"))
    code, _, err, took = _validate(tmp_path, text, capsys)
    assert code == 2 and len(err) == 1 and "resolution = 1e-07 sizes an array" in err[0], err


def test_a_batch_within_its_bound_is_fine(tmp_path, capsys):
    text = suite("b", 1, 1, bowl(searchers='[{ name = "random", batch = 4096 }]'))
    assert _validate(tmp_path, text, capsys)[0] == 0
