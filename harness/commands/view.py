"""``hillbench view [PATH | --latest]`` and ``hillbench recordings``: open and list recordings."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from harness.errors import HillbenchError

DEFAULT_ROOT = Path("recordings")


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open a Rerun recording in the viewer (default: the newest)")
    p.add_argument("paths", nargs="*", metavar="PATH", help=".rrd files or directories of them")
    p.add_argument("--latest", action="store_true", help="the newest recording under --root")
    p.add_argument(
        "--root", default=str(DEFAULT_ROOT), help="where recordings are (default: %(default)s)"
    )
    p.add_argument(
        "--print",
        dest="dry_run",
        action="store_true",
        help="print the command that would open the viewer, and do not run it",
    )
    p.set_defaults(func=run_view)

    q = sub.add_parser(
        "recordings", help="list the Rerun recordings with scenario, searcher, trial, cycles, size"
    )
    q.add_argument(
        "root", nargs="?", default=str(DEFAULT_ROOT), help="directory (default: %(default)s)"
    )
    q.set_defaults(func=run_list)


def _resolve(args) -> list[Path]:
    from harness.recording import find_recordings

    if args.paths and args.latest:
        raise HillbenchError("view: give PATH or --latest, not both")
    if not args.paths:
        found = find_recordings(args.root) if Path(args.root).exists() else []
        if not found:
            raise HillbenchError(
                f"view: no recordings under {args.root}/; run a suite first "
                f"(hillbench run records the first trial of every cell and searcher)"
            )
        return found[:1]
    out = []
    for raw in args.paths:
        path = Path(raw)
        if path.is_dir():
            found = find_recordings(path)
            if not found:
                raise HillbenchError(f"view: no .rrd files under {path}")
            out.append(found[0])  # the newest in that directory
        elif path.is_file():
            out.append(path)
        else:
            raise HillbenchError(f"view: {path}: no such file or directory")
    return out


def run_view(args) -> int:
    from harness.recording import rerun_executable

    paths = _resolve(args)
    # the viewer also hosts a gRPC server; keep it on this machine
    cmd = [rerun_executable(), "--bind", "127.0.0.1", *[str(p) for p in paths]]
    print(" ".join(cmd))
    if args.dry_run:
        return 0
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 130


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
