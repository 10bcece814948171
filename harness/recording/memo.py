"""What a process's trial recorders make once and reuse, each keyed by everything that makes it.

Every searcher of a suite meets the same world, instance and space in each trial index (and a
worker gets a cell's trials of one seed together, for its cost table), so a recording's
static part is mostly the last recording's: the plugins' scene and its archetypes
(:func:`scene_key`), the static entities and the blueprint (:class:`Calls`).
Each is kept in a small least-recently-used store, per process.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from harness.specs import canonical

#: Entries each store keeps (least recently used go first).
KEEP = 8


class Store:
    """A least-recently-used map of at most ``keep`` entries."""

    def __init__(self, keep: int = KEEP) -> None:
        self.keep = keep
        self._items: OrderedDict[Any, Any] = OrderedDict()

    def get(self, key, make: Callable[[], Any]):
        """The entry of ``key``, made by ``make()`` when it is not kept."""
        try:
            self._items.move_to_end(key)
            return self._items[key]
        except KeyError:
            pass
        value = self._items[key] = make()
        while len(self._items) > self.keep:
            self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        self._items.clear()


SCENES = Store()
STATICS = Store()
BLUEPRINTS = Store()


class Calls:
    """Stands in for a Rerun stream: keeps what ``log`` and ``send_columns`` calls on it would
    send (archetypes converted to Arrow once, as ``rerun.log`` converts them), to send again
    to other streams with :meth:`replay`, straight to rerun's native logger."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def log(self, entity_path: str, entity, *extra, static: bool = False) -> None:
        batches = []
        for part in (entity, *extra):
            batches.extend(part.as_component_batches())
        components: dict = {}
        for batch in batches:  # the first of a component counts, as in rerun.log
            array = batch.as_arrow_array()
            if array is not None:
                components.setdefault(batch.component_descriptor(), array)
        self.calls.append((True, entity_path, components, static))

    def send_columns(self, entity_path: str, indexes, columns) -> None:
        self.calls.append((False, entity_path, list(indexes), list(columns)))

    def replay(self, rec) -> None:
        import rerun_bindings

        native = rec.to_native()
        for logged, entity_path, a, b in self.calls:
            if logged:
                rerun_bindings.log_arrow_msg(entity_path, components=a, static_=b, recording=native)
            else:
                rec.send_columns(entity_path, a, b)


def _drawing(obj: Any) -> tuple:
    """The code of ``obj`` a recording's static part depends on: its class, and the functions
    that draw its scene and cost or simulate what the recorder probes (a patched one is
    another key)."""
    methods = (getattr(obj, name, None) for name in ("scene", "cost", "rollout"))
    return (type(obj), *(getattr(m, "__func__", m) for m in methods))


def scene_key(spec: Any, parts: Any) -> tuple:
    """What a trial's plugin scene and the recorder's probe of its costs are made from: the
    world (its options and seed), the simulator and heuristic (options, the space, the
    instance seed), and their code in this process (:func:`_drawing`)."""
    cell = spec.cell
    what = canonical(
        {
            "world": cell.world.describe() if cell.world is not None else None,
            "world_seed": spec.world_seed,
            "simulator": cell.simulator.describe(),
            "heuristic": cell.heuristic.describe(),
            "seed": spec.seed,
            "space": cell.space,
        }
    )
    return (what, *(_drawing(getattr(parts, k, None)) for k in ("world", "simulator", "heuristic")))
