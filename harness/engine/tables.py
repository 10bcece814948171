"""Exact ground truth by tabulation: every configuration's cost, computed once per instance.

When a control space is small enough (``n_config <= table_limit``), the whole landscape is
evaluated once per world/heuristic instance. The table then gives the exact global minimum,
``K`` (how many configurations meet a target) and lets every searcher of that trial look
costs up instead of re-simulating. Lookups change no count: every proposal is still a cycle.

Design notes: docs/design-notes.md, `harness.engine.tables`.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import HillbenchError
from harness.registry.fingerprints import harness_fingerprint
from harness.registry.registry import PluginError, Registry, plugin_call
from harness.space import ControlSpace
from harness.specs import CellSpec, TrialSpec, digest, seed_of

FORMAT = "2"  # 2: the .json holds the costs' sha256
DEFAULT_DIR = "hillbench-cache"
ENV_DIR = "HILLBENCH_CACHE"
_CHECK_SAMPLE = 64
_LOAD_SAMPLE = 16  # configurations re-evaluated directly when a table is read from disk
#: computed, read from disk, served from memory, cache files rejected, cache writes that failed
_STATS = ("computed", "disk", "memory", "rejected", "write_failed")
_CHECK_RTOL = 1e-9


class TableError(HillbenchError):
    """A cell asked for a table it cannot have (the space is over ``table_limit``).

    ``problem`` is the message without the scenario and cell, for the loader to place.
    """

    def __init__(self, message: str, problem: str = "") -> None:
        super().__init__(message)
        self.problem = problem or message


EVALUATIONS = ("auto", "direct", "table")


#: bytes a cost table holds per configuration (one float64 cost)
TABLE_ENTRY_BYTES = 8


def memory_bytes() -> int | None:
    """This machine's physical memory (None where the platform does not say)."""
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def uses_table(cell: CellSpec, heuristic: object = None, n_config: int | None = None) -> bool:
    """Whether the trials of ``cell`` get an exact cost table: the one place this is decided.

    ``heuristic`` is the built heuristic, or its class (the driver groups trials before any
    is built), or None when unknown (then ``"auto"`` assumes no analytic minimum: it errs
    towards a table). ``n_config`` saves recomputing it when the caller has the space.
    Raises :class:`TableError` for ``evaluation = "table"`` over ``table_limit``.
    """
    mode = cell.evaluation
    if mode not in EVALUATIONS:
        raise TableError(
            f"scenario {cell.scenario!r}: evaluation = {mode!r}; use one of {EVALUATIONS}"
        )
    if mode == "direct":
        return False
    n = ControlSpace(**cell.space).n_config if n_config is None else n_config
    if mode == "table":
        if n > cell.table_limit:
            problem = (
                f'n_config = {n} exceeds table_limit = {cell.table_limit} with evaluation = "table"'
                f'; raise table_limit to {n} or more, or use evaluation = "auto" or "direct"'
            )
            raise TableError(f"scenario {cell.scenario!r} cell {cell.label}: {problem}", problem)
        return True
    return n <= cell.table_limit and not callable(getattr(heuristic, "global_minimum", None))


def table_predicate(registry: Registry) -> Callable[[TrialSpec], bool]:
    """:func:`uses_table` for a trial, from the registered heuristic class (once per cell)."""
    memo: dict[int, tuple[CellSpec, bool]] = {}

    def shares(spec: TrialSpec) -> bool:
        cell = spec.cell
        hit = memo.get(id(cell))
        if hit is None or hit[0] is not cell:
            try:
                factory = registry.get("heuristic", cell.heuristic.name).factory
            except PluginError:  # the trial will fail and say so; grouping does not matter
                factory = None
            hit = memo[id(cell)] = (cell, uses_table(cell, factory))
        return hit[1]

    return shares


@dataclass
class Table:
    """Every configuration's cost for one instance, indexed by ``space.flat(idx)``."""

    costs: np.ndarray
    minimum: float
    key: str
    source: str  # "computed", "disk" or "memory"
    seconds: float  # time it took to compute (as recorded when it was computed)
    fast_path: bool  # computed by the heuristic's tabulate() rather than chunked evaluation

    def count_at_most(self, threshold: float) -> int:
        """How many configurations cost at most ``threshold`` (the ties K of a target)."""
        return int(np.count_nonzero(self.costs <= threshold))

    @property
    def argmin(self) -> int:
        return int(np.argmin(self.costs))


def cache_root() -> Path:
    """Where tables are cached: ``$HILLBENCH_CACHE/tables`` or ``hillbench-cache/tables``."""
    return Path(os.environ.get(ENV_DIR) or DEFAULT_DIR) / "tables"


def _plugin_id(obj: Any) -> dict:
    cls = type(obj)
    return {
        "class": f"{cls.__module__}.{cls.__qualname__}",
        "version": getattr(obj, "version", None),
    }


class Tables:
    """Builds, caches and serves cost tables; pass it to ``run_trial(..., tables=...)``.

    Args:
      cache_dir: a directory for the on-disk cache; None uses :func:`cache_root` (read when
        a table is first needed, so ``HILLBENCH_CACHE`` set later still counts); False keeps
        tables in memory only.
      memory_bytes: bound on the in-process cache (least recently used tables go first).
      chunk: configurations per direct-evaluation chunk when there is no fast path.
    """

    def __init__(
        self,
        cache_dir: str | Path | None | bool = None,
        memory_bytes: int = 256 << 20,
        chunk: int = 1 << 15,
    ) -> None:
        self.cache_dir = cache_dir
        self.memory_bytes = int(memory_bytes)
        self.chunk = int(chunk)
        self._memory: OrderedDict[str, Table] = OrderedDict()
        self.last_write_error: str | None = None
        self.stats = dict.fromkeys(_STATS, 0)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_memory"] = OrderedDict()  # each process keeps its own; the disk is shared
        state["stats"] = dict.fromkeys(_STATS, 0)
        return state

    def key(self, spec, space, world, heuristic, simulator, code=None) -> tuple[str, dict]:
        """The cache key (a hash) and the description it hashes.

        ``code`` is :meth:`harness.registry.Registry.cell_code`, the fingerprints of the world,
        simulator and heuristic plugins: edit one, and its tables are rebuilt.
        """
        cell = spec.cell
        what = {
            "format": FORMAT,
            "harness": harness_fingerprint(),
            "code": code or {},
            "space": space.describe(),
            "world": cell.world.describe() if cell.world is not None else None,
            "simulator": cell.simulator.describe(),
            "heuristic": cell.heuristic.describe(),
            "seed": spec.seed,
            "plugins": {
                "world": _plugin_id(world) if world is not None else None,
                "simulator": _plugin_id(simulator),
                "heuristic": _plugin_id(heuristic),
            },
        }
        return digest(what, 32), what

    # ---- the hook build_parts calls

    def table_for(
        self, spec, space, world, heuristic, simulator, evaluate_direct, code=None
    ) -> Table | None:
        """The table for this trial's instance, or None when the cell is evaluated directly."""
        if not uses_table(spec.cell, heuristic, space.n_config):
            return None
        key, what = self.key(spec, space, world, heuristic, simulator, code)
        table = self._memory.get(key)
        if table is not None:
            self._memory.move_to_end(key)
            self.stats["memory"] += 1
            return Table(table.costs, table.minimum, key, "memory", table.seconds, table.fast_path)
        table = self._load(key, space)
        if table is not None and not self._agrees(space, table, evaluate_direct):
            table = None  # a damaged or tampered cache file: never trusted, rebuilt
            self.stats["rejected"] += 1
        if table is None:
            table = self.compute(spec, space, heuristic, simulator, evaluate_direct, key)
            self._store(table, what)
            self.stats["computed"] += 1
        else:
            self.stats["disk"] += 1
        self._remember(table)
        return table

    # ---- computing

    def compute(self, spec, space, heuristic, simulator, evaluate_direct, key: str = "") -> Table:
        """Evaluate every configuration (fast path if the heuristic has one), then check a
        sample against direct evaluation."""
        h_name = spec.cell.heuristic.name
        n = space.n_config
        t0 = time.perf_counter()
        costs = None
        tab = getattr(heuristic, "tabulate", None)
        if callable(tab):
            what = f"heuristic {h_name!r} tabulate()"
            costs = plugin_call(what, tab, space, simulator, kind="heuristic")
        fast = costs is not None
        if fast:
            costs = np.asarray(costs, dtype=np.float64)
            if costs.shape != (n,):
                raise PluginError(
                    f"heuristic {h_name!r} tabulate() returned shape {costs.shape}; "
                    f"expected ({n},), one cost per configuration in flat order"
                )
        else:
            costs = np.empty(n, dtype=np.float64)
            for lo in range(0, n, self.chunk):
                hi = min(n, lo + self.chunk)
                c, _ = evaluate_direct(space.unflat(np.arange(lo, hi, dtype=np.int64)))
                if np.shape(c) != (hi - lo,):
                    raise PluginError(
                        f"heuristic {h_name!r} returned {np.size(c)} costs for a batch of "
                        f"{hi - lo} candidates"
                    )
                costs[lo:hi] = c
        seconds = time.perf_counter() - t0
        if np.isnan(costs).any():
            raise PluginError(f"heuristic {h_name!r} gave NaN costs while tabulating")
        if fast:
            self._check(spec, space, costs, evaluate_direct, key)
        return Table(costs, float(costs.min()), key, "computed", seconds, fast)

    def _agrees(self, space, table: Table, evaluate_direct) -> bool:
        """Spot-check a table read from disk against direct evaluation, as when it was built.

        The checksum on load catches a damaged file; this catches a consistent file with
        wrong values (or one written by other code under a colliding key). The sample
        includes the table's minimum, which every "global" target depends on.
        """
        rng = np.random.default_rng()
        flat = rng.integers(0, space.n_config, size=min(_LOAD_SAMPLE, space.n_config))
        flat = np.append(flat, table.argmin)
        try:
            direct, _ = evaluate_direct(space.unflat(flat))
        except PluginError:
            return True  # the plugin fails directly too: the trial will say so when it runs
        return bool(np.allclose(table.costs[flat], direct, rtol=_CHECK_RTOL, atol=0.0))

    def _check(self, spec, space, costs, evaluate_direct, key: str) -> None:
        rng = np.random.default_rng(seed_of(key) if key else 0)
        flat = rng.integers(0, space.n_config, size=min(_CHECK_SAMPLE, space.n_config))
        direct, _ = evaluate_direct(space.unflat(flat))
        looked = costs[flat]
        bad = ~np.isclose(looked, direct, rtol=_CHECK_RTOL, atol=0.0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise PluginError(
                f"heuristic {spec.cell.heuristic.name!r} tabulate() disagrees with direct "
                f"evaluation at configuration {space.unflat(flat[i]).tolist()}: "
                f"{looked[i]!r} vs {direct[i]!r}"
            )

    # ---- caching

    def _dir(self) -> Path | None:
        if self.cache_dir is False:
            return None
        return Path(self.cache_dir) if self.cache_dir not in (None, True) else cache_root()

    def _load(self, key: str, space) -> Table | None:
        d = self._dir()
        if d is None:
            return None
        path = d / f"{key}.npy"
        try:
            costs = np.load(path, allow_pickle=False)
            meta = json.loads((d / f"{key}.json").read_text())
        except (OSError, ValueError):
            return None
        if (
            costs.shape != (space.n_config,)
            or costs.dtype != np.float64
            or meta.get("sha256") != _checksum(costs)
            or meta.get("key") != key
        ):
            self.stats["rejected"] += 1
            return None  # not ours, damaged or tampered with: recompute and overwrite
        return Table(
            costs,
            float(costs.min()),
            key,
            "disk",
            float(meta.get("seconds", 0.0)),
            bool(meta.get("fast_path", False)),
        )

    def _store(self, table: Table, what: dict) -> None:
        """Write the table to the disk cache; a failed write (full disk) only costs the cache."""
        d = self._dir()
        if d is None:
            return
        meta = {
            "key": table.key,
            "what": what,
            "minimum": table.minimum,
            "seconds": table.seconds,
            "fast_path": table.fast_path,
            "n_config": int(len(table.costs)),
            "sha256": _checksum(table.costs),
        }
        try:
            d.mkdir(parents=True, exist_ok=True)
            # the .json first: a reader that finds the .npy then always finds its metadata
            _atomic_write(d / f"{table.key}.json", json.dumps(meta, indent=1, default=str).encode())
            _atomic_write(d / f"{table.key}.npy", _npy_bytes(table.costs))
        except OSError as err:
            self.stats["write_failed"] += 1
            self.last_write_error = f"cannot cache table {table.key} in {d}: {err}"

    def _remember(self, table: Table) -> None:
        self._memory[table.key] = table
        self._memory.move_to_end(table.key)
        total = sum(t.costs.nbytes for t in self._memory.values())
        while total > self.memory_bytes and len(self._memory) > 1:
            _, old = self._memory.popitem(last=False)
            total -= old.costs.nbytes


def _checksum(costs: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(costs, dtype=np.float64).tobytes()).hexdigest()


def _npy_bytes(arr: np.ndarray) -> bytes:
    bio = io.BytesIO()
    np.save(bio, np.ascontiguousarray(arr), allow_pickle=False)
    return bio.getvalue()


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
