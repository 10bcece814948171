"""``hillbench recordings [ROOT]``: list the recordings with scenario, searcher, trial, size."""

from __future__ import annotations

import sys
from pathlib import Path

from harness.commands.view import DEFAULT_ROOT


def add_parser(sub) -> None:
    q = sub.add_parser(
        "recordings", help="list the Rerun recordings with scenario, searcher, trial, cycles, size"
    )
    q.add_argument(
        "root", nargs="?", default=str(DEFAULT_ROOT), help="directory (default: %(default)s)"
    )
    q.set_defaults(func=run_list)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):  # powers of 1024, so the binary prefixes
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


def run_list(args) -> int:
    from harness.recording import find_recordings, read_properties

    root = Path(args.root)
    files = find_recordings(root) if root.exists() else []
    if not files:
        print(f"no recordings under {root}/", file=sys.stderr)
        return 1
    rows = [("scenario", "cell", "searcher", "trial", "cycles", "recorded", "size", "path")]
    for f in sorted(files):
        try:
            props = read_properties(f)
        except Exception as err:  # a damaged file is listed, not fatal
            rows.append(
                (
                    "?",
                    "?",
                    "?",
                    "?",
                    "?",
                    "?",
                    _size(f.stat().st_size),
                    f"{f} ({type(err).__name__})",
                )
            )
            continue
        meta, result = props.get("hillbench", {}), props.get("result", {})
        cycles = result.get("cycles")
        recorded = result.get("recorded_cycles")
        rec = (
            "-"
            if recorded is None
            else f"{recorded}" + (" (capped)" if result.get("capped") else "")
        )
        rows.append(
            (
                str(meta.get("scenario", "?")),
                str(meta.get("cell", "?")),
                str(meta.get("searcher", "?")),
                str(meta.get("trial", "?")),
                "unfinished" if cycles is None else str(cycles),
                rec,
                _size(f.stat().st_size),
                str(f),
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1])
    total = sum(f.stat().st_size for f in files)
    print(f"{len(files)} recordings, {_size(total)}")
    return 0
