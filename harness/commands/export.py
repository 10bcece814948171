"""``hillbench export``: the per-trial table from the results store, as CSV, JSON lines or
Parquet, or the stored runs in the field's formats (``coco`` for cocopp, ``iohprofiler`` for
IOHanalyzer and iohinspector: :mod:`harness.store.field_formats`).

Design notes: docs/design-notes.md, `harness.commands.export`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from harness.commands import add_db_option, nothing_stored
from harness.errors import OK, HillbenchError
from harness.store.database import ResultsStore
from harness.store.field_formats import FIELD_FORMATS, write_field_format
from harness.store.records import FORMATS, record, write_records


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="write the per-trial table of the results store")
    add_db_option(p)
    p.add_argument(
        "--format",
        choices=FORMATS + FIELD_FORMATS,
        default=None,
        help="csv, jsonl or parquet (default: from --file's suffix, else csv); coco or "
        "iohprofiler: the runs as cocopp / IOHanalyzer read them, under DIR/FORMAT/",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="directory for trials.FORMAT, as for run and report (default: the database's)",
    )
    p.add_argument(
        "--file",
        metavar="PATH",
        default=None,
        help="write this file instead, '-' for stdout (the format from its suffix)",
    )
    p.add_argument(
        "--suite", action="append", default=[], metavar="NAME", help="only this suite (repeatable)"
    )
    p.add_argument(
        "--all",
        action="store_true",
        help="every stored trial, older versions of edited scenarios included "
        "(default: each suite's latest run, as the report shows it)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    with ResultsStore.open(args.db, create=False) as store:
        if args.all:
            trials = store.load(suites=args.suite or None)
        else:
            trials = store.load_latest(args.suite or None)
        if not trials:
            raise nothing_stored(args.db, store, args.suite, "export")
    if args.format in FIELD_FORMATS:
        return _field(args, trials)
    out = _destination(args)
    fmt = args.format
    if fmt is None:
        suffix = Path(out).suffix.lstrip(".") if out != "-" else ""
        fmt = suffix if suffix in FORMATS else "csv"
    if args.file is None:
        out = str(Path(out) / f"trials.{fmt}")
    try:
        write_records(out, [record(t) for t in trials], fmt)
    except BrokenPipeError:
        raise  # `export --file - | head`: the reader left; cli.main ends quietly
    except OSError as err:
        fix = "pass --file PATH" if args.file is not None else "pass --out DIR"
        raise HillbenchError(f"{out}: cannot write: {err.strerror}; {fix}") from err
    if out != "-":
        note = "" if args.all else _latest_note(args.db, len(trials))
        print(f"wrote {len(trials)} trials to {out} ({fmt}){note}", file=sys.stderr)
    return OK


def _field(args, trials) -> int:
    if args.file is not None:
        raise HillbenchError(
            f"export: --format {args.format} writes a folder; pass --out DIR, not --file"
        )
    out = Path(_destination(args)) / args.format
    try:
        folders, notes = write_field_format(out, trials, args.format)
    except OSError as err:
        raise HillbenchError(f"{out}: cannot write: {err.strerror}; pass --out DIR") from err
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    print(
        f"wrote {len(folders)} algorithm folder(s) to {out} ({args.format}): "
        + " ".join(str(f) for f in folders),
        file=sys.stderr,
    )
    return OK


def _latest_note(db, shown: int) -> str:
    """What "latest run only" left out, said where the count shows (nothing when nothing)."""
    with ResultsStore.open(db, create=False) as store:
        stored = sum(store.count().values())
    if stored <= shown:
        return ""
    return (
        f": each suite's latest run only, of {stored} trials stored in all (--all exports "
        f"every one)"
    )


def _destination(args) -> str:
    """``--file PATH`` itself, else the ``--out`` directory (default: the database's)."""
    if args.file is not None:
        if args.out is not None:
            raise HillbenchError("export: give --out DIR or --file PATH, not both")
        return args.file
    out = args.out if args.out is not None else str(Path(args.db).parent)
    if Path(out).suffix.lstrip(".") in (*FORMATS, "pq") or out == "-":
        raise HillbenchError(
            f"export: --out {out}: --out is a directory (as for run and report); "
            f"pass --file {out} to write that file"
        )
    return out
