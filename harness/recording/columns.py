"""Per-cycle rows, buffered per entity and sent as columns (never one logging call per cycle)."""

from __future__ import annotations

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


def strips_array(rr, strips: np.ndarray, dims: int = 3):
    """(n, points, dims) float32 as the Arrow array of ``n`` line strips, built in one step
    (rerun's own conversion walks the strips in Python: 8 ms for 20,000 of them)."""
    import pyarrow as pa

    batch = rr.components.LineStrip3DBatch if dims == 3 else rr.components.LineStrip2DBatch
    kind = batch._ARROW_DATATYPE
    strips = np.ascontiguousarray(strips, dtype=np.float32)
    n, points = strips.shape[0], strips.shape[1]
    offsets = pa.array(np.arange(n + 1, dtype=np.int32) * np.int32(points))
    inner = pa.FixedSizeListArray.from_arrays(pa.array(strips.reshape(-1)), type=kind.value_type)
    return pa.ListArray.from_arrays(offsets, inner, type=kind)


def send(rec, rr, timeline: str, entity: str, buf: Columns, make) -> None:
    """Send what ``buf`` holds to ``entity`` as one chunk; ``make(parts)`` builds the columns."""
    if not len(buf):
        return
    cycles, parts = buf.take()
    rec.send_columns(entity, [rr.TimeColumn(timeline, sequence=cycles)], make(parts))
