"""``hillbench recordings [ROOT]``: list the recordings with scenario, searcher, trial, size."""

from __future__ import annotations

import sys
from pathlib import Path

from harness.errors import HillbenchError, run_status
from harness.paths import RECORDINGS_DIR


def add_parser(sub) -> None:
    q = sub.add_parser(
        "recordings", help="list the Rerun recordings with scenario, searcher, trial, cycles, size"
    )
    q.add_argument(
        "root", nargs="?", default=str(RECORDINGS_DIR), help="directory (default: %(default)s)"
    )
    q.set_defaults(func=run_list)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):  # powers of 1024, so the binary prefixes
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


def run_list(args) -> int:
    """The table of recordings; a damaged file is one line on stderr (what is wrong with
    it), never ``?`` columns, and makes the exit status 1."""
    from harness.recording.reading import check_recording, find_recordings

    root = Path(args.root)
    files = find_recordings(root) if root.exists() else []
    if not files:
        raise HillbenchError(
            f"--root {root}/: no recordings there; record some with `hillbench run --record "
            "all`, or give the folder they are in"
        )
    rows = [("scenario", "cell", "searcher", "trial", "cycles", "recorded", "size", "path")]
    damaged: list[str] = []
    for f in sorted(files):
        props, problem = check_recording(f)
        meta, result = props.get("hillbench", {}), props.get("result", {})
        if problem is not None:
            damaged.append(f"{f}: {problem}")
            if not meta:  # nothing to list: the line below says what is wrong
                continue
        cycles = result.get("cycles")
        recorded = result.get("recorded_cycles")
        rec = (
            "-"
            if recorded is None
            else f"{recorded}" + (" (capped)" if result.get("capped") else "")
        )
        state = "truncated" if problem is not None else "unfinished"
        rows.append(
            (
                str(meta.get("scenario", "-")),
                str(meta.get("cell", "-")),
                str(meta.get("searcher", "-")),
                str(meta.get("trial", "-")),
                state if cycles is None else str(cycles),
                rec,
                _size(f.stat().st_size),
                str(f),
            )
        )
    if len(rows) > 1:
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1])
    total = sum(f.stat().st_size for f in files)
    bad = f", {len(damaged)} damaged" if damaged else ""
    print(f"{len(files)} recordings{bad}, {_size(total)}")
    sys.stdout.flush()
    for line in damaged:
        print(f"damaged recording: {line}", file=sys.stderr)
    return run_status(0, failed_writes=len(damaged))  # a damaged file: as an unwritten one
