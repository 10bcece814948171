"""The harness's import graph, read from the source, has no cycle.

Every ``import`` counts, at module level or inside a function (a lazy import is still a
dependency), and so does one under ``if TYPE_CHECKING:``; only ``harness.*`` modules are nodes.
``from package import name`` points at the submodule ``package.name`` when there is one, else
at the package (its ``__init__``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import harness

ROOT = Path(harness.__file__).resolve().parent


def harness_modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> source file, for every module of the package at ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = ["harness", *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The ``harness`` modules that module ``name`` imports anywhere in its file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            targets = [
                f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                for alias in node.names
            ]
        else:
            continue
        for target in targets:
            while target and target not in modules:  # `import harness.x.y` names harness.x.y
                target = target.rpartition(".")[0]
            if target.startswith("harness") and target != name:
                found.add(target)
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    modules = harness_modules(root)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_the_harness_has_no_import_cycle():
    found = cycles(import_graph())
    assert not found, "import cycles (function-level imports included): " + "; ".join(
        " <-> ".join(c) for c in found
    )


def test_the_graph_sees_function_level_and_relative_imports(tmp_path):
    """The checker itself: a lazy import inside a function and a relative import make edges,
    and a cycle through them is reported."""
    pkg = tmp_path / "harness"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from harness.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("from ..c import thing\n")
    (pkg / "c.py").write_text("import os\nimport harness.a\n")
    graph = import_graph(pkg)
    assert graph["harness.a"] == {"harness.sub.b"}
    assert graph["harness.sub.b"] == {"harness.c"}
    assert graph["harness.c"] == {"harness.a"}
    assert cycles(graph) == [["harness.a", "harness.c", "harness.sub.b"]]
    (pkg / "c.py").write_text("import os\n")
    assert cycles(import_graph(pkg)) == []


# -- the floors: each module imports only from its own floor or the floors below it --------

#: module (or package prefix) -> floor; the longest matching prefix decides
LAYERS: dict[str, int] = {
    # 0: the vocabulary every floor speaks, and the plugin API's protocols
    **dict.fromkeys(
        [
            "harness._moved",
            "harness.errors",
            "harness.usertext",
            "harness.bounds",
            "harness.hookspecs",
            "harness.protocols",
            "harness.space",
            "harness.scene",
            "harness.arcs",
            "harness.distance_field",
            "harness.specs",
            "harness.results",
            "harness.stepper",
        ],
        0,
    ),
    # 1: plugin discovery, and the plugin author's face (it re-exports the registry)
    "harness": 1,
    "harness.registry": 1,
    # 2: what makes a number
    "harness.engine": 2,
    # 3: where results and recordings go
    "harness.store": 3,
    "harness.recording": 3,
    # 4: running suites, and reporting on them
    "harness.suite": 4,
    "harness.report": 4,
    # 5: scenario files read and validated, and the plugin author's contract kit
    "harness.scenario": 5,
    "harness.testing": 5,
    # 6: the faces: Python and the command line
    "harness.api": 6,
    "harness.cli": 6,
    "harness.commands": 6,
}


def floor_of(module: str) -> tuple[str, int]:
    """The LAYERS entry that decides ``module``'s floor: ``(prefix, floor)``."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in LAYERS:
            return prefix, LAYERS[prefix]
    raise KeyError(f"{module} has no floor: add it (or its package) to LAYERS")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a module on a higher floor, or of a sibling package on the same floor
    (store and recording, suite and report, know nothing of each other)."""
    bad = []
    for module, targets in sorted(graph.items()):
        if module == "harness":  # the plugin author's face re-exports from below
            continue
        home, floor = floor_of(module)
        for target in sorted(targets):
            there, level = floor_of(target)
            if level > floor or (level == floor and floor in (3, 4, 5) and there != home):
                bad.append(f"{module} (floor {floor}) imports {target} (floor {level})")
    return bad


def test_every_module_has_a_floor():
    for module in import_graph():
        floor_of(module)


def test_imports_go_downward_only():
    bad = upward_imports(import_graph())
    assert not bad, "imports that go up or across a floor:\n" + "\n".join(bad)


def test_the_floor_check_sees_an_upward_import(tmp_path):
    """The check itself: an engine module importing the store is reported."""
    pkg = tmp_path / "harness"
    for sub in ("engine", "store"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "store" / "database.py").write_text("from harness.engine import trial\n")
    (pkg / "engine" / "trial.py").write_text("import os\n")
    assert upward_imports(import_graph(pkg)) == []
    (pkg / "engine" / "trial.py").write_text("def f():\n    from harness.store import database\n")
    assert upward_imports(import_graph(pkg)) == [
        "harness.engine.trial (floor 2) imports harness.store.database (floor 3)"
    ]


# -- each third-party library has one home ----------------------------------------------------

#: library -> the modules (or packages) that may import it
HOMES: dict[str, tuple[str, ...]] = {
    "rerun": ("harness.recording",),
    "rerun_bindings": ("harness.recording",),
    "matplotlib": ("harness.report.figures",),
    "sqlite3": ("harness.store",),
    # pyarrow: the store's Parquet records, and the column batches Rerun is sent
    "pyarrow": ("harness.store", "harness.recording.columns"),
    "rich": ("harness.suite.progress",),
    "distributed": ("harness.suite.executors",),
    "dask": ("harness.suite.executors",),
    "tomllib": ("harness.scenario",),
}


def libraries_of(path: Path) -> set[str]:
    """The top-level names of every absolute import in ``path``, function-level ones too."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module.split(".")[0])
    return out


def homeless_imports(root: Path = ROOT) -> list[str]:
    bad = []
    for module, path in harness_modules(root).items():
        for lib in sorted(libraries_of(path) & set(HOMES)):
            if not any(module == h or module.startswith(h + ".") for h in HOMES[lib]):
                bad.append(f"{module} imports {lib} (its home: {', '.join(HOMES[lib])})")
    return bad


def test_each_library_has_one_home():
    bad = homeless_imports()
    assert not bad, "\n".join(bad)


def test_the_home_check_sees_a_stray_import(tmp_path):
    pkg = tmp_path / "harness"
    (pkg / "report").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "report" / "__init__.py").write_text("")
    (pkg / "report" / "figures.py").write_text("import matplotlib.pyplot as plt\n")
    assert homeless_imports(pkg) == []
    (pkg / "report" / "stats.py").write_text("def f():\n    import rerun\n")
    assert homeless_imports(pkg) == [
        "harness.report.stats imports rerun (its home: harness.recording)"
    ]


# -- plugins see only the plugin API -------------------------------------------------------------

#: what a plugin may import from the harness: the package and the documented modules
PLUGIN_API = (
    "harness",
    "harness.scene",
    "harness.arcs",
    "harness.distance_field",
    "harness.space",
    "harness.bounds",
    "harness.protocols",
    "harness.errors",
    "harness.testing",
    "harness.stepper",
)
REPO = ROOT.parent


def plugin_imports(roots: list[Path]) -> list[str]:
    """Imports of harness modules outside :data:`PLUGIN_API` in the plugin sources under
    ``roots`` (their tests aside: a test may drive a suite)."""
    bad = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            if "tests" in path.relative_to(root).parts:
                continue
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    names = [node.module]
                elif isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                else:
                    continue
                for name in names:
                    if name.split(".")[0] == "harness" and name not in PLUGIN_API:
                        bad.append(f"{path.relative_to(root.parent)}:{node.lineno} imports {name}")
    return bad


def test_plugins_import_only_the_plugin_api():
    roots = [REPO / "plugins", REPO / "examples" / "hillbench-example-plugin" / "src"]
    bad = plugin_imports([r for r in roots if r.is_dir()])
    assert not bad, "\n".join(bad)


def test_the_plugin_check_sees_an_engine_import(tmp_path):
    (tmp_path / "plugins").mkdir()
    (tmp_path / "plugins" / "mine.py").write_text("from harness import hookimpl\n")
    assert plugin_imports([tmp_path / "plugins"]) == []
    (tmp_path / "plugins" / "mine.py").write_text("from harness.engine.trial import run_trial\n")
    assert plugin_imports([tmp_path / "plugins"]) == [
        "plugins/mine.py:1 imports harness.engine.trial"
    ]


# -- importing harness registers nothing and loads no engine ---------------------------------


def test_import_harness_loads_the_plugin_api_only():
    """What every plugin does, ``import harness``, loads no engine, store, suite, report or
    recording module: nothing is registered by importing it (a drive is dispatched by a call)."""
    import subprocess
    import sys

    code = "import sys, harness; print(sorted(m for m in sys.modules if m.startswith('harness')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = eval(out.stdout)  # a printed list of str
    heavy = [m for m in loaded if floor_of(m)[1] >= 2]
    assert heavy == [], heavy
    assert "harness.registry" in loaded  # the check sees what is loaded
