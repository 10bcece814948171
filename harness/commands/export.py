"""``hillbench export``: the per-trial table from the results store, as CSV, JSON lines or Parquet.

The fields are those of ``hillbench run --jsonl`` (one object per trial, see docs/results.md).
CSV and Parquet are flat: the nested fields (``cell``, ``searcher_options``, ``instance``,
``targets``, ``trace``) are written as JSON text in their column.
"""

from __future__ import annotations

import sys
from pathlib import Path

from harness.errors import HillbenchError
from harness.records import FORMATS, record, write_records
from harness.store import DEFAULT_DB, ResultsStore


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="write the per-trial table of the results store")
    p.add_argument(
        "--db",
        metavar="PATH",
        default=str(DEFAULT_DB),
        help=f"results database (default: {DEFAULT_DB})",
    )
    p.add_argument(
        "--format",
        choices=FORMATS,
        default=None,
        help="csv, jsonl or parquet (default: from --out's suffix, else csv)",
    )
    p.add_argument(
        "--out",
        metavar="PATH",
        default=None,
        help="output file, '-' for stdout (default: next to the database, trials.FORMAT)",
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
    fmt = args.format
    if fmt is None:
        suffix = Path(args.out).suffix.lstrip(".") if args.out and args.out != "-" else ""
        fmt = suffix if suffix in FORMATS else "csv"
    out = args.out or str(Path(args.db).parent / f"trials.{fmt}")
    try:
        write_records(out, [record(t) for t in trials], fmt)
    except OSError as err:
        raise HillbenchError(f"{out}: cannot write: {err.strerror}; pass --out PATH") from err
    if out != "-":
        print(f"wrote {len(trials)} trials to {out} ({fmt})", file=sys.stderr)
    return 0
