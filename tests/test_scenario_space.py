"""A scenario's space: mistakes are said in the file's words, not the constructor's."""

from __future__ import annotations

import pytest
from helpers import write

from harness.cli import main

SUITE = """
[suite]
name = "sp"
trials = 1
[[scenario]]
name = "b"
space = SPACE
simulator = "identity"
heuristic = "bowl-cosine"
targets = [0.0]
budget = 100
searchers = ["rrhc"]
"""


@pytest.mark.parametrize(
    "space, said",
    [
        ("{ ndiv = 3 }", "space: needs ndim: space = { ndim = 3"),
        ('{ ndim = 2, ndiv = 3, low = "a" }', "space.low: must be a number or a list of numbers"),
        ("{ ndim = 2, ndiv = 3, high = [] }", "space.high: must be a number or a list"),
    ],
)
def test_space_mistakes_name_the_key(tmp_path, capsys, space, said):
    path = write(tmp_path, SUITE.replace("SPACE", space))
    assert main(["validate", "--no-estimate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and "__init__" not in err[0], err


def test_per_dimension_bounds_are_fine(tmp_path, capsys):
    path = write(tmp_path, SUITE.replace("SPACE", "{ ndim = 2, ndiv = 3, low = [0, 0.5] }"))
    assert main(["validate", "--no-estimate", str(path)]) == 0
