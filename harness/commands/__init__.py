"""One module per ``hillbench`` subcommand, and the options several of them share."""

from __future__ import annotations

from harness.store import DEFAULT_DB, ResultsStore, StoreError


def add_db_option(parser) -> None:
    """``--db PATH``: the results database a command reads (the same default everywhere)."""
    parser.add_argument(
        "--db",
        metavar="PATH",
        default=str(DEFAULT_DB),
        help=f"results database (default: {DEFAULT_DB})",
    )


def nothing_stored(db, store: ResultsStore, suites: list[str], what: str) -> StoreError:
    """The one-line error of ``report`` and ``export`` when the store holds nothing to show."""
    if suites:
        known = ", ".join(store.latest_runs()) or "none"
        return StoreError(
            f"{db}: no trials to {what} for suite(s) {', '.join(suites)} (stored suites: {known})"
        )
    return StoreError(f"{db}: no trials to {what}; run `hillbench run --db {db}` first")
