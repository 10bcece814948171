from __future__ import annotations

import sys
from pathlib import Path

import pytest

from harness import load_registry

# Test files are imported by their (unique) names, as pytest imports them; a few share fixtures
# and helpers with another (``from test_pool import faults``): every folder here is on the path.
_HERE = Path(__file__).resolve().parent
sys.path[1:1] = [str(d) for d in sorted(_HERE.iterdir()) if any(d.glob("test_*.py"))]


@pytest.fixture(scope="session")
def registry():
    """The installed plugins, loaded once (discovery itself is tested in test_discovery)."""
    return load_registry()


@pytest.fixture(scope="session")
def fake_registry():
    """The installed plugins and the test doubles of ``tests/fake_plugins.py``."""
    return load_registry(["fake_plugins"])
