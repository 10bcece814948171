"""The module paths hillbench 0.2 moved into packages, kept importable for a while.

``import harness.trial`` (say) still works: it warns once (``DeprecationWarning``) and each name,
private ones too, is looked up in the new modules, in order. :data:`MOVED` is the one list of
the moves; ``harness/__init__.py`` installs the finder. The old paths go in a later release
(CHANGELOG.md).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

#: old module -> the modules its names are in now (searched in order)
MOVED: dict[str, tuple[str, ...]] = {
    "harness.plugins": ("harness.registry.registry",),
    "harness.fingerprints": ("harness.registry.fingerprints",),
    "harness.trial": ("harness.engine.trial", "harness.engine.loop"),
    "harness.closed_loop": ("harness.engine.drive",),
    "harness.evaluation": ("harness.engine.evaluation",),
    "harness.distinct": ("harness.engine.distinct",),
    "harness.tables": ("harness.engine.tables",),
    "harness.alarm": ("harness.engine.alarm",),
    "harness.run_length": ("harness.engine.run_length",),
    "harness.drive_store": ("harness.store.drives",),
    "harness.records": ("harness.store.records",),
    "harness.field_formats": ("harness.store.field_formats",),
    "harness.stats": ("harness.report.stats",),
    "harness.summary": ("harness.report.text",),
    "harness.figures": ("harness.report.figures",),
    "harness.drive_report": ("harness.report.drives",),
    "harness.executors": ("harness.suite.executors",),
    "harness.pool": ("harness.suite.pool",),
    "harness.estimate": ("harness.suite.estimate",),
    "harness.progress": ("harness.suite.progress",),
    "harness.drive_recording": ("harness.recording.drive",),
}


def _caller_level() -> int:
    """The ``stacklevel`` of the first frame outside the import machinery and this file."""
    level, frame = 1, sys._getframe(1)
    while frame is not None and (
        frame.f_code.co_filename.startswith("<frozen importlib")
        or frame.f_code.co_filename == __file__
    ):
        level, frame = level + 1, frame.f_back
    return level


class _Loader(importlib.abc.Loader):
    def create_module(self, spec):
        return None  # a plain module

    def exec_module(self, module) -> None:
        old, new = module.__name__, MOVED[module.__name__]
        warnings.warn(
            f"{old} moved to {new[0]} in hillbench 0.2: import it from there",
            DeprecationWarning,
            stacklevel=_caller_level(),
        )

        def __getattr__(name: str):
            for where in new:
                target = importlib.import_module(where)
                if hasattr(target, name):
                    return getattr(target, name)
            raise AttributeError(f"module {old!r} (now {new[0]!r}) has no attribute {name!r}")

        module.__getattr__ = __getattr__
        module.__doc__ = f"Moved to {new[0]} in hillbench 0.2."


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old module paths of :data:`MOVED` (and nothing else)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.util.spec_from_loader(fullname, _Loader())
        return None


def install() -> None:
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedFinder())
