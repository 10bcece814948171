from __future__ import annotations

import pytest

from harness import load_registry


@pytest.fixture(scope="session")
def registry():
    """The installed plugins, loaded once (discovery itself is tested in test_discovery)."""
    return load_registry()


@pytest.fixture(scope="session")
def fake_registry():
    """The installed plugins and the test doubles of ``tests/fake_plugins.py``."""
    return load_registry(["fake_plugins"])
