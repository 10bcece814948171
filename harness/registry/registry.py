"""Plugin discovery and the registry of searchers, heuristics, simulators and worlds.

Plugins are modules that implement the hooks in :mod:`harness.hookspecs`, from the
``hillbench`` entry-point group (the built-ins too), ``--plugin MODULE`` and the
``HILLBENCH_PLUGINS`` variable (comma-separated). A ``--plugin`` name is found on
``sys.path``, else in the current folder; a ``.py`` path imports that file (its folder goes
on ``sys.path``, so it may import its siblings).

Design notes: docs/design-notes.md, `harness.registry.registry`.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

import pluggy

from harness import hookspecs
from harness.bounds import check_bounds
from harness.errors import HillbenchError, raised_at
from harness.registry import fingerprints
from harness.usertext import clip

KINDS = ("searcher", "heuristic", "simulator", "world")
_HOOKS = {kind: f"register_{kind}s" for kind in KINDS}
ENTRY_POINT_GROUP = "hillbench"
FAMILY_SUFFIX = ":*"
#: the keyword through which a family factory receives its member name
MEMBER_KEYWORD = "member"
R = TypeVar("R")


class PluginError(HillbenchError):
    """A plugin could not be loaded, registered, built or run.

    ``plugin_kind`` is the kind of plugin at fault (``"searcher"``, ...) when known.
    """

    def __init__(self, message: str, plugin_kind: str | None = None) -> None:
        super().__init__(message)
        self.plugin_kind = plugin_kind


def plugin_call(
    what: str,
    fn: Callable[..., R],
    /,
    *args: Any,
    kind: str | None = None,
    fails: str = "raised",
    at: bool = True,
) -> R:
    """``fn(*args)``, a call into a plugin's code: the one guard around every such call.

    What it raises comes out as a :class:`PluginError` (``kind`` its ``plugin_kind``) saying
    ``<what> <fails> <Type>: <message> (at <file>:<line>)``, e.g. ``searcher 'rrhc' ask()
    raised KeyError: 3 (at /src/my_pkg/search.py:41)``, the exception as its cause; without
    ``at``, no line. A PluginError passes as it is (it names its plugin already), and so does
    what is not an ``Exception``: Ctrl-C and the harness's own time limit.
    """
    try:
        return fn(*args)
    except PluginError:
        raise
    except Exception as err:
        raise plugin_error(what, err, kind, fails, at) from err


def plugin_error(
    what: str, err: Exception, kind: str | None = None, fails: str = "raised", at: bool = True
) -> PluginError:
    """The :class:`PluginError` :func:`plugin_call` raises for ``err``. The loop's calls made
    every round (``ask``, ``tell``, ``pop_events``) spell the ``try`` inline and raise this
    from it: a function call more per round costs batch-of-one searchers about 5%."""
    line = f" (at {raised_at(err)})" if at else ""
    return PluginError(f"{what} {fails} {type(err).__name__}: {err}{line}", kind)


@dataclass(frozen=True)
class Registration:
    """One registered name: what it is and where it came from."""

    kind: str
    name: str
    factory: Callable[..., object]
    plugin: str
    distribution: str | None = None
    version: str | None = None
    member: str | None = None  # for a name resolved through a family: the part after ":"
    module: str | None = None  # the module whose hook registered it

    @property
    def is_family(self) -> bool:
        """Whether this registers a family of names (``prefix:*``)."""
        return self.name.endswith(FAMILY_SUFFIX)

    @property
    def description(self) -> str:
        doc = inspect.getdoc(self.factory) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""

    @property
    def origin(self) -> str:
        if self.distribution:
            return f"{self.plugin} (from {self.distribution} {self.version})"
        return self.plugin


@dataclass
class Registry:
    """Every registered name, by kind."""

    entries: dict[str, dict[str, Registration]] = field(
        default_factory=lambda: {kind: {} for kind in KINDS}
    )
    modules: dict[str, ModuleType] = field(default_factory=dict)
    dists: dict[str, importlib.metadata.Distribution | None] = field(default_factory=dict)
    _fingerprints: dict[tuple, str] = field(default_factory=dict, repr=False)

    def get(self, kind: str, name: str) -> Registration:
        try:
            return self.entries[kind][name]
        except KeyError:
            family = self._family(kind, name)
            if family is not None:
                return family
            close = difflib.get_close_matches(name, self.names(kind), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise PluginError(
                f"unknown {kind} {name!r}; available: {self.available(kind)}{hint} "
                f"(a {kind} of your own: --plugin MODULE, or a `hillbench` entry point)"
            ) from None

    def _family(self, kind: str, name: str) -> Registration | None:
        """Resolve ``prefix:member`` through a registered ``prefix:*`` family, if any."""
        prefix, sep, member = name.partition(":")
        fam = self.entries.get(kind, {}).get(prefix + FAMILY_SUFFIX) if sep else None
        if fam is None:
            return None
        try:
            members = family_members(fam)
        except PluginError as err:
            if not isinstance(err.__cause__, ImportError):
                raise
            members = None  # an optional dependency is missing: building will say which
        if not member or (members is not None and member not in members):
            what = "an empty member" if not member else f"no member {member!r}"
            hint = ""
            if members is not None:
                close = difflib.get_close_matches(member, members, n=3, cutoff=0.6)
                shown = close + [m for m in members if m not in close][: max(0, 8 - len(close))]
                more = len(members) - len(shown)
                hint = "; available: " + ", ".join(f"{prefix}:{m}" for m in shown)
                hint += f" (and {more} more)" if more > 0 else ""
            raise PluginError(f"unknown {kind} {name!r}: family {fam.name!r} has {what}{hint}")
        return dataclasses.replace(fam, name=name, member=member)

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def available(self, kind: str) -> str:
        return ", ".join(self.names(kind)) or "(none)"

    def all(self) -> Iterable[Registration]:
        for kind in KINDS:
            for name in sorted(self.entries[kind]):
                yield self.entries[kind][name]

    def fingerprint(self, kind: str, name: str) -> str:
        """The code behind one registered name (see :mod:`harness.registry.fingerprints`)."""
        reg = self.get(kind, name)
        roots = [m for m in (reg.module, fingerprints.module_of(reg.factory)) if m]
        key = (reg.module, *roots)
        fp = self._fingerprints.get(key)
        if fp is None:
            dist = self.dists.get(reg.module) if reg.module else None
            fp = self._fingerprints[key] = fingerprints.code_fingerprint(
                list(dict.fromkeys(roots)), dist
            )
        return fp

    def trial_code(self, spec) -> dict[str, str | None]:
        """The code a trial's numbers depend on: the harness and its four plugins' fingerprints.

        What :meth:`harness.specs.TrialSpec.identity` and the table cache are keyed by; no
        other plugin counts, so installing an unrelated one changes nothing.
        """
        from harness.space import ControlSpace

        cell = spec.cell
        code = {
            "harness": fingerprints.harness_fingerprint(),
            "searcher": self.fingerprint("searcher", spec.searcher.name),
            **self.cell_code(cell),
        }
        factory = self.get("searcher", spec.searcher.name).factory
        if cell.exact_for(factory, ControlSpace(**cell.space).n_config):
            code["run_length"] = "exact"  # computed, not simulated: other numbers, other key
        plant = (cell.closed_loop or {}).get("plant")
        if plant is not None:  # a closed loop driven on another simulator: its code too
            code["plant"] = self.fingerprint("simulator", plant["name"])
        return code

    def trial_identity(self, spec) -> str:
        """The key a trial's result is stored under: its description and the code behind it."""
        return spec.identity(self.trial_code(spec))

    def cell_code(self, cell) -> dict[str, str | None]:
        """The fingerprints of a cell's world, simulator and heuristic (what a table depends on)."""
        return {
            "world": self.fingerprint("world", cell.world.name) if cell.world else None,
            "simulator": self.fingerprint("simulator", cell.simulator.name),
            "heuristic": self.fingerprint("heuristic", cell.heuristic.name),
        }

    def versions(self) -> dict[str, str]:
        """Distribution versions of every plugin, for provenance (not identities)."""
        out = {}
        for reg in self.all():
            if reg.distribution:
                out[reg.distribution] = reg.version or ""
        return dict(sorted(out.items()))


def _plugin_manager() -> pluggy.PluginManager:
    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    return pm


def _entry_point_modules() -> list[tuple[str, str, importlib.metadata.Distribution | None]]:
    return [
        (ep.name, ep.value, ep.dist)
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    ]


def _env_modules() -> list[str]:
    raw = os.environ.get("HILLBENCH_PLUGINS", "")
    return [part.strip() for part in raw.split(",") if part.strip()]


def load_registry(extra_modules: Iterable[str] = (), entry_points: bool = True) -> Registry:
    """Import every plugin module and collect its registrations.

    ``extra_modules`` are module names (``--plugin``); ``HILLBENCH_PLUGINS`` adds more.
    A module that fails to import, a hook that raises, and a name registered twice
    raise :class:`PluginError` naming the plugin.
    """
    pm = _plugin_manager()
    registry = Registry()
    sources: list[tuple[str, str, importlib.metadata.Distribution | None]] = []
    if entry_points:
        sources.extend(_entry_point_modules())
    for module in [*extra_modules, *_env_modules()]:
        sources.append((module, module, None))
    origins: dict[str, tuple[str, str | None, str | None]] = {}
    for plugin_name, given, distribution in sources:
        _import_plugin(pm, registry, origins, plugin_name, given, distribution)
    _call_hooks(pm, registry, origins)
    return registry


def _import_plugin(pm, registry: Registry, origins: dict, plugin_name: str, given: str,
                   distribution) -> None:  # fmt: skip
    """Import one plugin module and register its hooks with ``pm`` (once per module); its
    origin (plugin name, distribution, version) goes in ``origins``."""
    dist = distribution.metadata["Name"] if distribution is not None else None
    version = distribution.version if distribution is not None else None
    where = f" (from {dist} {version})" if dist else ""
    try:
        module_name = _resolve_module(given)
    except PluginError as err:
        raise PluginError(f"cannot load plugin {plugin_name!r}: {err}") from None
    if module_name in registry.modules:
        return  # the same module named twice (entry point and --plugin) loads once
    try:
        module = importlib.import_module(module_name)
    except (Exception, SystemExit) as err:  # sys.exit() at import must not end hillbench
        what = f"SystemExit({err.code!r})" if isinstance(err, SystemExit) else clip(str(err))
        raise PluginError(
            f"cannot load plugin {plugin_name!r} = {module_name!r}{where}: {what}"
        ) from err
    if given.endswith(".py") and Path(module.__file__ or "").resolve() != Path(given).resolve():
        raise PluginError(
            f"cannot load plugin {given!r}: a module {module_name!r} is already importable "
            f"from {module.__file__}; rename the file"
        )
    registry.modules[module_name] = module
    registry.dists[module_name] = distribution
    try:
        pm.register(module, name=module_name)
        # a hook spelled wrong (register_searcher) would otherwise register nothing, silently
        pm.check_pending()
    except pluggy.PluginValidationError as err:
        raise PluginError(
            f"plugin {plugin_name!r} = {module_name!r}{where} has a bad hook: {err}; "
            f"the hooks are {', '.join(_HOOKS.values())}, each taking (register)"
        ) from err
    origins[module_name] = (plugin_name, dist, version)


def _call_hooks(pm, registry: Registry, origins: dict) -> None:
    """Call every registered module's hooks, kind by kind, adding what they register."""
    for kind in KINDS:
        hook = getattr(pm.hook, _HOOKS[kind])
        for impl in hook.get_hookimpls():
            plugin_name, dist, version = origins[impl.plugin_name]

            def register(
                name: str,
                factory: Callable[..., object],
                *,
                _k=kind,
                _p=plugin_name,
                _d=dist,
                _v=version,
                _m=impl.plugin_name,
            ) -> None:
                _add(registry, Registration(_k, name, factory, _p, _d, _v, module=_m))

            plugin_call(
                f"plugin {plugin_name!r}: {_HOOKS[kind]}", partial(impl.function, register=register)
            )


def _resolve_module(given: str) -> str:
    """The module name to import for a ``--plugin`` value: a name, or a path to a ``.py`` file.

    A name not found on ``sys.path`` is looked up in the current folder (the console script
    does not put it on ``sys.path``, ``python -m`` does). A file's folder goes on ``sys.path``.
    """
    if given.endswith(".py") or os.sep in given:
        path = Path(given).expanduser()
        if path.suffix == ".py" and not path.exists():
            raise PluginError(f"no such file (looked from {Path.cwd()})")
        if path.suffix != ".py" or not path.is_file():
            raise PluginError(f"{given!r} is not a .py file; give a module name or a file path")
        folder = str(path.resolve().parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)
        return path.stem
    if not given.replace(".", "").replace("_", "").isalnum():
        raise PluginError(f"{given!r} is not a module name or a path to a .py file")
    top = given.split(".")[0]
    try:
        found = importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        found = False
    cwd = Path.cwd()
    if not found and ((cwd / f"{top}.py").is_file() or (cwd / top / "__init__.py").is_file()):
        sys.path.append(str(cwd))
    return given


def _add(registry: Registry, reg: Registration) -> None:
    if not isinstance(reg.name, str) or not reg.name:
        raise PluginError(
            f"plugin {reg.plugin!r} registered a {reg.kind} with an empty or non-str name"
        )
    if not callable(reg.factory):
        raise PluginError(
            f"plugin {reg.plugin!r} registered {reg.kind} {reg.name!r} with a non-callable factory"
        )
    if reg.is_family:
        prefix = reg.name[: -len(FAMILY_SUFFIX)]
        if not prefix or ":" in prefix or "*" in prefix:
            raise PluginError(
                f"plugin {reg.plugin!r} registered {reg.kind} family {reg.name!r}; a family "
                f"name is 'prefix:*' with a prefix free of ':' and '*'"
            )
        names, var_kw = accepted_options(reg.factory, _FIXED[reg.kind])
        if MEMBER_KEYWORD not in names and not var_kw:
            raise PluginError(
                f"plugin {reg.plugin!r} registered {reg.kind} family {reg.name!r} whose factory "
                f"takes no keyword {MEMBER_KEYWORD!r}; add it: the member name arrives there"
            )
    existing = registry.entries[reg.kind].get(reg.name)
    if existing is not None:
        raise PluginError(
            f"{reg.kind} {reg.name!r} is registered twice: by {existing.origin} and by {reg.origin}"
        )
    registry.entries[reg.kind][reg.name] = reg


def accepted_options(factory: Callable[..., object], fixed: int) -> tuple[list[str], bool]:
    """Keyword options a factory accepts after its ``fixed`` positional arguments.

    Returns the names and whether it takes ``**kwargs`` (then any option passes).
    """
    target = factory.__init__ if inspect.isclass(factory) else factory
    params = list(inspect.signature(target).parameters.values())
    if inspect.isclass(factory):
        params = params[1:]  # self
    names, var_kw = [], False
    for p in params[fixed:]:
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            var_kw = True
        elif p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD):
            names.append(p.name)
    return names, var_kw


_FIXED = {"searcher": 2, "heuristic": 3, "simulator": 2, "world": 1}


def check_options(reg: Registration, options: dict) -> None:
    """Raise :class:`PluginError` if ``options`` holds a key the factory does not accept."""
    names, var_kw = accepted_options(reg.factory, _FIXED[reg.kind])
    if reg.is_family or reg.member is not None:
        names = [n for n in names if n != MEMBER_KEYWORD]  # set by the name, not an option
        if MEMBER_KEYWORD in options:
            raise PluginError(
                f"{reg.kind} {reg.name!r}: {MEMBER_KEYWORD!r} comes from the name "
                f"({reg.name.partition(':')[0]}:<member>), not an option; "
                f"accepted: {', '.join(names) or '(none)'}",
                reg.kind,
            )
    too_big = check_bounds(reg.kind, reg.name, reg.factory, options)
    if too_big:
        raise PluginError(too_big, reg.kind)
    if var_kw:
        return
    unknown = sorted(set(options) - set(names))
    if unknown:
        accepted = ", ".join(names) or "(none)"
        raise PluginError(
            f"{reg.kind} {reg.name!r} has no option {', '.join(map(repr, unknown))}; "
            f"accepted: {accepted}",
            reg.kind,
        )


def build(reg: Registration, *args, **options):
    """Call a factory, wrapping anything it raises with the plugin's name."""
    check_options(reg, options)
    if reg.member is not None:
        options = {**options, MEMBER_KEYWORD: reg.member}
    elif reg.is_family:
        raise PluginError(
            f"{reg.kind} {reg.name!r} is a family; name a member, e.g. "
            f"{reg.name[: -len(FAMILY_SUFFIX)]}:<member>",
            reg.kind,
        )
    return plugin_call(
        f"{reg.kind} {reg.name!r} ({reg.origin})",
        partial(reg.factory, *args, **options),
        kind=reg.kind,
        fails="failed to build:",
        at=False,  # most often an option refused: the scenario's line is where to fix it
    )


def family_members(reg: Registration) -> list[str] | None:
    """The member names a family accepts, or None when its factory does not say."""
    lister = getattr(reg.factory, "members", None)
    if not callable(lister):
        return None
    return plugin_call(
        f"{reg.kind} family {reg.name!r} ({reg.origin})",
        lambda: [str(m) for m in lister()],
        kind=reg.kind,
        fails="cannot list its members:",
    )
