"""docs/plugins.md documents every hook and protocol method with the code's exact signature.

The reference is read from headings of the form ``### `Name.method(params) -> ret` `` and
compared with ``inspect.signature`` of the code. A hook or protocol method added to the
code without a reference entry, an entry whose signature differs, and an entry for
something that no longer exists all fail, naming the entry and both signatures.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import typing
from pathlib import Path

import pytest

from harness import hookspecs, protocols, testing
from harness.space import ControlSpace

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"
HEADING = re.compile(r"^#{2,5} `(?P<sig>[A-Za-z_][\w.]*(?:\(.*\))?(?: -> .+)?)`\s*$")


def _annotation(ann) -> str:
    if isinstance(ann, typing.ForwardRef):
        return ann.__forward_arg__
    if isinstance(ann, str):
        return ann
    return inspect.formatannotation(ann)


def _param(p: inspect.Parameter, factories: dict[str, str]) -> str:
    text = p.name
    if p.kind is inspect.Parameter.VAR_POSITIONAL:
        text = "*" + text
    elif p.kind is inspect.Parameter.VAR_KEYWORD:
        text = "**" + text
    if p.annotation is not inspect.Parameter.empty:
        text += f": {_annotation(p.annotation)}"
    if p.default is not inspect.Parameter.empty:
        if p.name in factories:
            default = f"field(default_factory={factories[p.name]})"
        else:
            default = repr(p.default)
        text += f" = {default}" if p.annotation is not inspect.Parameter.empty else f"={default}"
    return text


def signature_text(qualname: str, obj) -> str:
    """``qualname(params) -> ret`` as the docs write it (annotations unquoted)."""
    factories = {}
    if dataclasses.is_dataclass(obj):
        factories = {
            f.name: f.default_factory.__name__
            for f in dataclasses.fields(obj)
            if f.default_factory is not dataclasses.MISSING
        }
    sig = inspect.signature(obj)
    params = list(sig.parameters.values())
    parts, saw_kw_only = [], False
    for p in params:
        if p.kind is inspect.Parameter.KEYWORD_ONLY and not saw_kw_only:
            parts.append("*")
            saw_kw_only = True
        if p.kind is inspect.Parameter.VAR_POSITIONAL:
            saw_kw_only = True
        parts.append(_param(p, factories))
    text = f"{qualname}({', '.join(parts)})"
    if not inspect.isclass(obj) and sig.return_annotation is not inspect.Signature.empty:
        text += f" -> {_annotation(sig.return_annotation)}"
    return text


def _own_methods(cls) -> list[str]:
    return [
        name
        for name, value in vars(cls).items()
        if inspect.isfunction(value) and not name.startswith("_")
    ]


def reference() -> dict[str, str]:
    """Every name the reference must document, with its signature from the code."""
    out: dict[str, str] = {}
    for name, fn in vars(hookspecs).items():
        if inspect.isfunction(fn) and hasattr(fn, "hillbench_spec"):
            out[name] = signature_text(name, fn)
    p = protocols
    for cls in (p.Searcher, p.Heuristic, p.Simulator, p.BaseSearcher):
        for meth in _own_methods(cls):
            q = f"{cls.__name__}.{meth}"
            out[q] = signature_text(q, getattr(cls, meth))
    for cls in (p.BaseSearcher, p.Event, p.Rollout, p.ExactRun, ControlSpace):
        out[cls.__name__] = signature_text(cls.__name__, cls)
    for meth in _own_methods(ControlSpace):
        q = f"ControlSpace.{meth}"
        out[q] = signature_text(q, getattr(ControlSpace, meth))
    for name in (
        "check_searcher",
        "check_lookahead",
        "check_heuristic",
        "check_simulator",
        "check_world",
        "run_contract",
        "space_strategy",
    ):
        q = f"harness.testing.{name}"
        out[q] = signature_text(q, getattr(testing, name))
    return out


def documented() -> dict[str, str]:
    out = {}
    for line in DOC.read_text().splitlines():
        m = HEADING.match(line)
        if m:
            sig = m.group("sig")
            out[sig.split("(", 1)[0].split(" -> ", 1)[0]] = sig
    return out


def test_the_reference_exists_and_has_entries():
    docs = documented()
    assert DOC.exists()
    assert len(docs) >= 20, f"only {len(docs)} reference headings found in {DOC}"


@pytest.mark.parametrize("name", sorted(reference()))
def test_every_hook_and_protocol_method_is_documented_exactly(name):
    code = reference()[name]
    docs = documented()
    assert name in docs, f"{DOC.name} has no reference entry for {name}; add a heading ### `{code}`"
    assert docs[name] == code, (
        f"{DOC.name} documents {name} as\n    {docs[name]}\nbut the code says\n    {code}"
    )


def test_no_stale_entries():
    code = reference()
    stale = sorted(set(documented()) - set(code))
    assert not stale, f"{DOC.name} documents names the code does not have: {stale}"


def test_the_normaliser_sees_a_changed_signature():
    """Guards the test itself: a renamed parameter must change the text it compares."""

    def tell(self, batch: np.ndarray, costz: np.ndarray) -> None: ...  # noqa: F821

    assert signature_text("Searcher.tell", tell) != reference()["Searcher.tell"]


def test_event_kinds_are_all_described():
    text = DOC.read_text()
    for kind in protocols.EVENT_KINDS:
        assert f"`{kind}`" in text, f"{DOC.name} does not describe the event kind {kind!r}"


def test_the_documented_example_is_the_shipped_example():
    """The complete example on the page is, byte for byte, the example package's module."""
    root = DOC.parents[1]
    blocks = re.findall(r"```python\n# (examples/\S+)\n(.*?)```", DOC.read_text(), re.S)
    assert blocks, f"{DOC.name} shows no example file (a python block starting with its path)"
    for path, body in blocks:
        assert (root / path).read_text() == body, (
            f"{DOC.name} shows {path} differently from the file"
        )
