"""What every recorder shares: where it writes, and that a recording problem never fails
the trial or drive it records (the first one is warned about, kept in ``error``, and
recording stops)."""

from __future__ import annotations

import warnings
from pathlib import Path

#: Per-cycle data is recorded for at most this many cycles per trial unless told otherwise.
DEFAULT_MAX_CYCLES = 20_000


class GuardedRecording:
    """Base of :class:`~harness.recording.recorder.TrialRecorder` and
    :class:`~harness.drive_recording.DriveRecorder`: they set ``_rec`` (a Rerun stream) when
    they start, and :meth:`_close` ends it."""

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
        """Flush and disconnect the stream (once); a failure here is kept in ``error`` too."""
        rec, self._rec = self._rec, None
        if rec is not None:
            try:
                rec.flush()
                rec.disconnect()
            except Exception as err:  # noqa: BLE001 - closing must not fail a trial either
                self.error = self.error or f"{type(err).__name__}: {err}"
