"""The one-line shims left at module paths that hillbench 0.2 moved into packages.

``harness/plugins.py`` (say) holds ``__getattr__ = moved(__name__, "harness.registry.registry")``:
importing the old path warns once (``DeprecationWarning``) and every name, private ones too,
is looked up in the new module. The shims go in a later release (see CHANGELOG.md).
"""

from __future__ import annotations

import importlib
import warnings


def moved(old: str, new: str, *more: str):
    """Warn that module ``old`` is now ``new`` (its names split over ``new`` and ``more``); a
    module ``__getattr__`` that finds each name in the first of them that has it."""
    warnings.warn(
        f"{old} moved to {new} in hillbench 0.2: import it from there",
        DeprecationWarning,
        stacklevel=3,
    )

    def __getattr__(name: str):
        for where in (new, *more):
            module = importlib.import_module(where)
            if hasattr(module, name):
                return getattr(module, name)
        raise AttributeError(f"module {old!r} (now {new!r}) has no attribute {name!r}")

    return __getattr__
