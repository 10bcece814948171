"""What every recorder shares: where it writes, and that a recording problem never fails
the trial or drive it records, yet is never silent either.

Design notes: docs/design-notes.md, `harness.recording.guard`.
"""

from __future__ import annotations

import contextlib
import os
import warnings
import weakref
from pathlib import Path
from typing import Any

#: Per-cycle data is recorded for at most this many cycles per trial unless told otherwise.
DEFAULT_MAX_CYCLES = 20_000
#: A recording's last flush (and its disconnect) is given up after this many seconds.
FLUSH_TIMEOUT_S = 30.0
#: The attribute of a TrialResult that carries its recording's failure to the driver (not a
#: field: it is not part of the measurement, and the store does not keep it).
FAILURE = "recording_error"


def note_failure(result: Any, path: Path, error: str) -> None:
    """Mark ``result`` (a TrialResult) as recorded into a file that could not be written."""
    with contextlib.suppress(AttributeError, TypeError):  # a result without a __dict__
        setattr(result, FAILURE, (str(path), error))


def recording_failure(result: Any) -> tuple[str, str] | None:
    """The recording failure noted on ``result``, ``(path, error)``, or None."""
    return getattr(result, FAILURE, None)


def _release(holder: list) -> str | None:
    """Flush (bounded) and disconnect the stream in ``holder``, drop it, and have rerun end
    its writer threads (it does so only for streams nothing refers to, and only when asked:
    a dropped stream otherwise keeps two threads for the life of the process)."""
    import rerun_bindings

    from harness.recording import relay

    rec = holder.pop()
    error = None
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except Exception as err:  # noqa: BLE001 - closing must not fail a trial
        error = f"{type(err).__name__}: {err}"
    with contextlib.suppress(Exception):  # the flush said what failed
        rec.disconnect()
    error = relay.finish(rec, FLUSH_TIMEOUT_S) or error  # the file's own failure first
    del rec
    # called from another thread, this can deadlock with the next stream's creation: here
    rerun_bindings.flush_and_cleanup_orphaned_recordings()
    return error


def _why_incomplete(path: Path) -> str | None:
    """What is wrong with a file a recorder has just closed, or None when it is complete."""
    from harness.recording.reading import has_footer

    try:
        size = path.stat().st_size
    except OSError as err:
        return f"not written ({err.strerror or err})"
    if size > 0 and has_footer(path):
        return None
    what = "empty (0 bytes)" if size == 0 else "incomplete (no footer)"
    try:
        full = os.statvfs(path.parent).f_bavail == 0
    except OSError:
        full = False
    return what + (f": no space left on {path.parent}" if full else ": the write failed")


class GuardedRecording:
    """Base of :class:`~harness.recording.recorder.TrialRecorder` and
    :class:`~harness.recording.drive.DriveRecorder`: they set ``_rec`` (a Rerun stream) when
    they start (through :meth:`_opened`), and :meth:`_close` ends it."""

    def __init__(
        self,
        path: str | Path,
        identity: str,
        max_cycles: int = DEFAULT_MAX_CYCLES,
        url: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.identity = identity
        self.max_cycles = int(max_cycles)
        self.url = url
        self.error: str | None = None
        self.recorded = 0  # cycles with per-cycle data
        self._rec = None
        self._finalizer = None

    def _opened(self, rec):
        """Keep ``rec`` as this recorder's stream; it is released even if the recorder is
        dropped without ending (the trial raised)."""
        import rerun_bindings

        # rerun frees a closed stream's threads one sweep late: sweep for the previous ones
        rerun_bindings.flush_and_cleanup_orphaned_recordings()
        self._rec = rec
        self._finalizer = weakref.finalize(self, _release, [rec])
        return rec

    def _identity_properties(self, spec) -> dict:
        """What every recorder says of its trial in the ``hillbench`` recording property (a
        TrialSpec's names, seed and identity); each recorder adds its own fields."""
        cell = spec.cell
        return {
            "suite": cell.suite,
            "scenario": cell.scenario,
            "cell": cell.label,
            "searcher": spec.searcher.label,
            "trial": spec.trial,
            "seed": str(spec.seed),
            "identity": self.identity,
            "max_cycles": self.max_cycles,
        }

    def _guard(self, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as err:  # a recording problem must not fail what it records
            self._stop(err)

    def _stop(self, err: Exception) -> None:
        """Stop recording after ``err`` (kept in ``error``, warned about once)."""
        self.error = f"{type(err).__name__}: {err}"
        warnings.warn(f"recording {self.path} stopped: {self.error}", RuntimeWarning, stacklevel=4)
        self._close()

    def _close(self) -> None:
        """Flush and disconnect the stream (once, bounded), then check the file; a failure
        here is kept in ``error`` too."""
        rec, self._rec = self._rec, None
        if rec is None:
            return
        if self._finalizer is not None:
            self._finalizer.detach()
            self._finalizer = None
        holder = [rec]
        del rec  # the holder's is the last reference: _release drops it
        failed = _release(holder)
        self.error = self.error or failed
        if self.error is None:
            self.error = _why_incomplete(self.path)

    def _report(self, result: Any) -> None:
        """After the trial: the stream closed, and a failure noted on its result."""
        self._close()
        if self.error is not None:
            note_failure(result, self.path, self.error)
