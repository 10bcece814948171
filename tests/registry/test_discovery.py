"""Plugin discovery for real: temporary ``*.dist-info`` directories on ``sys.path``.

Each test writes a plugin module and a distribution's metadata (``METADATA`` and
``entry_points.txt``) into its own temporary directory, puts that directory on
``sys.path`` and loads the registry the way ``hillbench`` does.
"""

from __future__ import annotations

import re
import uuid
from pathlib import Path

import pytest

from harness import PluginError, load_registry
from harness.cli import main
from harness.registry.registry import build, check_options
from harness.scenario import ScenarioError, load_suite

SEARCHER = '''
import numpy as np
from harness import BaseSearcher, hookimpl


class Walk(BaseSearcher):
    """A test walk: random configurations, one at a time."""

    def __init__(self, space, rng, *, step: int = 1, member: str = "-"):
        super().__init__(space, rng)
        self.step, self.member = step, member

    def ask(self):
        return self.space.sample(self.rng, 1)

    def tell(self, batch, costs):
        pass
'''


def _unique(stem: str) -> str:
    return f"{stem}_{uuid.uuid4().hex[:8]}"


def make_dist(
    root: Path, dist: str, version: str, entry_points: dict[str, str], modules: dict[str, str]
) -> None:
    """Write modules and a ``<dist>-<version>.dist-info`` with the given entry points."""
    for name, source in modules.items():
        (root / f"{name}.py").write_text(source)
    info = root / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "\n".join(f"{k} = {v}" for k, v in entry_points.items())
    (info / "entry_points.txt").write_text(f"[hillbench]\n{lines}\n")


def registering(kind: str, *names: str, extra: str = "") -> str:
    regs = "\n".join(f"    register({n!r}, Walk)" for n in names)
    return f"{SEARCHER}\n{extra}\n@hookimpl\ndef register_{kind}s(register):\n{regs}\n"


@pytest.fixture
def site(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv("HILLBENCH_PLUGINS", raising=False)
    return tmp_path


def test_an_installed_distribution_is_discovered_with_its_name_and_version(site, capsys):
    mod, name = _unique("hb_walk"), _unique("walk")
    make_dist(site, "walk-dist", "0.3", {"walker": mod}, {mod: registering("searcher", name)})
    reg = load_registry().get("searcher", name)
    assert (reg.plugin, reg.distribution, reg.version) == ("walker", "walk-dist", "0.3")
    assert reg.description == "A test walk: random configurations, one at a time."
    assert main(["plugins"]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if name in ln)
    assert re.match(rf"searcher +{name} +walker +walk-dist +0\.3 +A test walk", row)


def test_the_built_ins_come_through_the_same_entry_point_group():
    registry = load_registry()
    for reg in registry.all():
        if reg.name in ("rrhc", "grid-refinement", "random", "tabu", "bowl-cosine", "identity"):
            assert reg.distribution == "hillbench", reg


def test_a_name_registered_twice_names_both_plugins(site):
    a, b, name = _unique("hb_a"), _unique("hb_b"), _unique("clash")
    make_dist(site, "dist-a", "0.1", {"plug-a": a}, {a: registering("searcher", name)})
    make_dist(site, "dist-b", "0.2", {"plug-b": b}, {b: registering("searcher", name)})
    with pytest.raises(PluginError) as info:
        load_registry()
    msg = str(info.value)
    both = {"plug-a (from dist-a 0.1)", "plug-b (from dist-b 0.2)"}
    m = re.fullmatch(rf"searcher '{name}' is registered twice: by (.+) and by (.+)", msg)
    assert m and {m.group(1), m.group(2)} == both, msg


def test_a_clash_with_a_built_in_names_the_built_in(site):
    mod = _unique("hb_rrhc")
    make_dist(site, "shadow", "1.0", {"shadow": mod}, {mod: registering("searcher", "rrhc")})
    with pytest.raises(
        PluginError,
        match=r"searcher 'rrhc' is registered twice: by .*hillbench.* and by shadow \(from shadow 1\.0\)|by shadow \(from shadow 1\.0\) and by rrhc",
    ):
        load_registry()


def test_an_import_error_names_the_plugin_module_and_distribution(site):
    mod = _unique("hb_broken")
    make_dist(site, "broken-dist", "0.1", {"broken": mod}, {mod: "import numpyy\n"})
    with pytest.raises(PluginError) as info:
        load_registry()
    assert str(info.value) == (
        f"cannot load plugin 'broken' = '{mod}' (from broken-dist 0.1): No module named 'numpyy'"
    )
    assert isinstance(info.value.__cause__, ModuleNotFoundError)


def test_a_hook_that_raises_is_wrapped_with_the_plugin_name(site):
    mod = _unique("hb_raises")
    source = (
        "from harness import hookimpl\n"
        "@hookimpl\n"
        "def register_heuristics(register):\n"
        "    raise RuntimeError('no licence file')\n"
    )
    make_dist(site, "raises", "0.1", {"raiser": mod}, {mod: source})
    with pytest.raises(PluginError) as info:
        load_registry()
    where = f"{site / (mod + '.py')}:4"  # the plugin's own line
    assert str(info.value) == (
        f"plugin 'raiser': register_heuristics raised RuntimeError: no licence file (at {where})"
    )
    assert isinstance(info.value.__cause__, RuntimeError)


def test_plugin_option_on_the_command_line(site, capsys):
    mod, name = _unique("hb_cli"), _unique("cli-walk")
    (site / f"{mod}.py").write_text(registering("searcher", name))
    assert main(["--plugin", mod, "plugins"]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if name in ln)
    assert re.match(rf"searcher +{name} +{mod} +- +- +A test walk", row)
    assert name not in load_registry().names("searcher")  # only when named


def test_plugins_from_the_environment(site, monkeypatch):
    m1, m2 = _unique("hb_env1"), _unique("hb_env2")
    (site / f"{m1}.py").write_text(registering("searcher", "env-one"))
    (site / f"{m2}.py").write_text(registering("searcher", "env-two"))
    monkeypatch.setenv("HILLBENCH_PLUGINS", f"{m1}, {m2}")
    registry = load_registry()
    assert registry.get("searcher", "env-one").plugin == m1
    assert registry.get("searcher", "env-two").plugin == m2


def test_a_module_named_twice_loads_once(site, monkeypatch):
    mod, name = _unique("hb_twice"), _unique("twice")
    make_dist(site, "twice", "0.1", {"twice": mod}, {mod: registering("searcher", name)})
    monkeypatch.setenv("HILLBENCH_PLUGINS", mod)
    registry = load_registry([mod])
    assert registry.get("searcher", name).distribution == "twice"


def test_unknown_options_list_the_accepted_ones(registry, tmp_path):
    reg = registry.get("searcher", "rrhc")
    with pytest.raises(PluginError) as info:
        check_options(reg, {"neighborhood": "full"})
    assert str(info.value) == (
        "searcher 'rrhc' has no option 'neighborhood'; accepted: neighbourhood, memory, warm_start"
    )
    with pytest.raises(
        PluginError, match="has no option 'neighborhood'; accepted: neighbourhood, memory"
    ):
        build(reg, None, None, neighborhood="full")
    path = tmp_path / "bad.toml"
    path.write_text(
        '[[scenario]]\nname = "x"\nspace = { ndim = 2, ndiv = 2 }\nsimulator = "identity"\n'
        'heuristic = "bowl-cosine"\ntargets = [0.0]\nbudget = 10\n'
        'searchers = [{ name = "tabu", tenur = 3 }]\n'
    )
    with pytest.raises(ScenarioError) as info:
        load_suite(path, registry)
    assert str(info.value) == (
        f"{path}:8: searchers: searcher 'tabu' has no option 'tenur'; "
        "accepted: tenure, patience, neighbourhood"
    )


# ------------------------------------------------------------------------ families

FAMILY = (
    SEARCHER
    + '''

class Family(Walk):
    """A test family: fam:<member>."""

    @classmethod
    def members(cls):
        return ["alpha", "beta", "gamma"] + [f"m{i}" for i in range(20)]


class Open(Walk):
    """A family that does not list its members."""


class NoMember(BaseSearcher):
    def __init__(self, space, rng, *, step: int = 1):
        super().__init__(space, rng)
'''
)


@pytest.fixture
def family(site):
    mod = _unique("hb_family")
    source = FAMILY + "\n@hookimpl\ndef register_searchers(register):\n"
    source += "    register('fam:*', Family)\n    register('open:*', Open)\n"
    make_dist(site, "fam-dist", "2.0", {"fam": mod}, {mod: source})
    return load_registry()


def test_a_family_resolves_members_and_passes_the_name_in(family):
    from harness.space import ControlSpace

    reg = family.get("searcher", "fam:beta")
    assert (reg.name, reg.member, reg.distribution) == ("fam:beta", "beta", "fam-dist")
    searcher = build(reg, ControlSpace(2, 2), None, step=3)
    assert (searcher.member, searcher.step) == ("beta", 3)
    assert (
        build(family.get("searcher", "open:anything"), ControlSpace(1, 1), None).member
        == "anything"
    )


def test_an_unknown_member_lists_close_and_available_ones(family):
    with pytest.raises(PluginError) as info:
        family.get("searcher", "fam:betta")
    msg = str(info.value)
    assert msg.startswith(
        "unknown searcher 'fam:betta': family 'fam:*' has no member 'betta'; available: fam:beta, "
    )
    assert msg.endswith("(and 15 more)")
    with pytest.raises(PluginError, match="family 'fam:\\*' has an empty member"):
        family.get("searcher", "fam:")
    with pytest.raises(PluginError, match="unknown searcher 'nofam:x'; available: .*fam:\\*"):
        family.get("searcher", "nofam:x")


def test_member_is_not_an_option_and_a_family_is_not_buildable(family):
    from harness.space import ControlSpace

    with pytest.raises(PluginError, match="'member' comes from the name .*; accepted: step"):
        check_options(family.get("searcher", "fam:alpha"), {"member": "x"})
    with pytest.raises(PluginError, match="has no option 'stepp'; accepted: step"):
        check_options(family.get("searcher", "fam:alpha"), {"stepp": 1})
    with pytest.raises(PluginError, match="is a family; name a member, e.g. fam:<member>"):
        build(family.get("searcher", "fam:*"), ControlSpace(1, 1), None)


def test_a_family_factory_must_take_member(site):
    mod = _unique("hb_nomember")
    source = (
        FAMILY + "\n@hookimpl\ndef register_searchers(register):\n    register('bad:*', NoMember)\n"
    )
    make_dist(site, "nomember", "0.1", {"nomember": mod}, {mod: source})
    with pytest.raises(
        PluginError, match="family 'bad:\\*' whose factory takes no keyword 'member'"
    ):
        load_registry()


def test_scenarios_and_the_listing_know_families(family, tmp_path, capsys, monkeypatch):
    path = tmp_path / "fam.toml"
    body = (
        '[[scenario]]\nname = "x"\nspace = { ndim = 2, ndiv = 2 }\nsimulator = "identity"\n'
        'heuristic = "bowl-cosine"\ntargets = [0.0]\nbudget = 10\n'
        'searchers = ["fam:alpha", { name = "fam:m3", step = 2 }]\n'
    )
    path.write_text(body)
    suite = load_suite(path, family)
    assert [c.name for c in suite.cells[0][1]] == ["fam:alpha", "fam:m3"]
    path.write_text(body.replace("fam:alpha", "fam:zeta"))
    with pytest.raises(
        ScenarioError,
        match=rf"{re.escape(str(path))}:8: searchers: unknown searcher 'fam:zeta': family 'fam:\*' has no member 'zeta'",
    ):
        load_suite(path, family)
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^searcher +fam:\* +fam +fam-dist +2\.0 +A test family", out, re.M)


def test_a_family_whose_dependency_is_missing_accepts_names_and_fails_at_build(site):
    from harness.space import ControlSpace

    mod = _unique("hb_optional")
    source = FAMILY + (
        "\nclass Optional(Walk):\n"
        "    '''Needs a package that is not installed.'''\n"
        "    @classmethod\n"
        "    def members(cls):\n"
        "        import not_installed_pkg  # noqa: F401\n"
        "    def __init__(self, space, rng, *, member):\n"
        "        raise ImportError('not_installed_pkg is missing; pip install it')\n"
        "\n@hookimpl\ndef register_searchers(register):\n    register('opt:*', Optional)\n"
    )
    make_dist(site, "optional", "0.1", {"optional": mod}, {mod: source})
    registry = load_registry()
    reg = registry.get("searcher", "opt:Anything")
    with pytest.raises(
        PluginError, match="failed to build: ImportError: not_installed_pkg is missing"
    ):
        build(reg, ControlSpace(1, 1), None)
