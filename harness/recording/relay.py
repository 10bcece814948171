"""A recording's bytes reach its file through a pipe that this process drains.

Rerun's own file writer thread dies on a full disk, and the ``flush`` and ``disconnect`` that
follow can then block for ever holding the GIL (rerun-sdk 0.46: a CI run hung so). Rerun
writes into a FIFO instead; :class:`FileRelay` copies it to the file and, once a write fails,
keeps draining without writing, so Rerun never sees the failure. The failure is kept in
``error``. Where FIFOs do not exist (Windows), :func:`sink_path` is the file itself.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import threading
import weakref
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: no FIFOs either
    fcntl = None

#: bytes read from the pipe at a time
CHUNK = 1 << 20
#: what the pipe holds (Linux's default is 64 KiB; unprivileged processes may ask up to
#: /proc/sys/fs/pipe-max-size, 1 MiB by default)
PIPE_BYTES = 1 << 20

#: the relay of each open stream (see :func:`attach`, :func:`finish`)
_RELAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class FileRelay:
    """Copies what Rerun writes into :attr:`fifo` to ``path``, on a thread of its own."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.error: OSError | None = None
        # opened here, so that a folder that cannot hold the file fails the recording at once
        self._out: int | None = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._dir = tempfile.mkdtemp(prefix="hillbench-rrd-")
        self.fifo = os.path.join(self._dir, "stream.rrd")
        try:
            os.mkfifo(self.fifo, 0o600)
            self._read = os.open(self.fifo, os.O_RDONLY | os.O_NONBLOCK)
            os.set_blocking(self._read, True)
            _widen(self._read)
            # held until the end, so the pump sees no end of file before Rerun's end opens
            self._hold: int | None = os.open(self.fifo, os.O_WRONLY)
        except BaseException:
            self._close_out()
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self._thread = threading.Thread(target=self._pump, name="hillbench-rrd", daemon=True)
        self._thread.start()

    def opened(self) -> None:
        """Rerun holds its own end of the pipe now: the FIFO's name can go."""
        shutil.rmtree(self._dir, ignore_errors=True)

    def finish(self, timeout: float) -> str | None:
        """After Rerun has closed its end: wait (at most ``timeout`` s) for the last bytes to be
        written; what went wrong, or None."""
        self.release()
        self._thread.join(timeout)
        if self._thread.is_alive():
            return f"TimeoutError: the recording was not written to {self.path} in {timeout:g} s"
        if self.error is not None:
            return f"{type(self.error).__name__}: {self.error}"
        return None

    def release(self) -> None:
        """Close this process's write end (once): the pump ends when Rerun's is closed too."""
        hold, self._hold = self._hold, None
        if hold is not None:
            with contextlib.suppress(OSError):
                os.close(hold)
        self.opened()

    def _pump(self) -> None:
        try:
            while data := os.read(self._read, CHUNK):
                if self.error is None:
                    self._write(data)
        except OSError as err:  # reading the pipe itself failed: stop, saying so
            self.error = self.error or err
        finally:
            os.close(self._read)
            self._close_out()

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self._out, view) :]
        except OSError as err:
            self.error = err
            self._close_out()

    def _close_out(self) -> None:
        out, self._out = self._out, None
        if out is not None:
            try:
                os.close(out)
            except OSError as err:
                self.error = self.error or err


def _widen(fd: int) -> None:
    """Let the pipe hold PIPE_BYTES (Linux; elsewhere, or past the system's limit, it keeps
    its size): Rerun's writer then waits for this process's pump far less often, and the pump,
    a Python thread, needs the interpreter lock far less often to keep up."""
    setsize = getattr(fcntl, "F_SETPIPE_SZ", None) if fcntl is not None else None
    if setsize is None:
        return
    with contextlib.suppress(OSError):
        fcntl.fcntl(fd, setsize, PIPE_BYTES)


def sink_path(rec, path: Path) -> str:
    """Where ``rec``'s file sink should write so that ``path`` gets the recording: a relay's
    FIFO (kept for :func:`finish`), or ``path`` itself where there are no FIFOs."""
    if not hasattr(os, "mkfifo"):
        return str(path)
    relay = FileRelay(path)
    _RELAYS[rec] = relay
    # a stream dropped without finish(): its relay ends once Rerun closes its end
    weakref.finalize(rec, relay.release)
    return relay.fifo


def opened(rec) -> None:
    """``rec``'s file sink is open (its FIFO's name can go)."""
    relay = _RELAYS.get(rec)
    if relay is not None:
        relay.opened()


def finish(rec, timeout: float) -> str | None:
    """After ``rec`` is disconnected: its file written to the end, or what went wrong."""
    relay = _RELAYS.pop(rec, None)
    return None if relay is None else relay.finish(timeout)
