"""One module per ``hillbench`` subcommand, and the options several of them share."""

from __future__ import annotations

from harness.store import DEFAULT_DB


def add_db_option(parser) -> None:
    """``--db PATH``: the results database a command reads (the same default everywhere)."""
    parser.add_argument(
        "--db",
        metavar="PATH",
        default=str(DEFAULT_DB),
        help=f"results database (default: {DEFAULT_DB})",
    )
