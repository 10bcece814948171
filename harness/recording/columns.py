"""Per-cycle rows, buffered per entity and sent as columns (never one logging call per cycle)."""

from __future__ import annotations

import functools

import numpy as np

#: Rows buffered before a chunk is sent; live streams also flush every LIVE_FLUSH_S seconds.
CHUNK_ROWS = 4096
LIVE_FLUSH_S = 0.25


class Columns:
    """Rows buffered for one entity until the next flush: their cycles and their parts."""

    __slots__ = ("cycles", "parts", "rows")

    def __init__(self) -> None:
        self.cycles: list[np.ndarray] = []
        self.parts: dict[str, list] = {}
        self.rows = 0

    def add(self, cycles, **parts) -> None:
        cycles = np.asarray(cycles, dtype=np.int64).reshape(-1)
        self.cycles.append(cycles)
        self.rows += len(cycles)
        for key, value in parts.items():
            self.parts.setdefault(key, []).append(value)

    def __len__(self) -> int:
        return self.rows

    def take(self) -> tuple[np.ndarray, dict[str, list]]:
        cycles, parts = np.concatenate(self.cycles), self.parts
        self.cycles, self.parts, self.rows = [], {}, 0
        return cycles, parts


class Rows(Columns):
    """Rows added one at a time (event lines): a cycle and one value per part each."""

    __slots__ = ()

    def add(self, cycle: int, **parts) -> None:  # type: ignore[override]
        self.cycles.append(cycle)
        self.rows += 1
        for key, value in parts.items():
            self.parts.setdefault(key, []).append(value)

    def take(self) -> tuple[np.ndarray, dict[str, list]]:
        cycles, parts = np.array(self.cycles, dtype=np.int64), self.parts
        self.cycles, self.parts, self.rows = [], {}, 0
        return cycles, parts


def send(rec, timeline: str, entity: str, buf: Columns, make) -> None:
    """Send what ``buf`` holds to ``entity`` as one chunk; ``make(parts)`` builds the columns.

    Straight to rerun's native ``send_arrow_chunk``, with what ``rr.send_columns`` would pass
    it (a sequence timeline of int64, the columns' descriptors and arrays) and its check that
    every column has a row per cycle: its Python wrapper costs a tenth of a millisecond a call.
    """
    import pyarrow as pa
    import rerun_bindings

    if not len(buf):
        return
    cycles, parts = buf.take()
    components = {}
    for col in make(parts):
        array = col.as_arrow_array()
        if len(array) != len(cycles):
            raise ValueError(
                f"{entity}: {len(cycles)} cycles but {len(array)} rows of "
                f"{col.component_descriptor()}"
            )
        components[col.component_descriptor()] = array
    rerun_bindings.send_arrow_chunk(
        entity,
        timelines={timeline: pa.array(cycles, pa.int64())},
        components=components,
        recording=rec.to_native(),
    )


#: one row of each field a recorder sends as columns, for :func:`_template`
_SAMPLES = {
    "scalars": [0.0],
    "colors": np.zeros(1, np.uint32),
    "positions": {2: [[0.0, 0.0]], 3: [[0.0, 0.0, 0.0]]},
    "origins": [[0.0, 0.0, 0.0]],
    "vectors": [[0.0, 0.0, 0.0]],
    "strips": {2: [[[0.0, 0.0], [0.0, 0.0]]], 3: [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]]},
    "text": ["x"],
    "level": ["INFO"],
}


@functools.lru_cache(maxsize=64)
def _template(rr, archetype: str, field: str):
    """The component descriptor and the per-row Arrow type that rerun's own
    ``<archetype>.columns(<field>=...)`` gives a field, read once from a one-row column."""
    sample = _SAMPLES[field]
    if isinstance(sample, dict):
        sample = sample[2 if archetype.endswith("2D") else 3]
    (col,) = getattr(rr, archetype).columns(**{field: sample})
    return col.component_descriptor(), col.as_arrow_array().type.value_type


class ArrowColumn:
    """A component column built straight in Arrow: what ``send_columns`` reads of one."""

    __slots__ = ("array", "descriptor")

    def __init__(self, descriptor, array) -> None:
        self.descriptor = descriptor
        self.array = array

    def component_descriptor(self):
        return self.descriptor

    def as_arrow_array(self):
        return self.array


def column(rr, archetype: str, field: str, values, lengths=None) -> ArrowColumn:
    """The column ``rr.<archetype>.columns(<field>=values)`` makes (``.partition(lengths)``
    when given), with its descriptor and Arrow type, built in a few vectorised steps: rerun's
    conversion costs about half a millisecond a call in Python, which a recording's every
    chunk of every entity pays. ``values``: one per row (or per item, with ``lengths``):
    numbers, colours (uint32 RGBA), points (n, k), line strips (n, points, k), or strings."""
    import pyarrow as pa

    descriptor, item = _template(rr, archetype, field)
    if pa.types.is_fixed_size_list(item):  # points: (n, k) float32
        flat = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        inner = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=item)
    elif pa.types.is_list(item):  # line strips of equal length: (n, points, k) float32
        inner = _strips(pa, item, values)
    elif pa.types.is_string(item):
        inner = pa.array(values, type=item)
    else:  # numbers
        inner = pa.array(np.asarray(values, dtype=item.to_pandas_dtype()), type=item)
    n = len(inner)
    if lengths is None:
        offsets = np.arange(n + 1, dtype=np.int32)
    else:
        offsets = np.zeros(len(lengths) + 1, dtype=np.int32)
        np.cumsum(lengths, dtype=np.int32, out=offsets[1:])
    return ArrowColumn(descriptor, pa.ListArray.from_arrays(pa.array(offsets), inner))


def _strips(pa, kind, strips: np.ndarray):
    """(n, points, dims) as the Arrow array of ``n`` line strips of type ``kind``."""
    strips = np.ascontiguousarray(strips, dtype=np.float32)
    n, points = strips.shape[0], strips.shape[1]
    offsets = pa.array(np.arange(n + 1, dtype=np.int32) * np.int32(points))
    inner = pa.FixedSizeListArray.from_arrays(pa.array(strips.reshape(-1)), type=kind.value_type)
    return pa.ListArray.from_arrays(offsets, inner, type=kind)
