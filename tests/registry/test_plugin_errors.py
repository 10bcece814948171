from __future__ import annotations

import pytest

from harness import PluginError, load_registry
from harness.registry.registry import plugin_call


@pytest.mark.parametrize(
    "source, message",
    [
        (
            "from harness import hookimpl\n@hookimpl\ndef register_searcher(register):\n    pass\n",
            r"plugin 'hb_bad_\w+' = 'hb_bad_\w+' has a bad hook: unknown hook 'register_searcher'.*"
            r"the hooks are register_searchers, register_heuristics",
        ),
        (
            "from harness import hookimpl\n@hookimpl\ndef register_searchers(reg):\n    pass\n",
            r"(?s)has a bad hook: .*\{'reg'\} are declared in the hookimpl",
        ),
    ],
    ids=["misspelled-hook", "wrong-argument"],
)
def test_bad_hooks_are_errors_naming_the_plugin(tmp_path, monkeypatch, source, message, request):
    name = "hb_bad_" + request.node.callspec.id.replace("-", "_")
    (tmp_path / f"{name}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PluginError, match=message):
        load_registry([name])


def _ask():
    raise KeyError(3)  # the line the message must name


def test_a_plugin_call_that_raises_names_the_plugin_its_method_and_its_line():
    with pytest.raises(PluginError) as info:
        plugin_call("searcher 'x' ask()", _ask, kind="searcher")
    line = _ask.__code__.co_firstlineno + 1
    assert str(info.value) == f"searcher 'x' ask() raised KeyError: 3 (at {__file__}:{line})"
    assert info.value.plugin_kind == "searcher"
    assert isinstance(info.value.__cause__, KeyError)
    with pytest.raises(PluginError, match=r"^h 'y' failed to build: KeyError: 3$"):
        plugin_call("h 'y'", _ask, fails="failed to build:", at=False)


def test_a_plugin_call_passes_its_arguments_and_lets_some_errors_through():
    assert plugin_call("f", divmod, 7, 2) == (3, 1)
    own = PluginError("searcher 'z' asked [9], outside the space")
    with pytest.raises(PluginError) as info:  # it names its plugin already: kept as it is
        plugin_call("searcher 'x' ask()", _raise, own)
    assert info.value is own
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C (and the harness's time limit) pass
        plugin_call("searcher 'x' ask()", _raise, KeyboardInterrupt())


def _raise(err: BaseException):
    raise err
