"""``hillbench report``: tables and figures (the paper's analogues) from the results store."""

from __future__ import annotations

from pathlib import Path

from harness.commands import add_db_option, nothing_stored
from harness.errors import OK, HillbenchError
from harness.store.database import ResultsStore


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write report.md, report.html and figures from the store")
    add_db_option(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="where report.md, report.html and figures/ go (default: the database's directory)",
    )
    p.add_argument(
        "--suite",
        action="append",
        default=[],
        metavar="NAME",
        help="only this suite (repeatable; default: every suite, its latest run)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from harness.report.document import build_report

    with ResultsStore.open(args.db, create=False) as store:
        if not store.has_latest(args.suite or None):  # trials, not plans, as export asks
            raise nothing_stored(args.db, store, args.suite, "report")
        out = args.out or Path(args.db).parent
        try:
            paths = build_report(store, out, suites=args.suite or None)
        except OSError as err:  # ENOSPC names no file: the report's folder then
            raise HillbenchError(
                f"{err.filename or out}: cannot write the report: {err.strerror or err}; "
                f"pass --out DIR"
            ) from err
    kept = "" if paths.redrawn else " (unchanged: nothing it shows changed since it was drawn)"
    print(f"report:  {paths.html}  and  {paths.md}{kept}")
    print(f"figures: {paths.figures}/ ({len(paths.images)} PNG + SVG)")
    return OK
