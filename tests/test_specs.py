"""specs.path_stem, the output names: distinct names never share a file (recordings, figures)."""

from __future__ import annotations

import dataclasses

from helpers import bowl, suite
from hypothesis import given
from hypothesis import strategies as st

from harness.recording import RecordingPolicy
from harness.scenario import load_suite
from harness.specs import path_stem


def _two(a: str, b: str) -> str:
    """A suite of two scenarios named ``a`` and ``b``, the same otherwise."""
    return suite(
        "paths", 1, None,
        *(bowl(n, ndiv=2, f=None, budget=10, searchers='["random"]') for n in (a, b)),
    )  # fmt: skip


def test_names_differing_only_in_punctuation_get_distinct_stems():
    names = ["x/y", "x_y", "x y", "x:y", "x\\\\y", "<script>", "_script_", "", ".", ".."]
    stems = [path_stem(n) for n in names]
    assert len(set(stems)) == len(names), stems
    assert path_stem("x_y") == "x_y" and path_stem("rrhc") == "rrhc"  # safe names kept
    assert all("/" not in s and s not in ("", ".", "..") for s in stems)
    long = ["a" * 200 + "1", "a" * 200 + "2"]
    assert len({path_stem(n) for n in long}) == 2 and all(len(path_stem(n)) <= 80 for n in long)


@given(st.text(min_size=0, max_size=40), st.text(min_size=0, max_size=40))
def test_distinct_names_never_share_a_stem(a, b):
    if a != b:
        assert path_stem(a) != path_stem(b)


def test_recordings_of_colliding_scenario_names_go_to_distinct_files(tmp_path, registry):
    path = tmp_path / "s.toml"
    path.write_text(_two("x/y", "x_y"))
    specs = load_suite(path, registry).trial_specs()
    policy = RecordingPolicy(mode="first", root=str(tmp_path / "rec"))
    paths = [policy.path_for(s) for s in specs]
    assert len(specs) == 2 and paths[0] != paths[1], paths
    same = dataclasses.replace(specs[0], trial=0)
    assert policy.path_for(same) == paths[0]  # and stable
