"""Scenario files: TOML suites turned into validated cells and trials.

Every mistake names the file, the line, the key and the fix, e.g.
``scenarios/wide.toml:12: searchers: unknown searcher 'rrch'; available: grid-refinement, …``.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import re
import tomllib
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from harness.engine.alarm import MAX_TIMEOUT_S
from harness.engine.drive import ClosedLoop, ClosedLoopError, check_parts, parse_closed_loop
from harness.engine.tables import EVALUATIONS, TableError, uses_table
from harness.engine.trial import build_parts
from harness.errors import HillbenchError
from harness.registry.registry import PluginError, Registry, build, check_options
from harness.space import ControlSpace
from harness.specs import DEFAULT_TOL, CellSpec, Component, Suite, Target, TrialSpec
from harness.usertext import clip, control_characters

SUITE_KEYS = {"name", "trials", "seed", "description"}
SCENARIO_KEYS = {
    "name": "a short name for the scenario",
    "description": "free text",
    "space": "{ ndim, ndiv, low, high }",
    "simulator": 'a name or { name = "...", options... }',
    "heuristic": 'a name or { name = "...", options... }',
    "world": 'a name or { name = "...", options... } (optional)',
    "targets": 'a list of costs, "global" or { precision = p } (p above f_opt)',
    "tol": "target tolerance (default 1e-9)",
    "budget": "cycles per trial, or { cycles = N, per_config = x } for min(N, x * n_config)",
    "stop": '"targets" (default) or "budget"',
    "evaluation": '"auto" (default), "direct" or "table"',
    "table_limit": "largest n_config to tabulate (default 2000000)",
    "trial_timeout": "seconds a trial may run before it is stopped and failed (default: none)",
    "run_length": '"simulate" (default), "exact", or { exact_above = N }: computed run lengths',
    "searchers": "a list of names or { name = ..., options... }",
    "sweep": '{ "dotted.key" = [values, ...] }',
    "trials": "trials per cell (overrides [suite] trials)",
    "closed_loop": "{ cycles_per_step = N, execute_segments = 1, max_steps = 200 }: drives",
}
SPACE_KEYS = {"ndim", "ndiv", "low", "high"}
#: the store keeps seeds as 64-bit integers
MAX_SEED = 2**63 - 1
#: the most cycles a trial may be given: its budget is stored as a 64-bit integer
MAX_BUDGET = 2**63 - 1
#: trials per cell: the plan of a suite holds every trial in memory
MAX_TRIALS = 1_000_000
#: cells one scenario's sweep may expand to, and trials one suite may hold
MAX_CELLS = 10_000
MAX_SUITE_TRIALS = 2_000_000


class ScenarioError(HillbenchError):
    """A scenario file is wrong; the message says where and how to fix it."""


@dataclasses.dataclass(frozen=True)
class _Entry:
    """Where one key, or one ``[table]`` header, of a scenario file is."""

    block: int | None  # the [[scenario]] it is in (by position); None: [suite] and the top
    path: tuple[str, ...]  # its key inside that block: ("space", "ndim")
    first: int  # 0-based lines: where it starts and where its value (or table) ends
    last: int


_KEY_PART = re.compile(r"""\s*(?:([A-Za-z0-9_-]+)|"((?:[^"\\]|\\.)*)"|'([^']*)')\s*""")


def _dotted(text: str, pos: int) -> tuple[tuple[str, ...], int]:
    """The dotted key at ``text[pos:]`` (bare, "basic" or 'literal' parts) and where it ends."""
    parts = []
    while m := _KEY_PART.match(text, pos):
        parts.append(next(g for g in m.groups() if g is not None))
        pos = m.end()
        if not text.startswith(".", pos):
            break
        pos += 1
    return tuple(parts), pos


def _scan(line: str, pos: int, depth: int, quote: str | None) -> tuple[int, str | None, int]:
    """Read ``line`` from ``pos`` inside a value: the bracket ``depth`` and the open
    multi-line string (``quote``) after it, and where its code ends (a comment starts)."""
    i = pos
    while i < len(line):
        if quote:  # inside a multi-line string: find its end
            end = line.find(quote, i)
            while end > 0 and quote == '"""' and _escaped(line, end):
                end = line.find(quote, end + 1)
            if end < 0:
                return depth, quote, len(line)
            i, quote = end + 3, None
            continue
        c = line[i]
        if c in "\"'":
            if line.startswith(c * 3, i):
                quote, i = c * 3, i + 3
                continue
            end = line.find(c, i + 1)
            while end > 0 and c == '"' and _escaped(line, end):
                end = line.find(c, end + 1)
            i = len(line) if end < 0 else end + 1
        elif c == "#":
            return depth, None, i
        else:
            depth += (c in "[{") - (c in "]}")
            i += 1
    return depth, quote, len(line)


def _escaped(text: str, at: int) -> bool:
    """Whether ``text[at]`` follows an odd number of backslashes."""
    n = 0
    while at - n - 1 >= 0 and text[at - n - 1] == "\\":
        n += 1
    return n % 2 == 1


def _entries(lines: list[str]) -> tuple[list[_Entry], list[str], list[int], int | None]:
    """Every key and table header of a TOML text with its lines; each line's code (its
    comment cut, strings kept) from its value on; the ``[[scenario]]`` header lines; the
    ``[suite]`` line. tomllib keeps no positions, and a line-by-line regex is fooled by
    subtables (``[scenario.space]``), dotted keys (``space.ndim = 2``) and multi-line values."""
    entries: list[_Entry] = []
    values = [""] * len(lines)
    headers: list[int] = []
    suite_line = None
    block: int | None = None
    table: tuple[str, ...] = ()
    open_table: int | None = None  # the entry of the last [table] header, to end at the next
    depth, quote, start, path = 0, None, 0, ()
    for n, line in enumerate(lines):
        if depth or quote:  # a value that runs on from an earlier line
            depth, quote, end = _scan(line, 0, depth, quote)
            values[n] = line[:end]
        else:
            stripped = line.lstrip()
            at = len(line) - len(stripped)
            if not stripped or stripped.startswith("#"):
                continue
            if stripped.startswith("["):  # a [table] or an [[array of tables]] header
                double = stripped.startswith("[[")
                key, _ = _dotted(line, at + (2 if double else 1))
                if open_table is not None:
                    entries[open_table] = dataclasses.replace(entries[open_table], last=n - 1)
                    open_table = None
                if key == ("scenario",) and double:
                    headers.append(n)
                    block, table = len(headers) - 1, ()
                    continue
                if key[:1] == ("scenario",) and block is not None:
                    table = key[1:]
                else:  # [suite], or a table the file should not have
                    block, table = None, key[1:] if key[:1] == ("suite",) else key
                    if key == ("suite",):
                        suite_line = n
                open_table = len(entries)
                entries.append(_Entry(block, table, n, len(lines) - 1))
                continue
            key, pos = _dotted(line, at)
            if not key or not line.startswith("=", pos):
                continue  # not TOML: tomllib said so already
            path, start = table + key, n
            depth, quote, end = _scan(line, pos + 1, 0, None)
            values[n] = line[pos + 1 : end]
        if not depth and not quote and path:
            entries.append(_Entry(block, path, start, n))
            path = ()
    return entries, values, headers, suite_line


class _Locator:
    """Finds the line of a key in the source text (tomllib keeps no positions)."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.notes: list[str] = []  # what validation adjusted, said by validate and run
        self.lines = text.splitlines()
        self.entries, self.values, self.headers, self.suite_line = _entries(self.lines)

    def _start(self, scenario: int | None) -> int:
        """The 0-based line of a block's header: [[scenario]] number ``scenario``, or [suite]."""
        if scenario is None:
            return self.suite_line if self.suite_line is not None else 0
        return self.headers[scenario] if scenario < len(self.headers) else 0

    def line(self, scenario: int | None, key: str | None = None, needle: str | None = None) -> int:
        """The 1-based line of ``key`` (dotted: ``space.ndim``) in scenario number ``scenario``
        (None: the [suite] table), or of ``needle`` inside that key's value; the key is found
        written inline, as a dotted key or as a [scenario.subtable]. Without either, the
        block's header."""
        mine = [e for e in self.entries if e.block == scenario]
        if key:
            path = tuple(key.split("."))
            for n in range(len(path), 0, -1):  # the key, or the nearest table holding it
                found = [e for e in mine if e.path[:n] == path[:n]]
                if found:
                    break
            if found:
                named = [e for e in found if needle and e.path[n:] == (needle,)]
                if named:  # the needle is a key of the table: [scenario.sweep] "space.ndim" = ..
                    return named[0].first + 1
                spans = sorted({i for e in found for i in range(e.first, e.last + 1)})
                hits = [lambda text: needle in text] if needle else []
                if n < len(path):  # a key inside an inline table: { ndim = 2 }
                    inner = re.escape(path[-1])
                    hits.append(re.compile(rf"(?:^|[{{,\s])[\"']?{inner}[\"']?\s*=").search)
                for hit in hits:
                    for i in spans:
                        if hit(self.values[i]):
                            return i + 1
                return found[0].first + 1
        if needle:
            for e in mine:
                if e.path[:1] != ("description",):
                    for i in range(e.first, e.last + 1):
                        if needle in self.values[i]:
                            return i + 1
        return self._start(scenario) + 1

    def note(self, scenario: int, key: str, message: str) -> None:
        """Something validation adjusted (not an error): said once, with its line."""
        text = f"{self.path}:{self.line(scenario, key)}: {key}: {message}"
        if text not in self.notes:
            self.notes.append(text)

    def error(
        self,
        scenario: int | None,
        key: str | None,
        message: str,
        needle: str | None = None,
        at: str | None = None,
    ) -> ScenarioError:
        """``at`` locates the line by another key than the one named (a sweep entry)."""
        where = f"{self.path}:{self.line(scenario, at or key, needle)}"
        prefix = f"{key}: " if key else ""
        return ScenarioError(f"{where}: {prefix}{message}")


def _component(value: Any, what: str) -> Component:
    if isinstance(value, str):
        return Component(value, {})
    if isinstance(value, dict) and isinstance(value.get("name"), str):
        opts = {k: v for k, v in value.items() if k != "name"}
        return Component(value["name"], opts)
    raise ValueError(f'expected a {what} name or a table with a "name" key, got {value!r}')


def _set_dotted(raw: dict, dotted: str, value: Any) -> None:
    head, *rest = dotted.split(".")
    if not rest:
        raw[head] = value
        return
    node = raw.get(head)
    if isinstance(node, str):  # "identity" -> { name = "identity" }
        node = {"name": node}
    if node is None:
        node = {}
    if not isinstance(node, dict):
        raise ValueError(f"cannot set {dotted!r}: {head!r} is {node!r}, not a table")
    node = dict(node)
    raw[head] = node
    _set_dotted(node, ".".join(rest), value)


def load_suite(
    path: str | Path,
    registry: Registry,
    trials: int | None = None,
    seed: int | None = None,
    trial_timeout: float | None = None,
) -> Suite:
    """Read and validate a scenario file; raise :class:`ScenarioError` naming file and line.

    ``trials``, ``seed`` and ``trial_timeout`` override the file's (``run --trials`` ...).
    """
    path = Path(path)
    _check_overrides(path, trials, seed, trial_timeout)
    text, data = _read(path)
    loc = _Locator(path, text)
    _check_text(data, loc)
    suite = _suite(data, path, loc, trials, seed)
    names: set[str] = set()
    total_trials = 0
    for i, raw in enumerate(_scenario_tables(data, path)):
        cell_trials = _scenario_trials(raw, i, loc, names, suite.trials, trials)
        searchers = _searchers(raw, i, loc, registry)
        sweep = _sweep(raw, i, loc)
        total_trials += math.prod(len(v) for v in sweep.values()) * len(searchers) * cell_trials
        if total_trials > MAX_SUITE_TRIALS:
            raise loc.error(
                i,
                "trials",
                f"the suite would hold {total_trials} trials (cells x searchers x trials), more "
                f"than {MAX_SUITE_TRIALS}; use fewer trials, searchers or sweep values",
            )
        for cellvals, cell_raw in _sweep_cells(raw, sweep, i, loc):
            cell = _cell(cell_raw, cellvals, suite.name, i, _SweptLocator(loc, cellvals), registry)
            if trial_timeout is not None:
                cell = dataclasses.replace(cell, trial_timeout=float(trial_timeout))
            _check_builds(cell, searchers, i, loc, registry)
            suite.cells.append((cell, searchers, cell_trials))
    suite.notes = loc.notes
    return suite


def _check_overrides(
    path: Path, trials: int | None, seed: int | None, trial_timeout: float | None
) -> None:
    """The caller's overrides (``run --trials -2``): named as such, not by a line of the file."""
    for what, value, least, most in (
        ("trials", trials, 1, MAX_TRIALS),
        ("seed", seed, 0, MAX_SEED),
    ):
        if value is not None and (not _is_int(value) or not least <= value <= most):
            raise ScenarioError(
                f"{what} = {value!r} (overriding {path}): must be an integer from {least} to {most}"
            )
    if trial_timeout is not None and not _timeout_ok(trial_timeout):
        raise ScenarioError(
            f"trial timeout = {clip(repr(trial_timeout), 40)} (overriding {path}): must be a "
            f"number of seconds > 0 and at most {MAX_TIMEOUT_S:g} (what every executor's timer "
            f"can hold)"
        )


def _timeout_ok(seconds: Any) -> bool:
    return _is_number(seconds) and 0 < seconds <= MAX_TIMEOUT_S


def _read(path: Path) -> tuple[str, dict]:
    """The file's text and its TOML, refused when unreadable, not UTF-8, not TOML or with nan."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read: {err.strerror}") from err
    except UnicodeDecodeError as err:
        line = path.read_bytes()[: err.start].count(b"\n") + 1
        raise ScenarioError(
            f"{path}:{line}: not UTF-8 text (byte {err.start}); a scenario file is UTF-8 TOML"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    except RecursionError:
        raise ScenarioError(
            f"{path}: nested too deeply to read; a scenario needs a few levels of tables"
        ) from None
    _check_finite(data, path, text)
    return text, data


def _suite(data: dict, path: Path, loc: _Locator, trials: int | None, seed: int | None) -> Suite:
    """The ``[suite]`` table (name, trials, seed; the overrides win), with no cells yet."""
    suite_raw = data.get("suite", {})
    unknown_top = sorted(set(data) - {"suite", "scenario"})
    if unknown_top:
        line = loc.line(None, unknown_top[0])
        raise ScenarioError(
            f"{path}:{line}: unknown top-level key {unknown_top[0]!r}; "
            "a file has a [suite] table and [[scenario]] tables"
        )
    if not isinstance(suite_raw, dict):
        raise loc.error(None, "suite", "must be a table: [suite] with name, trials, seed")
    for key in suite_raw:
        if key not in SUITE_KEYS:
            raise loc.error(
                None, key, f"unknown [suite] key; accepted: {', '.join(sorted(SUITE_KEYS))}"
            )
    name = suite_raw.get("name", path.stem)
    n_trials = suite_raw.get("trials", 10) if trials is None else trials
    suite_seed = suite_raw.get("seed", 0) if seed is None else seed
    if not _is_int(n_trials) or n_trials < 1:
        raise loc.error(None, "trials", f"must be an integer >= 1, got {n_trials!r}")
    if n_trials > MAX_TRIALS:
        raise loc.error(None, "trials", f"at most {MAX_TRIALS} trials per cell, got {n_trials}")
    if not _is_int(suite_seed) or suite_seed < 0:
        raise loc.error(None, "seed", f"must be an integer >= 0, got {suite_seed!r}")
    if suite_seed > MAX_SEED:
        raise loc.error(
            None, "seed", f"at most 2**63 - 1 (stored as a 64-bit integer), got {suite_seed}"
        )
    return Suite(path, str(name), n_trials, suite_seed)


def _check_text(data: dict, loc: _Locator) -> None:
    """No control character (a newline, ESC, a bidi override) in any name, key or value but a
    ``description``'s newlines and tabs: names reach terminals, markup and the report."""

    def walk(value: Any, key: str, scenario: int | None) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(k, f"{key}.{k}".strip(".") if key else str(k), scenario)
                walk(v, f"{key}.{k}" if key else str(k), scenario)
        elif isinstance(value, list):
            for v in value:
                walk(v, key, scenario)
        elif isinstance(value, str):
            text = value.replace("\n", "").replace("\t", "") if key == "description" else value
            found = control_characters(text)
            if found:
                raise loc.error(
                    scenario,
                    key.split(".")[0] or None,
                    f"{clip(repr(value), 80)} holds control characters ({', '.join(found)}); "
                    f"names and values are shown on terminals and in the report: remove them",
                    at=key or None,
                )

    for k, v in data.items():
        if k == "scenario" and isinstance(v, list):
            for i, raw in enumerate(v):
                walk(raw, "", i)
        else:
            walk({k: v} if k != "suite" else v, "" if k == "suite" else "", None)


def _scenario_tables(data: dict, path: Path) -> list[dict]:
    scenarios = data.get("scenario")
    if (
        not scenarios
        or not isinstance(scenarios, list)
        or not all(isinstance(sc, dict) for sc in scenarios)
    ):
        raise ScenarioError(f"{path}: no [[scenario]] tables; add at least one [[scenario]]")
    return scenarios


def _scenario_trials(
    raw: dict, i: int, loc: _Locator, names: set[str], default: int, override: int | None
) -> int:
    """Check the scenario's name (unique: added to ``names``) and keys; its trials per cell:
    the caller's ``override``, else the scenario's, else the suite's ``default``."""
    sname = raw.get("name")
    if not isinstance(sname, str) or not sname:
        raise loc.error(i, None, 'every [[scenario]] needs a name = "..."')
    if sname in names:
        raise loc.error(i, "name", f"scenario name {sname!r} is used twice; names must be unique")
    names.add(sname)
    for key in raw:
        if key not in SCENARIO_KEYS:
            raise loc.error(i, key, f"unknown scenario key; accepted: {', '.join(SCENARIO_KEYS)}")
    cell_trials = raw.get("trials", default) if override is None else override
    if not _is_int(cell_trials) or cell_trials < 1:
        raise loc.error(i, "trials", f"must be an integer >= 1, got {cell_trials!r}")
    if cell_trials > MAX_TRIALS:
        raise loc.error(i, "trials", f"at most {MAX_TRIALS} per cell, got {cell_trials}")
    return cell_trials


def _sweep(raw: dict, i: int, loc: _Locator) -> dict[str, list]:
    """The scenario's ``sweep``, checked: known keys, non-empty lists, at most MAX_CELLS cells."""
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        raise loc.error(i, "sweep", 'must be a table of "dotted.key" = [values]')
    for key, values in sweep.items():
        _check_sweep_key(key, i, loc)
        if not isinstance(values, list) or not values:
            raise loc.error(
                i, key, "a sweep value must be a non-empty list", needle=key, at="sweep"
            )
    n_cells = math.prod(len(values) for values in sweep.values())
    if n_cells > MAX_CELLS:
        raise loc.error(
            i,
            "sweep",
            f"{n_cells} cells (the product of the sweep's lists) is more than {MAX_CELLS}; "
            f"split the scenario or sweep fewer values",
        )
    return sweep


def _sweep_cells(raw: dict, sweep: dict[str, list], i: int, loc: _Locator):
    """Every point of the sweep: its values by dotted key, and the scenario with them set."""
    keys = list(sweep)
    for combo in itertools.product(*(sweep[k] for k in keys)):
        cell_raw = copy.deepcopy({k: v for k, v in raw.items() if k not in ("sweep", "searchers")})
        cellvals = dict(zip(keys, combo, strict=True))
        for key, value in cellvals.items():
            try:
                _set_dotted(cell_raw, key, value)
            except ValueError as err:
                raise loc.error(i, key, str(err), needle=key, at="sweep") from None
        yield cellvals, cell_raw


_NOT_SWEPT = {"name", "description", "searchers", "trials", "sweep"}


class _SweptLocator:
    """Points a cell's errors about a swept key at the sweep line, naming the cell."""

    def __init__(self, loc: _Locator, cellvals: dict) -> None:
        self.loc, self.cellvals = loc, cellvals

    def note(self, scenario: int, key: str, message: str) -> None:
        self.loc.note(scenario, key, message)

    def error(self, scenario, key, message, needle=None, at=None) -> ScenarioError:
        swept = next(
            (
                k
                for k in self.cellvals
                if key and (k == key or k.startswith(key + ".") or key.startswith(k + "."))
            ),
            None,
        )
        if swept is None:
            return self.loc.error(scenario, key, message, needle, at)
        label = ",".join(f"{k}={v}" for k, v in self.cellvals.items())
        return self.loc.error(
            scenario, key, f"{message} (in the cell {label})", needle=swept, at="sweep"
        )


def _check_sweep_key(key: str, i: int, loc: _Locator) -> None:
    head, *rest = key.split(".")
    fix = None
    if head not in SCENARIO_KEYS:
        fix = f"{head!r} is not a scenario key; sweepable: " + ", ".join(
            k for k in SCENARIO_KEYS if k not in _NOT_SWEPT
        )
    elif head in _NOT_SWEPT:
        fix = f"{head!r} cannot be swept: make another [[scenario]] instead"
    elif head == "space" and (len(rest) != 1 or rest[0] not in SPACE_KEYS):
        fix = f"sweep space.<key> with a key of: {', '.join(sorted(SPACE_KEYS))}"
    if fix:
        raise loc.error(i, key, f"unknown sweep key; {fix}", needle=key, at="sweep")


def _check_global_target(cell: CellSpec, parts, i: int, loc: _Locator) -> None:
    """A target "global" needs a minimum: the heuristic's analytic one, or a table; a target
    { precision = p } needs the heuristic's continuous optimum()."""
    if any(t.precision is not None for t in cell.targets) and not callable(
        getattr(parts.heuristic, "optimum", None)
    ):
        raise loc.error(
            i,
            "targets",
            f"{{ precision = p }} is measured from the heuristic's optimum(), which heuristic "
            f'{cell.heuristic.name!r} does not have; use numbers or "global" (in the cell '
            f"{cell.label})",
        )
    if not any(t.value == "global" for t in cell.targets) or cell.closed_loop is not None:
        return
    if callable(getattr(parts.heuristic, "global_minimum", None)):
        return
    if uses_table(cell, parts.heuristic, parts.space.n_config):
        return
    raise loc.error(
        i,
        "targets",
        f'"global" needs the landscape\'s minimum, but heuristic {cell.heuristic.name!r} has '
        f"no global_minimum() and the cell is not tabulated (n_config = "
        f"{parts.space.n_config}, table_limit = {cell.table_limit}, evaluation = "
        f'"{cell.evaluation}"); raise table_limit, or use numeric targets (in the cell '
        f"{cell.label})",
    )


def _check_table_fits(cell: CellSpec, parts, i: int, loc: _Locator) -> None:
    """A cost table this machine cannot hold is refused here, not a MemoryError per trial."""
    from harness.engine.tables import TABLE_ENTRY_BYTES, memory_bytes

    n, ram = parts.space.n_config, memory_bytes()
    if ram is None or not uses_table(cell, parts.heuristic, n) or n * TABLE_ENTRY_BYTES <= ram:
        return
    fits = ram // TABLE_ENTRY_BYTES
    raise loc.error(
        i,
        "table_limit",
        f"a cost table of n_config = {n} configurations needs {n * TABLE_ENTRY_BYTES / 2**30:.0f}"
        f" GiB, more than this machine's {ram / 2**30:.0f} GiB; lower table_limit below {fits}, "
        f'or use evaluation = "direct" (in the cell {cell.label})',
    )


def _check_builds(
    cell: CellSpec, searchers: list[Component], i: int, loc: _Locator, registry: Registry
) -> None:
    """Build every part of the cell once, so a bad option value fails here, with its line.

    The parts are built on the cell's space with a throwaway seed and dropped. A part whose
    optional dependency is missing is left to fail its trials, with the install hint.
    """
    space = None  # set once the world, heuristic and simulator have been built
    for searcher in searchers:
        try:
            if space is None:
                parts = build_parts(TrialSpec(cell, searcher, 0, 0), registry)
                space = parts.space
                if cell.closed_loop is not None:
                    _check_closed_loop(cell, parts, i, loc, registry)
                _check_global_target(cell, parts, i, loc)
                _check_table_fits(cell, parts, i, loc)
            else:  # the rest of the cell is built already: only the searcher is new
                reg = registry.get("searcher", searcher.name)
                build(reg, space, np.random.default_rng(0), **searcher.options)
        except PluginError as err:
            if isinstance(err.__cause__, ImportError):
                continue
            kind = err.plugin_kind or "searcher"  # not said: point at the searchers line
            key = "searchers" if kind == "searcher" else kind
            raise loc.error(
                i,
                key,
                f"{err} (in the cell {cell.label})",
                needle=searcher.name if kind == "searcher" else None,
            ) from None


def _check_closed_loop(cell: CellSpec, parts, i: int, loc: _Locator, registry: Registry) -> None:
    plant = cell.closed_loop.get("plant")
    if plant is not None:  # built like the simulator, so a bad option value fails here
        options = {k: v for k, v in plant.items() if k != "name"}
        try:
            reg = registry.get("simulator", plant["name"])
            plant = (plant["name"], build(reg, parts.space, parts.world, **options))
        except PluginError as err:
            if isinstance(err.__cause__, ImportError):
                return  # an optional dependency: its trials fail with the install hint
            raise loc.error(i, "closed_loop.plant", f"{err} (in the cell {cell.label})") from None
    try:
        check_parts(
            parts.world,
            parts.simulator,
            cell.world.name if cell.world else None,
            cell.simulator.name,
            plant,
        )
    except ClosedLoopError as err:
        raise loc.error(i, err.key, f"{err} (in the cell {cell.label})") from None


def _searchers(raw: dict, i: int, loc: _Locator, registry: Registry) -> list[Component]:
    items = raw.get("searchers")
    if not isinstance(items, list) or not items:
        raise loc.error(
            i,
            "searchers",
            f"list at least one searcher; available: {registry.available('searcher')}",
        )
    out = []
    for item in items:
        try:
            comp = _component(item, "searcher")
        except ValueError as err:
            raise loc.error(i, "searchers", str(err)) from None
        try:
            reg = registry.get("searcher", comp.name)
            check_options(reg, comp.options)
        except PluginError as err:
            raise loc.error(i, "searchers", str(err), needle=f"{comp.name}") from None
        if comp in out:
            raise loc.error(i, "searchers", f"{comp.label} is listed twice", needle=comp.name)
        out.append(comp)
    return out


def _cell(
    raw: dict, cellvals: dict, suite: str, i: int, loc: _Locator, registry: Registry
) -> CellSpec:
    """One point of a scenario's sweep (``raw``, its values set) as a validated cell."""
    space, cs = _space(raw, i, loc)
    comps = _components(raw, i, loc, registry)
    loop = None
    if "closed_loop" in raw:
        loop = _closed_loop(raw, cs.ndim, i, loc)
        loop = _bounded_loop(loop, cs.n_config, i, loc)
        raw = {**raw, "targets": ["global"], "budget": loop.budget}
    cell = CellSpec(
        suite=suite,
        scenario=raw["name"],
        cell=cellvals,
        space=space,
        simulator=comps["simulator"],
        heuristic=comps["heuristic"],
        world=comps["world"],
        targets=_targets(raw, i, loc),
        closed_loop=None if loop is None else loop.describe(),
        **_run_settings(raw, cs.n_config, i, loc),
    )
    try:
        uses_table(cell, n_config=cs.n_config)  # the policy's own check, with file and line
    except TableError as err:
        raise loc.error(i, "evaluation", err.problem) from None
    return cell


def _space(raw: dict, i: int, loc: _Locator) -> tuple[dict, ControlSpace]:
    space = raw.get("space")
    if not isinstance(space, dict):
        raise loc.error(
            i, "space", "required: space = { ndim = 3, ndiv = 6, low = 0.0, high = 1.0 }"
        )
    for key in space:
        if key not in SPACE_KEYS:
            raise loc.error(
                i, f"space.{key}", f"unknown space key; accepted: {', '.join(sorted(SPACE_KEYS))}"
            )
    for key in ("ndim", "ndiv"):
        if key not in space:
            raise loc.error(
                i, "space", f"needs {key}: space = {{ ndim = 3, ndiv = 6, low = 0.0, high = 1.0 }}"
            )
    for key in ("low", "high"):
        value = space.get(key, 0.0)
        values = value if isinstance(value, list) else [value]
        if not values or not all(_is_number(v) for v in values):
            raise loc.error(
                i,
                f"space.{key}",
                f"must be a number or a list of numbers (one a dimension), got "
                f"{clip(repr(value), 40)}",
            )
    try:
        return dict(space), ControlSpace(**space)
    except (TypeError, ValueError) as err:
        raise loc.error(i, "space", str(err)) from None


def _components(raw: dict, i: int, loc: _Locator, registry: Registry) -> dict[str, Component]:
    """The cell's simulator, heuristic and (optional: None) world, names and options checked."""
    comps = {}
    for kind in ("simulator", "heuristic", "world"):
        if kind not in raw:
            if kind == "world":
                comps[kind] = None
                continue
            raise loc.error(i, kind, f"required; available: {registry.available(kind)}")
        try:
            comp = _component(raw[kind], kind)
        except ValueError as err:
            raise loc.error(i, kind, str(err)) from None
        try:
            reg = registry.get(kind, comp.name)
        except PluginError as err:  # an unknown name: at its line in a [scenario.kind] table
            raise loc.error(i, kind, str(err), at=f"{kind}.name") from None
        try:
            check_options(reg, comp.options)
        except PluginError as err:
            raise loc.error(i, kind, str(err)) from None
        comps[kind] = comp
    return comps


def _bounded_loop(loop: ClosedLoop, n_config: int, i: int, loc: _Locator) -> ClosedLoop:
    """A step searches the grid at most once over (``cycles_per_step`` above ``n_config`` is
    ``n_config``, said so), and the drive's budget must fit the store's 64-bit integers."""
    if loop.cycles_per_step > n_config:
        loc.note(
            i,
            "closed_loop.cycles_per_step",
            f"{loop.cycles_per_step} is more than the grid's n_config = {n_config}: every step "
            f"can search the whole grid, so each step gets {n_config} cycles",
        )
        loop = dataclasses.replace(loop, cycles_per_step=n_config)
    if loop.budget > MAX_BUDGET:
        raise loc.error(
            i,
            "closed_loop.max_steps",
            f"cycles_per_step x max_steps = {loop.budget:.3g} cycles is more than the store's "
            f"64-bit integers hold ({MAX_BUDGET:.3g}); lower max_steps to at most "
            f"{MAX_BUDGET // loop.cycles_per_step}",
        )
    return loop


def _closed_loop(raw: dict, ndim: int, i: int, loc: _Locator) -> ClosedLoop:
    """The cell's ``closed_loop``: its budget and target are the drive's, not the file's."""
    try:
        loop = parse_closed_loop(raw["closed_loop"], ndim)
    except ClosedLoopError as err:
        raise loc.error(i, err.key, str(err)) from None
    for key in ("budget", "stop", "run_length"):
        if key in raw:
            raise loc.error(
                i,
                key,
                "a closed_loop cell spends closed_loop.cycles_per_step cycles on every "
                f"control step; remove {key}",
            )
    if raw.get("targets", ["global"]) != ["global"]:
        raise loc.error(
            i,
            "targets",
            "a closed_loop cell scores every step against its exact optimum (target "
            '"global"); remove targets',
        )
    return loop


def _targets(raw: dict, i: int, loc: _Locator) -> tuple[Target, ...]:
    tol = raw.get("tol", DEFAULT_TOL)
    if not _is_number(tol) or tol < 0:
        raise loc.error(i, "tol", f"must be a number >= 0, got {tol!r}")
    targets_raw = raw.get("targets")
    if not isinstance(targets_raw, list) or not targets_raw:
        raise loc.error(i, "targets", 'required: a list such as [0.0, 0.05] or ["global"]')
    targets = []
    for t in targets_raw:
        if t == "global" or _is_number(t):
            targets.append(Target(t if t == "global" else float(t), float(tol)))
        elif isinstance(t, dict) and set(t) == {"precision"}:
            p = t["precision"]
            if not _is_number(p) or not 0 < p < math.inf:
                raise loc.error(i, "targets", f"precision must be a number > 0, got {p!r}")
            targets.append(Target.above_optimum(p, float(tol)))
        else:
            raise loc.error(i, "targets", f'{t!r} is not a number, "global" or {{ precision = p }}')
    if len({t.label for t in targets}) != len(targets):
        raise loc.error(i, "targets", "a target is listed twice")
    return tuple(targets)


def _run_settings(raw: dict, n_config: int, i: int, loc: _Locator) -> dict[str, Any]:
    """How the cell's trials run: budget, stop, evaluation, table_limit and trial_timeout."""
    budget = _budget(raw.get("budget"), n_config, i, loc)
    stop = raw.get("stop", "targets")
    if stop not in ("targets", "budget"):
        raise loc.error(i, "stop", f'must be "targets" or "budget", got {stop!r}')
    evaluation = raw.get("evaluation", "auto")
    if evaluation not in EVALUATIONS:
        choices = ", ".join(f'"{e}"' for e in EVALUATIONS)
        raise loc.error(i, "evaluation", f"must be one of {choices}, got {evaluation!r}")
    table_limit = raw.get("table_limit", 2_000_000)
    if not _is_int(table_limit) or table_limit < 0:
        raise loc.error(i, "table_limit", f"must be an integer >= 0, got {table_limit!r}")
    trial_timeout = raw.get("trial_timeout")
    if trial_timeout is not None and not _timeout_ok(trial_timeout):
        raise loc.error(
            i,
            "trial_timeout",
            f"must be a number of seconds > 0 and at most {MAX_TIMEOUT_S:g} (what every "
            f"executor's timer can hold), got {clip(repr(trial_timeout), 40)}",
        )
    return {
        "budget": budget,
        "stop": stop,
        "evaluation": evaluation,
        "table_limit": table_limit,
        "trial_timeout": None if trial_timeout is None else float(trial_timeout),
        **_run_length(raw, stop, i, loc),
    }


def _run_length(raw: dict, stop: str, i: int, loc: _Locator) -> dict[str, Any]:
    """``run_length``: how a searcher that offers exact run lengths gets its cycles."""
    value = raw.get("run_length", "simulate")
    fix = 'use "simulate", "exact" or { exact_above = N } (N configurations)'
    if isinstance(value, dict):
        if set(value) != {"exact_above"}:
            raise loc.error(i, "run_length", f"a table takes exactly one key, exact_above; {fix}")
        above = value["exact_above"]
        if not _is_int(above) or above < 0:
            raise loc.error(i, "run_length", f"exact_above must be an integer >= 0, got {above!r}")
        mode = "auto"
    elif value in ("simulate", "exact"):
        mode, above = value, 0
    else:
        raise loc.error(i, "run_length", f"got {value!r}; {fix}")
    if mode != "simulate" and stop != "targets":
        raise loc.error(
            i,
            "run_length",
            'an exact run length ends at the targets; it needs stop = "targets" (the cost '
            'curve of stop = "budget" is only simulated): remove run_length or stop',
        )
    return {"run_length": mode, "exact_above": above}


def _check_finite(data: Any, path: Path, text: str) -> None:
    """Refuse ``nan`` anywhere: no option, bound or target means anything with it."""

    def walk(node: Any, where: str) -> None:
        if isinstance(node, float) and math.isnan(node):
            line = next(
                (n + 1 for n, ln in enumerate(text.splitlines()) if re.search(r"\bnan\b", ln)), 1
            )
            key = where.split(".", 1)[1] if where.startswith(("scenario.", "suite.")) else where
            raise ScenarioError(f"{path}:{line}: {key}: nan is not a number a scenario may use")
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{where}.{k}" if where else str(k))
        elif isinstance(node, list):
            for v in node:
                walk(v, where)

    walk(data, "")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return (_is_int(x) or isinstance(x, float)) and math.isfinite(x)


def _budget(value: Any, n_config: int, i: int, loc: _Locator) -> int:
    if _is_int(value) and value >= 1:
        return value
    if isinstance(value, dict):
        extra = set(value) - {"cycles", "per_config"}
        cycles = value.get("cycles")
        per = value.get("per_config")
        if (
            not extra
            and _is_int(cycles)
            and cycles >= 1
            and (per is None or (_is_number(per) and per > 0))
        ):
            if per is None:
                return cycles
            # exact: n_config may be far beyond float range
            return max(1, min(cycles, math.floor(Fraction(per) * n_config)))
    raise loc.error(
        i,
        "budget",
        f"must be an integer >= 1 or {{ cycles = N, per_config = x }}, got {value!r}",
    )
