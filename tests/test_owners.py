"""One owner per decision, read from the source: a second spelling of one fails here.

- the guard around a plugin call: only :func:`harness.registry.registry.plugin_call` turns
  what an ``except Exception`` caught into a :class:`PluginError` (and ``load_registry``, for
  a plugin module that cannot be imported); the contract kit, ``harness.testing``, reports a
  plugin's failure as a check that failed, through its own timed call;
- the default paths (results directory, database, recordings folder): only
  :mod:`harness.paths` spells them as paths;
- a seed from a hash: only :func:`harness.specs.seed_of` reads hex digits as a number.
"""

from __future__ import annotations

import ast
from pathlib import Path

import harness

ROOT = Path(harness.__file__).resolve().parent
#: the contract kit catches a plugin's exception as a failed check, not a PluginError
NOT_CHECKED = ("testing",)
DEFAULT_PATHS = {"recordings", "hillbench-results", "results.sqlite"}


def sources(root: Path = ROOT) -> dict[str, ast.Module]:
    """``harness/...`` path -> parsed module, for every module but the contract kit's."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] in NOT_CHECKED:
            continue
        out[str(Path(root.name) / rel)] = ast.parse(path.read_text(), filename=str(path))
    return out


def _functions(tree: ast.AST):
    """``(function name, node)`` for every node, inside the innermost function ("" at top)."""

    def walk(node: ast.AST, fn: str):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else fn
            yield name, child
            yield from walk(child, name)

    yield from walk(tree, "")


def _catches_exception(handler: ast.ExceptHandler) -> bool:
    kinds = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(k, ast.Name) and k.id in ("Exception", "BaseException") for k in kinds)


def _called(node: ast.AST) -> str | None:
    if isinstance(node, ast.Call):
        f = node.func
        return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
    return None


def guard_spellings(trees: dict[str, ast.Module]) -> list[str]:
    """Every ``except Exception`` that raises a PluginError, and every ``raised_at`` call."""
    out = []
    for path, tree in trees.items():
        for fn, node in _functions(tree):
            if isinstance(node, ast.ExceptHandler) and _catches_exception(node):
                for sub in ast.walk(node):
                    if isinstance(sub, ast.Raise) and _called(sub.exc) == "PluginError":
                        out.append(f"{path}:{sub.lineno} ({fn}) raises a PluginError it caught")
            if _called(node) == "raised_at":
                out.append(f"{path}:{node.lineno} ({fn}) calls raised_at")
    return out


def path_spellings(trees: dict[str, ast.Module]) -> list[str]:
    """A default path spelled as one: ``Path("recordings")``, ``x / "recordings"``, or a
    parameter's default ``"recordings"`` (the same for the results directory and database)."""
    out = []

    def is_default(node: ast.AST | None) -> bool:
        return isinstance(node, ast.Constant) and node.value in DEFAULT_PATHS

    for path, tree in trees.items():
        for fn, node in _functions(tree):
            found = []
            if _called(node) in ("Path", "PurePath"):
                found = [a for a in node.args if is_default(a)]
            elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
                found = [x for x in (node.left, node.right) if is_default(x)]
            elif isinstance(node, ast.arguments):
                found = [d for d in [*node.defaults, *node.kw_defaults] if is_default(d)]
            out += [f"{path}:{x.lineno} ({fn}) spells {x.value!r}" for x in found]
    return out


def seed_spellings(trees: dict[str, ast.Module]) -> list[str]:
    """Every ``int(x, 16)``: hex digits (a digest's) read as a number, i.e. a seed from a hash."""
    out = []
    for path, tree in trees.items():
        for fn, node in _functions(tree):
            if _called(node) == "int" and len(node.args) == 2:
                base = node.args[1]
                if isinstance(base, ast.Constant) and base.value == 16:
                    out.append(f"{path}:{node.lineno} ({fn}) reads hex digits as a number")
    return out


def test_the_plugin_call_guard_is_spelled_once():
    found = guard_spellings(sources())
    home = [f for f in found if f.startswith("harness/registry/registry.py:")]
    # the guard's message (plugin_call, and the loop's per-round calls, raise plugin_error),
    # and the import of a plugin module ("cannot load plugin", SystemExit too): loading is
    # not a call, and the line an import failed at is importlib's
    assert [f.split(" ", 1)[1] for f in home] == [
        "(plugin_error) calls raised_at",
        "(_import_plugin) raises a PluginError it caught",
    ], found
    others = [f for f in found if f not in home]
    assert not others, "use harness.registry.registry.plugin_call:\n" + "\n".join(others)


def test_the_default_paths_are_spelled_once():
    found = path_spellings(sources())
    home = [f for f in found if f.startswith("harness/paths.py:")]
    assert len(home) == 3, found  # the results directory, the database, the recordings
    others = [f for f in found if f not in home]
    assert not others, "use harness.paths:\n" + "\n".join(others)


def test_a_seed_from_a_hash_is_made_once():
    found = seed_spellings(sources())
    assert len(found) == 1 and found[0].startswith("harness/specs.py:"), found
    assert "(seed_of)" in found[0], found


def _parsed(source: str) -> dict[str, ast.Module]:
    return {"harness/engine/x.py": ast.parse(source)}


def test_the_checks_see_a_second_spelling():
    """The checks themselves, on the spellings this round removed."""
    guard = (
        "def f(s):\n"
        "    try:\n"
        "        return s.ask()\n"
        "    except Exception as err:\n"
        "        raise PluginError(f'ask() raised {err}') from err\n"
    )
    assert guard_spellings(_parsed(guard)) == [
        "harness/engine/x.py:5 (f) raises a PluginError it caught"
    ]
    assert guard_spellings(_parsed("def g(e):\n    return raised_at(e)\n")) == [
        "harness/engine/x.py:2 (g) calls raised_at"
    ]
    paths = (
        "DEFAULT_ROOT = Path('recordings')\n"
        "def run(out, root='recordings'):\n"
        "    return out / 'results.sqlite'\n"
        "COMMANDS = ['run', 'recordings']\n"  # a command's name, not a path
    )
    assert path_spellings(_parsed(paths)) == [
        "harness/engine/x.py:1 () spells 'recordings'",
        "harness/engine/x.py:2 (run) spells 'recordings'",
        "harness/engine/x.py:3 (run) spells 'results.sqlite'",
    ]
    seeds = "def s(key):\n    return int(digest(key, 15), 16) + int(key[:15], 16) + int('7')\n"
    assert seed_spellings(_parsed(seeds)) == [
        "harness/engine/x.py:2 (s) reads hex digits as a number",
        "harness/engine/x.py:2 (s) reads hex digits as a number",
    ]
