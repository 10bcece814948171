"""The harness code a plugin computes with counts in the harness's fingerprint.

A shipped plugin's own fingerprint leaves the harness out (fingerprints.py), so every harness
module a plugin imports to compute a number (the distance field, the arcs) must be among
:func:`harness.registry.fingerprints.result_modules`; otherwise an edit to it would change results
that resume then takes from the store as unchanged. Only modules that make no number
(loading, errors, drawing) may stay out.
"""

from __future__ import annotations

from pathlib import Path

from helpers import REPO
from test_import_graph import harness_modules, imports_of

from harness.registry import fingerprints

#: harness modules a plugin may import that compute no number: the scene only draws
NO_NUMBERS = fingerprints.NOT_RESULT_MODULES | {"harness.scene"}


def plugin_sources() -> list[Path]:
    return sorted((REPO / "plugins").rglob("*.py")) + sorted(REPO.glob("examples/*/src/**/*.py"))


def test_the_harness_modules_plugins_compute_with_are_result_code():
    modules = harness_modules()
    result = set(fingerprints.result_modules())
    used = {}
    for path in plugin_sources():
        for name in imports_of("plugin", path, modules):
            used.setdefault(name, path.relative_to(REPO))
    assert {"harness.distance_field", "harness.arcs"} <= set(used)  # the check sees them
    missing = {m: str(p) for m, p in used.items() if m not in result | NO_NUMBERS}
    assert not missing, f"not in the harness fingerprint (fingerprints.RESULT_ROOTS): {missing}"
