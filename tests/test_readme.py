"""The README's examples run: its searcher keeps the contract, its commands exist."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from harness.cli import build_parser
from harness.registry.registry import load_registry
from harness.testing import check_searcher

README = Path(__file__).parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_searcher_registers_and_keeps_the_contract(tmp_path, monkeypatch):
    (block,) = [b for b in python_blocks() if "register_searchers" in b]
    (tmp_path / "my_searchers.py").write_text(block)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_searchers", None)
    registry = load_registry(["my_searchers"])
    reg = registry.get("searcher", "coin-flip")
    assert reg.description.startswith("Random neighbour walk")
    check_searcher(reg.factory, {"steps": 3})


def test_readme_commands_are_real_subcommands():
    text = README.read_text()
    shell = "\n".join(re.findall(r"```bash\n(.*?)```", text, flags=re.S))
    used = set(re.findall(r"(?:^|&& )hillbench (?:--plugin \S+ )?([a-z]+)", shell, flags=re.M))
    used |= set(re.findall(r"`hillbench (?:--plugin \S+ )?([a-z]+)", text))
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert used, "no hillbench commands found in README"
    missing = used - set(sub.choices)
    assert not missing, f"README mentions hillbench subcommands that do not exist: {missing}"


def test_readme_notebook_example_runs(monkeypatch, tmp_path):
    (block,) = [b for b in python_blocks() if "from harness.api import Session" in b]
    monkeypatch.chdir(tmp_path)  # any folder: the example finds its scenario by itself
    monkeypatch.setenv("HILLBENCH_CACHE", str(tmp_path / "cache"))
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    result, parts = scope["result"], scope["parts"]
    assert result.targets["global"].cycles is not None
    assert result.best_cost == parts.table.minimum
    assert scope["paths"].shape[0] == 8 and scope["costs"].shape == (8,)


def test_readme_searcher_option_steps_changes_the_walk(tmp_path, monkeypatch):
    """The example's one option does something: a restart every `steps` moves."""
    import numpy as np

    from harness.space import ControlSpace

    (block,) = [b for b in python_blocks() if "register_searchers" in b]
    (tmp_path / "my_searchers.py").write_text(block)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("my_searchers", None)
    factory = load_registry(["my_searchers"]).get("searcher", "coin-flip").factory
    space = ControlSpace(ndim=3, ndiv=6)

    def walk(steps: int) -> list:
        s = factory(space, np.random.default_rng(1), steps=steps)
        asked = []
        for _ in range(6):
            batch = s.ask()
            asked.append(batch.tolist())
            s.tell(batch, np.zeros(len(batch)))
        return asked

    assert walk(1000) == walk(1000)
    assert walk(2) != walk(1000)  # restarts at moves 2, 4, 6 change where it walks
