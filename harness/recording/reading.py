"""Reading recordings back: ``hillbench recordings`` and ``hillbench view`` use these.

A damaged file is said in one line, never as rerun's own warnings: :func:`check_recording`
reads a file with rerun's Python warnings caught and its Rust log (which writes to the
process's stderr) sent to a scratch file, and names what is wrong: an empty file, a file
that is not a Rerun recording, or one without a footer (truncated: the trial died while it
was written, or it is still being written).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def _quiet_stderr():
    """Rerun's Rust log goes to file descriptor 2: point it at a scratch file meanwhile."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # stderr replaced (pytest's capture)
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as scratch:
        os.dup2(scratch.fileno(), fd)
        try:
            yield
        finally:
            os.dup2(saved, fd)
            os.close(saved)


def _read(path: Path) -> tuple[dict[str, dict[str, Any]], bool]:
    """The properties and whether the file lacks its footer (rerun warns, we keep it)."""
    import rerun as rr

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = rr.chunk.RrdReader(str(path))
        no_footer = any("no footer" in str(w.message) for w in caught)
        if no_footer:
            stream = reader.stream()
        else:
            try:
                stream = reader.store().stream()
            except Exception:  # noqa: BLE001 - no manifest after all: stream the file
                stream = rr.chunk.RrdReader(str(path)).stream()
                no_footer = True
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
    return out, no_footer


#: How an .rrd file ends once its writer closed it (rerun-sdk 0.46): the footer's byte offset
#: and size (u64 each), a checksum (u32), then these 8 bytes and the format version (u32).
_END = b"RRF2FOOT"
_TAIL = 32


def has_footer(path: str | Path) -> bool:
    """Whether an ``.rrd`` file ends with its footer (a file sink writes it as it closes).

    Read from the file's last bytes (the stream footer, and the footer span it names ending
    where the stream footer starts), not by opening the file with rerun's reader, which costs
    a recording milliseconds: what rerun's reader says of it is tested to be the same.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(4)
            size = f.seek(0, os.SEEK_END)
            if head != b"RRF2" or size < 2 * _TAIL:
                return False
            f.seek(size - _TAIL)
            tail = f.read(_TAIL)
    except OSError:
        return False
    offset = int.from_bytes(tail[0:8], "little")
    length = int.from_bytes(tail[8:16], "little")
    return tail[20:28] == _END and offset > 0 and offset + length == size - _TAIL


def check_recording(path: str | Path) -> tuple[dict[str, dict[str, Any]], str | None]:
    """``(properties, problem)``: the recording properties (``{"hillbench": {...},
    "result": {...}}``, what could be read) and None, or what is wrong with the file in a
    few words ("truncated: ...", "not a Rerun recording: ...", "empty file")."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as err:
        return {}, f"cannot be read: {err.strerror or err}"
    if size == 0:
        return {}, "empty file (0 bytes): nothing was written to it"
    with _quiet_stderr():
        try:
            props, no_footer = _read(path)
        except Exception as err:  # noqa: BLE001 - rerun's reader raises RuntimeError
            reason = str(err).split(": ", 1)[-1] if "Failed to read RRD" in str(err) else err
            return {}, f"not a Rerun recording ({reason})"
    if no_footer:
        done = "result" in props
        return props, (
            "truncated: no footer"
            + (
                ""
                if done
                else ", no result (the trial died while it was written, or is still running)"
            )
        )
    return props, None


def read_properties(path: str | Path) -> dict[str, dict[str, Any]]:
    """The recording properties of an ``.rrd`` file: ``{"hillbench": {...}, "result": {...}}``.

    Values come back as plain Python scalars. A file without a footer (a trial that died while
    recording) is streamed instead of read through its manifest. Raises ``ValueError`` for a
    file that is not a recording.
    """
    props, problem = check_recording(path)
    if problem is not None and not problem.startswith("truncated"):
        raise ValueError(f"{path}: {problem}")
    return props


def find_recordings(root: str | Path) -> list[Path]:
    """Every ``.rrd`` below ``root``, newest first."""
    root = Path(root)
    if root.is_file():
        return [root]
    files = [p for p in root.rglob("*.rrd") if p.is_file()]
    return sorted(files, key=lambda p: (p.stat().st_mtime, str(p)), reverse=True)
