"""The ``hillbench`` command. Each subcommand lives in ``harness/commands/<name>.py``."""

from __future__ import annotations

import argparse
import importlib
import sys

from harness.plugins import PluginError
from harness.scenario import ScenarioError

#: Subcommand modules, each with ``add_parser(subparsers)`` that sets ``func`` on its parser.
COMMANDS = ["run", "validate", "plugins", "export", "report", "view"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hillbench",
        description="Benchmark control-selection search algorithms (RRHC, grid refinement, ...).",
    )
    parser.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE",
        help="import MODULE as a plugin (repeatable; HILLBENCH_PLUGINS adds more, comma-separated)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"harness.commands.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, PluginError) as err:
        print(f"hillbench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hillbench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
