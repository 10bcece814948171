from __future__ import annotations

import pytest

from harness import PluginError, load_registry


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
