"""Fingerprints of the code behind a number: what a stored result and a cached table are keyed by.

Design notes: docs/design-notes.md, `harness.registry.fingerprints`.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.metadata
import importlib.util
import json
import sys
import sysconfig
from pathlib import Path

#: Where the harness code that computes a result starts: the trial loop, the exact tables,
#: the closed-loop drive, and the services plugins compute with (a plugin's own fingerprint
#: leaves the harness out). With every harness module they import (transitively, except
#: :data:`NOT_RESULT_MODULES`) they make the harness's fingerprint in a development install:
#: edit one, and trials run again (tests/registry/test_result_code.py checks the shipped plugins).
RESULT_ROOTS = (
    "harness.engine.trial",
    "harness.engine.tables",
    "harness.engine.drive",
    "harness.distance_field",
    "harness.arcs",
    "harness.stepper",
)
#: Imported by that code but making no number: plugin loading, errors, this module.
NOT_RESULT_MODULES = frozenset(
    {
        "harness",
        "harness.registry",
        "harness.registry.registry",
        "harness.hookspecs",
        "harness.errors",
        "harness.registry.fingerprints",
    }
)

_LIB_DIRS = tuple(
    {
        str(Path(p).resolve())
        for key in ("stdlib", "platstdlib", "purelib", "platlib")
        if (p := sysconfig.get_paths().get(key))
    }
)
_HARNESS_DIR = Path(__file__).resolve().parents[1]  # harness/, this file is in harness/registry/


def _in_lib(path: Path) -> bool:
    s = str(path)
    if "site-packages" in path.parts or "dist-packages" in path.parts:
        return True
    return any(s == d or s.startswith(d + "/") for d in _LIB_DIRS)


def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` (imported or not), or None (built-in, namespace)."""
    mod = sys.modules.get(name)
    origin = getattr(mod, "__file__", None) if mod is not None else None
    if origin is None:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError, AttributeError):
            return None
        origin = spec.origin if spec is not None and spec.has_location else None
    if not origin or not origin.endswith(".py"):
        return None
    return Path(origin).resolve()


def _imported_names(path: Path, module: str, is_package: bool) -> set[str]:
    """Every module name an ``import`` anywhere in the file may refer to (absolute names)."""
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (OSError, SyntaxError, ValueError):
        return set()
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                out.update(".".join(parts[: k + 1]) for k in range(len(parts)))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                if node.level > 1:
                    base = base[: len(base) - (node.level - 1)]
                stem = ".".join([*base, *([node.module] if node.module else [])])
            else:
                stem = node.module or ""
            if not stem:
                continue
            parts = stem.split(".")
            out.update(".".join(parts[: k + 1]) for k in range(len(parts)))
            out.update(f"{stem}.{alias.name}" for alias in node.names if alias.name != "*")
    return out


def source_closure(roots: list[str]) -> dict[str, Path]:
    """The modules ``roots`` import, transitively, from their own source tree, by name.

    The source tree of a module is the folder holding its top-level package (or the module's
    own folder for a top-level module). The harness, the standard library and installed
    packages are left out: the harness has its own fingerprint, libraries their versions.
    """
    found: dict[str, Path] = {}
    todo = list(roots)
    trees: set[Path] = set()
    for name in roots:
        path = _module_file(name)
        if path is not None:
            depth = len(name.split(".")) - (0 if path.name == "__init__.py" else 1)
            tree = path.parent
            for _ in range(depth):
                tree = tree.parent
            trees.add(tree)
    while todo:
        name = todo.pop()
        if name in found:
            continue
        path = _module_file(name)
        if path is None or _in_lib(path) or _HARNESS_DIR in path.parents:
            continue
        if name not in roots and not any(t in path.parents for t in trees):
            continue
        found[name] = path
        todo.extend(_imported_names(path, name, path.name == "__init__.py") - set(found))
    return found


def hash_sources(modules: dict[str, Path]) -> str:
    """A hash of the modules' names and file contents (order-free, path-free)."""
    h = hashlib.sha256()
    for name in sorted(modules):
        h.update(name.encode() + b"\0")
        try:
            h.update(hashlib.sha256(modules[name].read_bytes()).digest())
        except OSError:
            h.update(b"unreadable")
    return h.hexdigest()[:20]


def is_fixed_install(dist: importlib.metadata.Distribution | None) -> bool:
    """Whether a distribution's files are a fixed release (a wheel in site-packages).

    Editable installs (PEP 660 ``direct_url.json``) and source checkouts (an ``.egg-info``
    beside the source) can change without a version bump: they are fingerprinted by source.
    """
    if dist is None:
        return False
    try:
        raw = dist.read_text("direct_url.json")
        if raw and json.loads(raw).get("dir_info", {}).get("editable"):
            return False
        base = Path(str(dist.locate_file(""))).resolve()
    except (OSError, ValueError, AttributeError, TypeError):
        return False
    return _in_lib(base)


def code_fingerprint(
    modules: list[str], dist: importlib.metadata.Distribution | None = None
) -> str:
    """``name==version`` for a fixed install, else ``src:<hash>`` of the modules' source closure."""
    if is_fixed_install(dist):
        return f"{dist.metadata['Name']}=={dist.version}"
    return "src:" + hash_sources(source_closure(modules))


_HARNESS: str | None = None


def harness_fingerprint() -> str:
    """The harness's fingerprint: its version when installed from a wheel, else a hash of
    :func:`result_modules` (a development install)."""
    global _HARNESS
    if _HARNESS is None:
        try:
            dist = importlib.metadata.distribution("hillbench")
            if Path(str(dist.locate_file("harness"))).resolve() != _HARNESS_DIR:
                dist = None  # another hillbench is installed; this one runs from source
        except importlib.metadata.PackageNotFoundError:
            dist = None
        if is_fixed_install(dist):
            _HARNESS = f"hillbench=={dist.version}"
        else:
            _HARNESS = "src:" + hash_sources(result_modules())
    return _HARNESS


def result_modules() -> dict[str, Path]:
    """The harness modules that compute a result: :data:`RESULT_ROOTS` and what they import."""
    found: dict[str, Path] = {}
    todo = list(RESULT_ROOTS)
    while todo:
        name = todo.pop()
        if name in found or name in NOT_RESULT_MODULES or not name.startswith("harness."):
            continue
        path = _module_file(name)
        if path is None or _HARNESS_DIR not in path.parents:
            continue
        found[name] = path
        todo.extend(_imported_names(path, name, path.name == "__init__.py") - set(found))
    return found


def module_of(obj: object) -> str | None:
    """The module an object (a factory) is defined in."""
    mod = getattr(obj, "__module__", None)
    if isinstance(mod, str):
        return mod
    func = getattr(obj, "func", None)  # functools.partial
    return getattr(func, "__module__", None) if func is not None else None
