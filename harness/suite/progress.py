"""Progress of a suite run: trials done of total, rate and ETA, per suite and per cell.

The ETA is the planned work left over the throughput seen (:class:`~.estimate.WorkModel`,
given with :meth:`SuiteProgress.set_work`), not trials left over trials per second; without a
work model it falls back to the trial rate.

On a terminal this is a live ``rich`` display (one bar per suite, one per cell being worked
on); elsewhere (a log file, CI) it prints a plain line every few seconds and one per finished
cell, since a redrawn bar turns a log into noise. ``quiet`` prints nothing.
"""

from __future__ import annotations

import os
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import IO, Any

from harness.suite.estimate import WorkModel, duration
from harness.usertext import visible


def process_start() -> float:
    """When this process started, on the :func:`time.monotonic` clock: the one clock a run's
    lines count from (the progress's elapsed time, the closing line's total).

    Read from ``/proc`` where there is one (Python's own start-up and imports included), else
    the first call's time."""
    global _START
    if _START is None:
        _START = time.monotonic()
        try:
            with open("/proc/self/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open("/proc/uptime") as f:
                uptime = float(f.read().split()[0])
            age = uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK")
            if 0 <= age < 86400 * 365:
                _START -= age
        except (OSError, ValueError, IndexError, AttributeError):
            pass
    return _START


_START: float | None = None

MODES = ("auto", "rich", "plain", "quiet")
MAX_CELL_BARS = 6  # cells shown at once; the rest wait hidden until they advance


@dataclass
class _Count:
    label: str
    total: int
    done: int
    start_done: int
    task_id: Any = None


def _duration(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class SuiteProgress:
    """Counts finished trials; ``advance`` after each one, ``close`` at the end."""

    def __init__(
        self,
        mode: str = "auto",
        stream: IO[str] | None = None,
        plain_every: float = 10.0,
        t0: float | None = None,
    ) -> None:
        """``t0``: the clock's zero (:func:`time.monotonic`), default now; ``hillbench run``
        passes :func:`process_start`, so that its elapsed times and its closing line agree."""
        if mode not in MODES:
            raise ValueError(f"progress mode must be one of {MODES}, got {mode!r}")
        self.stream = stream or sys.stdout
        if mode == "auto":
            mode = "rich" if getattr(self.stream, "isatty", lambda: False)() else "plain"
        self.mode = mode
        self.plain_every = plain_every
        self.t0 = time.monotonic() if t0 is None else t0
        self._last_line = time.monotonic()
        self._trials_t0: float | None = None  # when the first suite was added: trials start
        self.suites: dict[str, _Count] = {}
        self.cells: dict[tuple[str, Any], _Count] = {}
        self._active: OrderedDict[tuple[str, Any], None] = OrderedDict()
        self._rich = None
        self.work: WorkModel | None = None
        if mode == "rich":
            self._start_rich()

    def _start_rich(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            ProgressColumn,
            TextColumn,
        )
        from rich.text import Text

        zero = self.t0

        class ElapsedColumn(ProgressColumn):  # the run's clock, not the bar's
            def render(self, task) -> Text:
                return Text(_duration(time.monotonic() - zero), style="progress.elapsed")

        class RateColumn(ProgressColumn):
            def render(self, task) -> Text:
                speed = task.finished_speed or task.speed
                return Text(
                    "-/s" if speed is None else f"{speed:.1f}/s", style="progress.data.speed"
                )

        self._rich = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            RateColumn(),
            ElapsedColumn(),
            TextColumn("ETA {task.fields[eta]}"),
            console=Console(file=self.stream),
            transient=False,
            speed_estimate_period=60.0,
        )
        self._rich.start()

    # -- setup ---------------------------------------------------------------------------------

    def add_suite(
        self, name: str, total: int, done: int, cells: dict[Any, tuple[str, int, int]]
    ) -> None:
        """A suite: ``total`` trials, ``done`` stored; ``cells``: key -> (label, total, done)."""
        if self._trials_t0 is None:
            self._trials_t0 = time.monotonic()
        self.suites[name] = s = _Count(name, total, done, done)
        for key, (label, ctotal, cdone) in cells.items():
            self.cells[(name, key)] = _Count(label, ctotal, cdone, cdone)
        if self._rich is not None:
            s.task_id = self._rich.add_task(
                f"[bold]{rich_escape(name)}[/]", total=total, completed=done, eta=self.eta(name)
            )
        elif self.mode == "plain":
            self._print(f"{name}: {total} trials, {done} already stored, {total - done} to run")

    # -- updates -------------------------------------------------------------------------------

    def advance(self, suite: str, cell: Any, n: int = 1) -> None:
        s = self.suites[suite]
        c = self.cells[(suite, cell)]
        s.done += n
        c.done += n
        if self._rich is not None:
            self._rich.update(s.task_id, completed=s.done, eta=self.eta(suite))
            self._rich_cell(suite, cell, c)
        elif self.mode == "plain":
            if c.done >= c.total:
                self._print(f"{suite}: cell {c.label} done ({c.total} trials)")
            now = time.monotonic()
            if s.done >= s.total or now - self._last_line >= self.plain_every:
                self._print(self.line(suite))
                self._last_line = now

    def set_work(self, work: WorkModel) -> None:
        """Estimate the time left from ``work`` (call :meth:`finished` for every trial)."""
        self.work = work

    def finished(self, spec, result) -> None:
        """One trial finished (once per trial, however many suites list it)."""
        if self.work is not None:
            self.work.finished(spec, result)

    def eta(self, suite: str) -> str:
        s = self.suites[suite]
        left = s.total - s.done
        if left <= 0:
            return "done"
        if self.work is not None:
            return duration(self.work.seconds_left(suite))
        new = s.done - s.start_done
        return _duration(left / (new / self._trials_elapsed())) if new else "?"

    def tick(self) -> None:
        """Nothing finished for a while: a plain line says the run is alive (rich redraws)."""
        if self._rich is not None:
            for name, s in self.suites.items():
                self._rich.update(s.task_id, eta=self.eta(name))
        if self.mode == "plain" and time.monotonic() - self._last_line >= self.plain_every:
            for suite, s in self.suites.items():
                if s.done < s.total:
                    self._print(self.line(suite))
            self._last_line = time.monotonic()

    def _rich_cell(self, suite: str, cell: Any, c: _Count) -> None:
        key = (suite, cell)
        if c.task_id is None:
            c.task_id = self._rich.add_task(
                f"  {rich_escape(c.label)}", total=c.total, completed=c.start_done, eta=""
            )
        self._rich.update(c.task_id, completed=c.done, visible=True)
        self._active.pop(key, None)
        if c.done >= c.total:
            self._rich.update(c.task_id, visible=False)
            self._rich.console.print(
                f"  {rich_escape(suite)}: cell {rich_escape(c.label)} done ({c.total} trials)"
            )
            return
        self._active[key] = None
        while len(self._active) > MAX_CELL_BARS:
            old, _ = self._active.popitem(last=False)
            self._rich.update(self.cells[old].task_id, visible=False)

    def line(self, suite: str) -> str:
        """``quick: 120/540 trials (22%), 4.1 trials/s, ETA 1m42s``."""
        s = self.suites[suite]
        elapsed = max(time.monotonic() - self.t0, 1e-9)
        new = s.done - s.start_done
        rate = new / self._trials_elapsed()
        pct = 100.0 * s.done / s.total if s.total else 100.0
        eta = self.eta(suite)
        tail = eta if eta == "done" else f"ETA {eta}"
        return (
            f"{suite}: {s.done}/{s.total} trials ({pct:.0f}%), {rate:.1f} trials/s, "
            f"elapsed {_duration(elapsed)}, {tail}"
        )

    def _trials_elapsed(self) -> float:
        """Seconds since the trials began (the rate counts from there, not from start-up)."""
        start = self._trials_t0 if self._trials_t0 is not None else self.t0
        return max(time.monotonic() - start, 1e-9)

    def log(self, message: str) -> None:
        """A line above the bars (or a plain line); nothing when quiet."""
        if self._rich is not None:
            self._rich.console.print(message, markup=False, highlight=False)
        elif self.mode == "plain":
            self._print(message)

    def _print(self, text: str) -> None:
        print(visible(text), file=self.stream, flush=True)  # a name's escapes stay text

    def close(self) -> None:
        if self._rich is not None:
            self._rich.stop()
            self._rich = None

    def __enter__(self) -> SuiteProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def rich_escape(text: str) -> str:
    """``text`` shown literally by rich (no markup, no links), control characters escaped."""
    from rich.markup import escape

    text = visible(text)
    return escape(text)
