"""A scenario error names the line of its key however the key is written: inline, as a dotted
key (``space.ndim = 2``), in a ``[scenario.space]`` subtable or an ``[[scenario.searchers]]``
array of tables, and never a same-named key of another table or another scenario.

Each file below marks the line the error must name with ``# <- here`` (comments are TOML).
"""

from __future__ import annotations

import re
import textwrap

import pytest

from harness.scenario import ScenarioError, load_suite

HEAD = """\
[suite]
name = "lines"
trials = 1
"""


def _error(tmp_path, registry, body: str) -> tuple[str, int]:
    """The error loading HEAD + ``body``, and the line ``body`` marks (1-based, in the file)."""
    text = HEAD + textwrap.dedent(body)
    marked = [n for n, ln in enumerate(text.splitlines(), 1) if ln.endswith("# <- here")]
    assert len(marked) == 1, "mark one line"
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_suite(path, registry)
    return str(err.value), marked[0]


def _line_of(message: str) -> int:
    m = re.match(r".*s\.toml:(\d+): ", message)
    assert m, message
    return int(m.group(1))


CASES = {
    "a subtable's key": (
        """
        [[scenario]]
        name = "a"
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]

        [scenario.space]
        ndim = 2
        ndiv = 3
        low = "a"  # <- here
        """,
        "space.low: must be a number",
    ),
    "dotted keys": (
        """
        [[scenario]]
        name = "a"
        space.ndim = 2
        space.ndiv = 3
        space.low = "a"  # <- here
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]
        """,
        "space.low: must be a number",
    ),
    "a dotted component name": (
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        simulator.name = "identity"
        heuristic.f = 6
        heuristic.name = "bowl-cosin"  # <- here
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]
        """,
        "heuristic: unknown heuristic 'bowl-cosin'",
    ),
    "name under two tables": (
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]

        [scenario.simulator]
        name = "identity"

        [scenario.heuristic]
        name = "bowl-cosin"  # <- here
        f = 6
        """,
        "heuristic: unknown heuristic 'bowl-cosin'",
    ),
    "the same subtable in the second scenario": (
        """
        [[scenario]]
        name = "a"
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]
        [scenario.space]
        ndim = 2
        ndiv = 3
        low = 0.0

        [[scenario]]
        name = "b"
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]
        [scenario.space]
        ndim = 2
        ndiv = 3
        low = "a"  # <- here
        """,
        "space.low: must be a number",
    ),
    "a sweep subtable": (
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]

        [scenario.sweep]
        "space.ndiv" = [2, 3]
        "space.ndim" = []  # <- here
        """,
        "space.ndim: a sweep value must be a non-empty list",
    ),
    "an array of searcher tables": (
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100

        [[scenario.searchers]]
        name = "rrhc"

        [[scenario.searchers]]
        name = "rnadom"  # <- here
        """,
        "searchers: unknown searcher 'rnadom'",
    ),
    "a key inside a multi-line inline table": (
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = [
            "rrhc",
            { name = "random" },
            "rnadom",  # <- here
        ]
        """,
        "searchers: unknown searcher 'rnadom'",
    ),
    "a key's name inside a multi-line string": (
        '''
        [[scenario]]
        name = "a"
        description = """
        searchers = ["rnadom"] is what the next key holds
        """
        space = { ndim = 2, ndiv = 3 }
        simulator = "identity"
        heuristic = "bowl-cosine"
        targets = [0.0]
        budget = 100
        searchers = ["rnadom"]  # <- here
        ''',
        "searchers: unknown searcher 'rnadom'",
    ),
}


@pytest.mark.parametrize("body, said", CASES.values(), ids=CASES.keys())
def test_an_error_names_the_line_of_its_key(tmp_path, registry, body, said):
    message, line = _error(tmp_path, registry, body)
    assert said in message, message
    assert _line_of(message) == line, message


def test_a_control_character_in_a_subtable_is_found_on_its_line(tmp_path, registry):
    message, line = _error(
        tmp_path,
        registry,
        """
        [[scenario]]
        name = "a"
        space = { ndim = 2, ndiv = 3 }
        simulator = "identity"
        targets = [0.0]
        budget = 100
        searchers = ["rrhc"]
        [scenario.heuristic]
        name = "bowl-cosine"
        f = "six\\u001b[31m"  # <- here
        """,
    )
    assert "holds control characters" in message, message
    assert _line_of(message) == line, message
