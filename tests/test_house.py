"""Rooms a newcomer can read (issue 18 item 5): no long function and no long module
docstring in harness/.

Every function and method under harness/ is at most MAX_LINES long, counted from its `def` line
to the last line of its body (docstring and nested functions included; decorators not). Two
kinds are exempt, each by a rule rather than by name:

- argparse declarations: a function in harness/commands/ or harness/cli.py whose body, its
  docstring aside, is only calls that declare a parser (`sub.add_parser(...)`,
  `p.add_argument(...)`, `p.set_defaults(...)`, a shared `add_*_option(p)`), alone or assigned
  to a name: a flat list of options reads well however long it is;
- numba kernels (decorated with `njit` or `jit`, bare or called): splitting a compiled loop costs
  speed or clarity.

Every harness module has a docstring of at most MAX_DOC_LINES lines (from its opening to its
closing quotes) saying what the module holds; the reasons behind it go to docs/design-notes.md.

plugins/ is not checked here: the built-ins are plugin code, held to the plugin author's habits.
"""

import ast
from pathlib import Path

from helpers import REPO

HARNESS = REPO / "harness"
MAX_LINES = 60
MAX_DOC_LINES = 10

# Long functions in modules another piece of work owns while this rule landed; each names why.
# Remove an entry when its function is split (the test fails on a stale entry).
KNOWN_LONG: set[str] = set()  # 'path::Qualified.name' of a function allowed to be longer

# Long module docstrings in modules another piece of work owns while this rule landed.
KNOWN_LONG_DOCS: set[str] = set()  # modules allowed a longer docstring

# What a parser declaration calls: argparse's methods, and the commands' shared option helpers.
ARGPARSE_METHODS = {
    "add_parser",
    "add_subparsers",
    "add_argument",
    "add_argument_group",
    "add_mutually_exclusive_group",
    "set_defaults",
}


def _functions(tree: ast.AST, prefix: str = ""):
    """Yield (qualified name, node) for every function in the tree, nested ones included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield prefix + node.name, node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def _length(node: ast.FunctionDef) -> int:
    return node.end_lineno - node.lineno + 1


def _declares_parser(call: ast.expr) -> bool:
    if not isinstance(call, ast.Call):
        return False
    func = call.func
    if isinstance(func, ast.Attribute):
        return func.attr in ARGPARSE_METHODS
    return isinstance(func, ast.Name) and func.id.startswith("add_") and func.id.endswith("_option")


def _is_argparse_declaration(path: Path, node: ast.FunctionDef) -> bool:
    rel = path.relative_to(HARNESS)
    if rel.parts[0] != "commands" and rel != Path("cli.py"):
        return False
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]  # the docstring
    return bool(body) and all(
        isinstance(stmt, (ast.Expr, ast.Assign)) and _declares_parser(stmt.value) for stmt in body
    )


def _is_numba_kernel(node: ast.FunctionDef) -> bool:
    for deco in node.decorator_list:
        target = deco.func if isinstance(deco, ast.Call) else deco
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in {"njit", "jit"}:
            return True
    return False


def long_functions(root: Path = HARNESS) -> list[tuple[str, str, int]]:
    """Every function under root longer than MAX_LINES: (key, file:line, length), longest first.

    The key is 'path::Qualified.name', as KNOWN_LONG spells it.
    """
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = path.relative_to(REPO).as_posix()
        for name, node in _functions(tree):
            if _length(node) <= MAX_LINES:
                continue
            if _is_numba_kernel(node) or _is_argparse_declaration(path, node):
                continue
            found.append((f"{rel}::{name}", f"{rel}:{node.lineno}", _length(node)))
    return sorted(found, key=lambda row: -row[2])


def test_no_function_is_longer_than_sixty_lines():
    offenders = [row for row in long_functions() if row[0] not in KNOWN_LONG]
    assert not offenders, f"functions over {MAX_LINES} lines (split them):\n" + "\n".join(
        f"  {where} {key.split('::')[1]}: {length} lines" for key, where, length in offenders
    )


def test_known_long_functions_are_still_long():
    """An entry of KNOWN_LONG whose function was split, renamed or removed is stale."""
    still = {row[0] for row in long_functions()}
    assert still >= KNOWN_LONG, f"stale KNOWN_LONG entries: {sorted(KNOWN_LONG - still)}"


def test_the_rules_exempt_exactly_argparse_declarations_and_numba_kernels(tmp_path):
    """The two exemptions are rules on the code's shape: check each against a made-up module."""
    filler = "\n".join(f"    p.add_argument('--o{i}')" for i in range(MAX_LINES))
    kernel = "\n".join(f"    x += {i}" for i in range(MAX_LINES))
    source = (
        f"def add_parser(sub):\n    p = sub.add_parser('x')\n{filler}\n"
        f"def run(args):\n    p = args\n{filler}\n    return 0\n"
        f"@numba.njit(cache=True)\ndef _kernel(x):\n{kernel}\n    return x\n"
        f"def _plain(x):\n{kernel}\n    return x\n"
    )
    tree = ast.parse(source)
    where = HARNESS / "commands" / "made_up.py"
    exempt = {
        name: _is_numba_kernel(node) or _is_argparse_declaration(where, node)
        for name, node in _functions(tree)
    }
    assert exempt == {"add_parser": True, "run": False, "_kernel": True, "_plain": False}
    # the same declaration outside harness/commands/ is not exempt
    assert not _is_argparse_declaration(HARNESS / "suite" / "made_up.py", tree.body[0])


def module_docstrings(root: Path = HARNESS) -> dict[str, int | None]:
    """Every module under root: its docstring's length in source lines (None: it has none)."""
    found: dict[str, int | None] = {}
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        first = tree.body[0] if tree.body else None
        has = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
        has = has and isinstance(first.value.value, str)
        length = first.end_lineno - first.lineno + 1 if has else None
        found[path.relative_to(REPO).as_posix()] = length
    return found


def test_every_module_says_what_it_holds_in_at_most_ten_lines():
    docs = module_docstrings()
    missing = [path for path, n in docs.items() if n is None]
    long = [
        f"  {path}: {n} lines"
        for path, n in docs.items()
        if n is not None and n > MAX_DOC_LINES and path not in KNOWN_LONG_DOCS
    ]
    assert not missing, f"modules without a docstring: {missing}"
    assert not long, (
        f"module docstrings over {MAX_DOC_LINES} lines (keep what the module holds, move the "
        f"design notes to docs/design-notes.md):\n" + "\n".join(long)
    )


def test_known_long_docstrings_are_still_long():
    docs = module_docstrings()
    stale = sorted(p for p in KNOWN_LONG_DOCS if (docs.get(p) or 0) <= MAX_DOC_LINES)
    assert not stale, f"stale KNOWN_LONG_DOCS entries: {stale}"


def test_each_design_note_names_a_module_that_exists():
    """docs/design-notes.md has one section per module, headed by its dotted name."""
    notes = (REPO / "docs" / "design-notes.md").read_text(encoding="utf-8")
    named = [line[4:-1] for line in notes.splitlines() if line.startswith("## `")]
    modules = {
        ".".join(Path(path).with_suffix("").parts).removesuffix(".__init__")
        for path in module_docstrings()
    }
    assert named and not [m for m in named if m not in modules], named
