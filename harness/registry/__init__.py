"""The plugin registry: discovery through entry points, ``--plugin`` and ``HILLBENCH_PLUGINS``
(:mod:`~harness.registry.registry`), and the fingerprints that key results by the code that
produced them (:mod:`~harness.registry.fingerprints`)."""

from harness.registry.registry import (
    KINDS,
    PluginError,
    Registration,
    Registry,
    build,
    check_options,
    load_registry,
)

__all__ = [
    "KINDS",
    "PluginError",
    "Registration",
    "Registry",
    "build",
    "check_options",
    "load_registry",
]
