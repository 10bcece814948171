"""The one family of errors hillbench reports to a user, and the exit status of each kind.

Design notes: docs/design-notes.md, `harness.errors`.
"""

from __future__ import annotations

#: exit status when every trial ran
OK = 0
#: exit status when some trial failed (a plugin raised)
TRIAL_FAILED = 1
#: exit status of bad input
BAD_INPUT = 2
#: exit status of an interrupted command
INTERRUPTED = 130
#: exit status when stdout's reader closed the pipe (128 + SIGPIPE, as a shell reports it)
PIPE_CLOSED = 141


def message(err: HillbenchError) -> str:
    """How ``hillbench`` prints ``err``: ``hillbench: <label>: <message>`` (the one place)."""
    return f"hillbench: {err.label}: {err}"


def run_status(failed_trials: int, failed_writes: int = 0) -> int:
    """A run's exit status: 1 when a trial failed or one of its outputs (a recording) could
    not be written, else 0."""
    return TRIAL_FAILED if failed_trials or failed_writes else OK


class HillbenchError(Exception):
    """Bad input, said in one line: what, where, and the fix. Exit status 2."""

    exit_status = BAD_INPUT
    #: what ``hillbench`` prints before the message: ``hillbench: <label>: <message>``
    label = "error"


class Interrupted(HillbenchError):
    """The user stopped the command; the message says what was kept. Exit status 130."""

    exit_status = INTERRUPTED
    label = "interrupted"


class ExecutorError(HillbenchError):
    """An executor could not start or a worker could not set up; the message says how to fix it.

    Raised by :mod:`harness.suite.executors` and its process pool (:mod:`harness.suite.pool`)."""


def raised_at(err: BaseException) -> str:
    """``file:line`` of the innermost frame ``err`` passed through: for an exception a plugin
    raised, the plugin's own line (a message naming the plugin then says where to look)."""
    tb = err.__traceback__
    if tb is None:
        return ""
    while tb.tb_next is not None:
        tb = tb.tb_next
    return f"{tb.tb_frame.f_code.co_filename}:{tb.tb_lineno}"
