"""One module per ``hillbench`` subcommand, and the options several of them share."""

from __future__ import annotations

import argparse

from harness.store.database import DEFAULT_DB, ResultsStore, StoreError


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


def at_least(least: int):
    """An argparse type: an integer >= ``least`` (a bad value is the flag's fault)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"must be an integer >= {least}, got {value}")
        return value

    return parse
