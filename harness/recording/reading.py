"""Reading recordings back: ``hillbench recordings`` and ``hillbench view`` use these."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def read_properties(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording properties of an ``.rrd`` file: ``{"hillbench": {...}, "result": {...}}``.

    Values come back as plain Python scalars. A file without a footer (a trial that died while
    recording) is streamed instead of read through its manifest.
    """
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    try:
        stream = reader.store().stream()
    except Exception:  # no manifest: stream the file
        stream = rr.chunk.RrdReader(str(path)).stream()
    out: dict[str, dict[str, Any]] = {}
    for chunk in stream.filter(content="/__properties/**").to_chunks():
        name = chunk.entity_path.removeprefix("/__properties").strip("/") or "recording"
        batch = chunk.to_record_batch()
        props = out.setdefault(name, {})
        for i, field in enumerate(batch.schema):
            if field.name.startswith("rerun."):
                continue
            value = batch.column(i).to_pylist()[-1]
            if isinstance(value, list) and len(value) == 1:
                value = value[0]
            props[field.name.split(":")[-1]] = value
    return out


def find_recordings(root: str | Path) -> list[Path]:
    """Every ``.rrd`` below ``root``, newest first."""
    root = Path(root)
    if root.is_file():
        return [root]
    files = [p for p in root.rglob("*.rrd") if p.is_file()]
    return sorted(files, key=lambda p: (p.stat().st_mtime, str(p)), reverse=True)
