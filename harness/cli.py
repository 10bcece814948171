"""The ``hillbench`` command. Each subcommand lives in ``harness/commands/<name>.py``."""

from __future__ import annotations

import argparse
import importlib
import os
import select
import sys
import threading

from harness.errors import BAD_INPUT, INTERRUPTED, PIPE_CLOSED, HillbenchError, message
from harness.usertext import clip

#: Subcommand modules, each with ``add_parser(subparsers)`` that sets ``func`` on its parser.
COMMANDS = ["run", "validate", "plugins", "export", "report", "view", "recordings"]


class _Parser(argparse.ArgumentParser):
    """argparse, with a bad flag told in one line (the error and where the usage is), not
    the whole usage before it: the project's rule for bad input."""

    def error(self, message: str):
        self.exit(BAD_INPUT, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    """Run a command; every :class:`~harness.errors.HillbenchError` ends here, as one line.

    The exit statuses are those of :mod:`harness.errors`: 0 ok, 1 a trial failed, 2 bad
    input, 130 interrupted, 141 the reader of the output went away (``hillbench ... | head``).
    """
    try:
        status = _main(argv)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        if argv is None:  # the command line, not a caller in Python: this process is ours
            _leave_stray_threads(status)
        return status
    except BrokenPipeError:
        if not _stdout_reader_gone():
            raise  # another pipe broke (a worker's, say): a failure to show, not to swallow
        # The reader (head, less) closed the pipe: stop quietly, as the Python docs' "Note on
        # SIGPIPE" says, pointing stdout at devnull so the exit's flush cannot raise again.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # stdout is not a file (replaced, closed)
            pass
        return PIPE_CLOSED


def _leave_stray_threads(status: int) -> None:
    """End now when threads a plugin started (and did not make daemons) are still running:
    everything is stored and said, and the interpreter would otherwise wait for them forever."""
    stray = [t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon]
    if not stray:
        return
    names = ", ".join(sorted({t.name for t in stray}))
    print(
        f"hillbench: warning: {len(stray)} thread(s) a plugin started are still running "
        f"({clip(names, 120)}); exiting without waiting for them",
        file=sys.stderr,
    )
    sys.stderr.flush()
    os._exit(status)


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe whose reading end was closed (poll reports an error on it)."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # stdout replaced or closed: not a pipe
        return False


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv  # what this command was given (stored with a run)
    if not getattr(args, "func", None):
        parser.print_help()
        return BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except HillbenchError as err:
        print(message(err), file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt:
        print("hillbench: interrupted", file=sys.stderr)
        return INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
